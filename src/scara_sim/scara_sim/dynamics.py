"""Closed-chain rigid-body dynamics of the parallel SCARA robot with Pinocchio (plant truth).

Tree (layout in src/scara_sim/README.md): per limb i a revolute joint about w_i through A_i
(proximal rod, mass m_b, COM at b/2) and at the elbow B_i a universal joint (first axis
parallel to w_i, second perpendicular to it and to the bar) carrying ONE equivalent bar of
mass 2 m_l along B_i -> C_i (the parallelogram's two bars; their spacing is ignored). The lower
sub-platform (m_2) is on a 3-D translation joint (x, y, z); on it the end-effector revolves by
phi about z (rotational inertia `ee_inertia`) and the upper sub-platform (m_1) slides along z
by gap - (h/2pi) phi (a Pinocchio mimic joint). Each limb closes with a 3-D point
constraint between the bar's far end and C_i.

Primary formulation (`ClosedChainDynamics`): projection onto the actuated coordinates,
v_tree = S(theta) thdot with S from the loop closure (analytic), and
M_r = S^T M_tree S, C_r thdot + G_r = S^T rnea(q, v, a0), a0 = Sdot thdot (constraint drift
at zero actuated acceleration). The plant's stepper, pinocchio.constraintDynamics on a
mimic-free tree, is `stepper.ConstraintStepper`; it shares this module's tree builders.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from scara_common.config import ParameterError, check_fields, param
from scara_sim.kinematics import UPPER, Kinematics, check_singularity, solve_closure
from scara_sim.model_api import Array, Energy, check_vector
from scara_sim.params import RobotParams

K_HAT = np.array([0.0, 0.0, 1.0])
BAR_INERTIA = ("uniform", "lumped")


@dataclass(frozen=True)
class ModelConfig:
    """Mass distribution choices of the Pinocchio model (`plant.model.*`)."""

    bar_inertia: str = param(
        "uniform", "equivalent bar's inertia: 'uniform' rod (I = 2 m_l l^2/12) or 'lumped' "
        "(two point masses m_l at its ends, I = 2 m_l (l/2)^2)", "", choices=BAR_INERTIA)
    ee_inertia: float = param(
        1.0e-5, "rotational inertia of the end-effector (screw shaft and tool) about z",
        "kg m^2", 0.0, 1.0)

    def __post_init__(self) -> None:
        if not (isinstance(self.ee_inertia, (int, float)) and np.isfinite(self.ee_inertia)):
            raise ParameterError(f"parameter 'model.ee_inertia' must be finite, got "
                                 f"{self.ee_inertia!r}")
        check_fields(self, "model.")


@dataclass(frozen=True)
class TreeState:
    """The tree's configuration and motion that realise one actuated state."""

    pose: Array  # (x, y, z, phi)
    q: Array  # tree configuration (nq)
    v: Array  # tree velocity S thdot (nv)
    a0: Array  # tree acceleration at ddtheta = 0 (nv)
    s: Array  # S: thdot -> v, (nv, 4)


# -- model construction ---------------------------------------------------------------------
def _link_rotations(kin: Kinematics) -> Array:
    """R0_i = [u_i, w_i, -k]: link frame at theta = 0 (x along the rod, y the joint axis)."""
    return np.stack([np.column_stack([kin.u[i], kin.w[i], -K_HAT]) for i in range(4)])


def _bar_inertia(p: RobotParams, config: ModelConfig) -> pin.Inertia:
    mass = 2.0 * p.m_l
    if config.bar_inertia == "uniform":
        i_perp = mass * p.l ** 2 / 12.0
    else:
        i_perp = mass * (p.l / 2.0) ** 2
    return pin.Inertia(mass, np.array([p.l / 2.0, 0.0, 0.0]), np.diag([0.0, i_perp, i_perp]))


def _add_limbs(model: pin.Model, p: RobotParams, kin: Kinematics, config: ModelConfig
               ) -> tuple[list[int], list[int]]:
    """Limb by limb (Pinocchio needs depth-first order): v = (theta_1, elbow_1 (2), ...)."""
    rods = pin.Inertia(p.m_b, np.array([p.b / 2.0, 0.0, 0.0]),
                       np.diag([0.0, 1.0, 1.0]) * p.m_b * p.b ** 2 / 12.0)
    bar = _bar_inertia(p, config)
    links, bars = [], []
    for i, r0 in enumerate(_link_rotations(kin)):
        j = model.addJoint(0, pin.JointModelRY(), pin.SE3(r0, kin.A_pts[i]), f"theta_{i + 1}")
        model.appendBodyToJoint(j, rods, pin.SE3.Identity())
        e = model.addJoint(j, pin.JointModelUniversal(np.array([0.0, 1.0, 0.0]),
                                                      np.array([0.0, 0.0, 1.0])),
                           pin.SE3(np.eye(3), np.array([p.b, 0.0, 0.0])), f"elbow_{i + 1}")
        model.appendBodyToJoint(e, bar, pin.SE3.Identity())
        model.addFrame(pin.Frame(f"bar_end_{i + 1}", e,
                                 pin.SE3(np.eye(3), np.array([p.l, 0.0, 0.0])),
                                 pin.FrameType.OP_FRAME))
        links.append(j)
        bars.append(e)
    return links, bars


def point_mass(m: float) -> pin.Inertia:
    return pin.Inertia(m, np.zeros(3), np.zeros((3, 3)))


def limbs_platform_effector(p: RobotParams, kin: Kinematics, config: ModelConfig, name: str
                             ) -> tuple[pin.Model, list[int], list[int], int, int]:
    """The part both trees share: limbs, lower platform (translation), end-effector RZ."""
    model = pin.Model()
    model.name = name
    model.gravity = pin.Motion(np.array([0.0, 0.0, -p.g, 0.0, 0.0, 0.0]))
    links, bars = _add_limbs(model, p, kin, config)
    plat = model.addJoint(0, pin.JointModelTranslation(), pin.SE3.Identity(), "platform")
    model.appendBodyToJoint(plat, point_mass(p.m_2), pin.SE3.Identity())
    ee = model.addJoint(plat, pin.JointModelRZ(), pin.SE3.Identity(), "end_effector")
    model.appendBodyToJoint(ee, pin.Inertia(0.0, np.zeros(3), np.diag([0, 0, config.ee_inertia])),
                            pin.SE3.Identity())
    return model, links, bars, plat, ee


def build_tree(p: RobotParams, config: ModelConfig) -> tuple[pin.Model, dict[str, object]]:
    """Primary tree: limbs + lower platform (translation) + end-effector RZ + upper PZ mimic."""
    kin = Kinematics(p)
    model, links, bars, plat, ee = limbs_platform_effector(p, kin, config, "parallel_scara")
    up = model.addJoint(plat, pin.JointModelPZ(),
                        pin.SE3(np.eye(3), np.array([0.0, 0.0, p.platform_gap])), "upper")
    model.appendBodyToJoint(up, point_mass(p.m_1), pin.SE3.Identity())
    for i in range(4):
        model.addFrame(pin.Frame(f"attach_{i + 1}", up if UPPER[i] else plat,
                                 pin.SE3(np.eye(3), p.r * kin.u[i]), pin.FrameType.OP_FRAME))
    model = pin.transformJointIntoMimic(model, ee, up, -kin.screw, 0.0)
    ids = {"links": links, "bars": bars, "platform": plat, "ee": ee, "upper": up}
    return model, ids


# -- primary: projection ---------------------------------------------------------------------
class ClosedChainDynamics:
    """Reduced dynamics of the closed chain by projection of the Pinocchio tree (plant truth).

    The Pinocchio model and the index maps are immutable after construction; `data` is
    Pinocchio's scratch space (one instance per thread), overwritten by every call. FK
    starts from the home pose every call (no warm start), so an output depends only on the
    call's arguments (bit for bit; tested).
    """

    def __init__(self, params: RobotParams, config: ModelConfig | None = None,
                 max_cond: float = 1.0e3) -> None:
        if not isinstance(params, RobotParams):
            raise TypeError(f"params must be a RobotParams, got {type(params).__name__}")
        config = ModelConfig() if config is None else config
        if not isinstance(config, ModelConfig):
            raise TypeError(f"config must be a ModelConfig, got {type(config).__name__}")
        self.params, self.config = params, config
        self.kin = Kinematics(params, max_cond=max_cond)
        self.max_cond = float(max_cond)
        self.model, ids = build_tree(params, config)
        self.data = self.model.createData()
        m = self.model
        self.nq, self.nv = m.nq, m.nv
        self.i_theta = np.array([m.idx_vs[j] for j in ids["links"]])  # type: ignore
        self.i_elbow = np.array([m.idx_vs[j] for j in ids["bars"]])  # type: ignore
        self.i_plat = m.idx_vs[ids["platform"]]  # type: ignore
        self.i_ee = m.idx_vs[ids["ee"]]  # type: ignore
        self._home = self.kin.home_guess()  # FK start: the same for every call (no warm start)
        self._c0 = params.r * self.kin.u  # C_i - (x, y, z_j)
        self._c0[UPPER, 2] += params.platform_gap
        self._b_eye = params.b * np.eye(4)
        self._eye4, self._zero4 = np.eye(4), np.zeros(4)
        # stacked order (theta 1..4, (q1, q2) 1..4, x, y, z, phi) -> Pinocchio's v order
        order = np.concatenate([self.i_theta, np.column_stack([self.i_elbow, self.i_elbow + 1])
                                .ravel(), self.i_plat + np.arange(3), [self.i_ee]])
        self._perm = np.argsort(order)

    # -- kinematics of the tree --------------------------------------------------------------
    def pose(self, theta: Array) -> Array:
        """FK (Kinematics.forward from the home pose)."""
        return self.kin.forward(check_vector(theta, "theta"))

    def tree_state(self, theta: Array, dtheta: Array | None = None) -> TreeState:
        """q, v = S thdot and a0 = Sdot thdot of the tree for the actuated state."""
        theta = check_vector(theta, "theta")
        dtheta = np.zeros(4) if dtheta is None else check_vector(dtheta, "dtheta")
        return self._tree_state(theta, dtheta)

    def _fk(self, theta: Array, elbows: Array) -> tuple[Array, Array]:
        """Newton on |C_i - B_i|^2 = l^2 from the home pose; (pose, C - B)."""
        return solve_closure(self.kin, self._c0, theta, elbows, self._home)

    def _tree_state(self, theta: Array, dtheta: Array) -> TreeState:
        """Analytic S and a0 (README: universal angles from the bar direction)."""
        p, kin = self.params, self.kin
        cth, sth = np.cos(theta), np.sin(theta)
        xa = cth[:, None] * kin.u + sth[:, None] * K_HAT  # link x axis (radial), (4, 3)
        za = sth[:, None] * kin.u - cth[:, None] * K_HAT  # link z axis
        pose, d = self._fk(theta, kin.A_pts + p.b * xa)  # lower assembly mode guaranteed
        basis = np.stack([xa, kin.w, za], axis=1)  # (4, 3, 3): rows x', w, z'
        e = np.einsum("ikj,ij->ik", basis, d) / p.l  # bar direction in the link frame
        a = np.column_stack([d, d[:, 2] * kin.dz_dphi])
        bdiag = -p.b * p.l * e[:, 2]  # (C - B) . dB/dtheta
        a_h = a.copy()
        a_h[:, 3] /= kin.screw
        check_singularity(theta, a_h, bdiag / (p.b * p.l), self.max_cond)
        a_inv = np.linalg.inv(a)
        jac = a_inv * bdiag  # Xdot = J thdot
        # basis rows padded with the screw column: b4 @ Xdot = (C_i velocity) . basis
        b4 = np.concatenate([basis, basis[:, :, 2:3] * kin.dz_dphi[:, None, None]], axis=2)
        lmap = b4 @ jac  # (4, 3, 4): d/dthdot of (Cdot . basis)
        lmap[:, 2, :] += self._b_eye  # - dB/dtheta . z' = + b
        ddot = lmap @ dtheta  # (C - B)' in link components (4, 3)
        # pose acceleration at ddtheta = 0: A Xdd0 = (C-B).Bdd0 - |(C-B)'|^2, Bdd0 = -b th'^2 x'
        w2 = dtheta * dtheta
        xdd0 = a_inv @ (-p.b * p.l * w2 * e[:, 0] - np.einsum("ij,ij->i", ddot, ddot))
        dddot = b4 @ xdd0  # (C - B)'' . basis, plus -Bdd0 . x' = b th'^2
        dddot[:, 0] += p.b * w2
        # rotating basis: x'' = -th' z', z'' = th' x'
        edot = ddot / p.l
        edot[:, 0] -= dtheta * e[:, 2]
        edot[:, 2] += dtheta * e[:, 0]
        emap = lmap / p.l
        emap[:, 0, :] -= np.diag(e[:, 2])
        emap[:, 2, :] += np.diag(e[:, 0])
        edd = dddot / p.l
        edd[:, 0] -= dtheta * (ddot[:, 2] / p.l + edot[:, 2])
        edd[:, 2] += dtheta * (ddot[:, 0] / p.l + edot[:, 0])
        # universal angles: e = (cos q1 cos q2, sin q2, -sin q1 cos q2)
        ex, ey, ez = e[:, 0], e[:, 1], e[:, 2]
        rho2 = ex * ex + ez * ez
        rho = np.sqrt(rho2)
        q1, q2 = np.arctan2(-ez, ex), np.arctan2(ey, rho)
        s_q1 = (ez[:, None] * emap[:, 0, :] - ex[:, None] * emap[:, 2, :]) / rho2[:, None]
        s_q2 = emap[:, 1, :] / rho[:, None]
        q2d = edot[:, 1] / rho
        num = ez * edot[:, 0] - ex * edot[:, 2]
        q1dd = ((ez * edd[:, 0] - ex * edd[:, 2]) * rho2
                - 2.0 * num * (ex * edot[:, 0] + ez * edot[:, 2])) / (rho2 * rho2)
        q2dd = (edd[:, 1] + ey * q2d * q2d) / rho
        # assemble in the stacked order (theta, elbows, platform, phi), then permute
        q = np.concatenate([theta, np.column_stack([q1, q2]).ravel(), pose])[self._perm]
        smat = np.concatenate([self._eye4, np.stack([s_q1, s_q2], axis=1).reshape(8, 4),
                               jac])[self._perm]
        a0 = np.concatenate([self._zero4, np.column_stack([q1dd, q2dd]).ravel(),
                             xdd0])[self._perm]
        return TreeState(pose, q, smat @ dtheta, a0, smat)

    # -- DynamicsModel -----------------------------------------------------------------------
    def mass_matrix(self, theta: Array) -> Array:
        """M_r = S^T M_tree S."""
        ts = self.tree_state(theta)
        return self._mass(ts)

    def _mass(self, ts: TreeState) -> Array:
        m_tree = pin.crba(self.model, self.data, ts.q)
        m_tree = np.triu(m_tree) + np.triu(m_tree, 1).T
        return ts.s.T @ m_tree @ ts.s

    def bias(self, theta: Array, dtheta: Array) -> Array:
        """S^T rnea(q, S thdot, Sdot thdot) = C_r thdot + G_r."""
        ts = self.tree_state(theta, dtheta)
        return ts.s.T @ pin.rnea(self.model, self.data, ts.q, ts.v, ts.a0)

    def gravity(self, theta: Array) -> Array:
        """S^T g_tree(q)."""
        ts = self.tree_state(theta)
        return ts.s.T @ pin.computeGeneralizedGravity(self.model, self.data, ts.q)

    def forward(self, theta: Array, dtheta: Array, tau: Array) -> Array:
        """ddtheta = M_r^-1 (tau - S^T rnea(q, v, a0))."""
        theta = check_vector(theta, "theta")
        dtheta = check_vector(dtheta, "dtheta")
        tau = check_vector(tau, "tau")
        ts = self._tree_state(theta, dtheta)
        h = ts.s.T @ pin.rnea(self.model, self.data, ts.q, ts.v, ts.a0)
        return np.linalg.solve(self._mass(ts), tau - h)

    def inverse(self, theta: Array, dtheta: Array, ddtheta: Array) -> Array:
        """tau = S^T rnea(q, v, S ddtheta + a0) (virtual work)."""
        ddtheta = check_vector(ddtheta, "ddtheta")
        ts = self.tree_state(theta, dtheta)
        a = ts.s @ ddtheta + ts.a0
        return ts.s.T @ pin.rnea(self.model, self.data, ts.q, ts.v, a)

    def energy(self, theta: Array, dtheta: Array) -> Energy:
        """T = 1/2 v^T M_tree v; V = -sum_k m_k g . c_k over the tree's bodies.

        (Pinocchio's computeKineticEnergy / computePotentialEnergy reject mimic joints.)
        """
        ts = self.tree_state(theta, dtheta)
        m, d = self.model, self.data
        m_tree = pin.crba(m, d, ts.q)
        m_tree = np.triu(m_tree) + np.triu(m_tree, 1).T
        kinetic = 0.5 * float(ts.v @ m_tree @ ts.v)
        pin.forwardKinematics(m, d, ts.q)
        g = m.gravity.linear
        potential = -sum(m.inertias[k].mass * float(g @ (d.oMi[k].act(m.inertias[k].lever)))
                         for k in range(1, m.njoints))
        return Energy(kinetic, potential)

    def constraint_residuals(self, ts: TreeState) -> tuple[Array, Array, Array]:
        """Position, velocity and acceleration residuals of the 4 point constraints (4, 3).

        Computed by Pinocchio from (q, v, a0): zero when the analytic S, a0 are right.
        """
        m, d = self.model, self.data
        pin.forwardKinematics(m, d, ts.q, ts.v, ts.a0)
        pin.updateFramePlacements(m, d)
        pos, vel, acc = (np.zeros((4, 3)) for _ in range(3))
        lwa = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        for i in range(4):
            fe, fa = m.getFrameId(f"bar_end_{i + 1}"), m.getFrameId(f"attach_{i + 1}")
            pos[i] = d.oMf[fe].translation - d.oMf[fa].translation
            vel[i] = (pin.getFrameVelocity(m, d, fe, lwa).linear
                      - pin.getFrameVelocity(m, d, fa, lwa).linear)
            acc[i] = (pin.getFrameClassicalAcceleration(m, d, fe, lwa).linear
                      - pin.getFrameClassicalAcceleration(m, d, fa, lwa).linear)
        return pos, vel, acc
