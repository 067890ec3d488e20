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
at zero actuated acceleration). Oracle (`ConstraintOracle`): pinocchio.constraintDynamics
with CONTACT_3D point constraints on a mimic-free tree in which the screw is a helical
nut welded (CONTACT_6D) to the upper sub-platform.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from scara_sim.config import param
from scara_sim.kinematics import (UPPER, ForwardKinematicsError, Kinematics,
                                  SingularConfigurationError)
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
        1.0e-4, "rotational inertia of the end-effector (screw shaft and tool) about z",
        "kg m^2", 0.0, 1.0)

    def __post_init__(self) -> None:
        if self.bar_inertia not in BAR_INERTIA:
            raise ValueError(f"parameter 'model.bar_inertia' = {self.bar_inertia!r} is not "
                             f"one of: {', '.join(BAR_INERTIA)}")
        if not (np.isfinite(self.ee_inertia) and self.ee_inertia >= 0.0):
            raise ValueError("parameter 'model.ee_inertia' must be finite and >= 0")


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
    links, bars = [], []
    rods = pin.Inertia(p.m_b, np.array([p.b / 2.0, 0.0, 0.0]),
                       np.diag([0.0, 1.0, 1.0]) * p.m_b * p.b ** 2 / 12.0)
    bar = _bar_inertia(p, config)
    for i, r0 in enumerate(_link_rotations(kin)):
        j = model.addJoint(0, pin.JointModelRY(), pin.SE3(r0, kin.A_pts[i]), f"theta_{i + 1}")
        model.appendBodyToJoint(j, rods, pin.SE3.Identity())
        e = model.addJoint(j, pin.JointModelUniversal(np.array([0.0, 1.0, 0.0]),
                                                      np.array([0.0, 0.0, 1.0])),
                           pin.SE3(np.eye(3), np.array([p.b, 0.0, 0.0])), f"elbow_{i + 1}")
        model.appendBodyToJoint(e, bar, pin.SE3.Identity())
        model.addFrame(pin.Frame(f"bar_end_{i + 1}", e, pin.SE3(np.eye(3), np.array([p.l, 0.0, 0.0])),
                                 pin.FrameType.OP_FRAME))
        links.append(j)
        bars.append(e)
    return links, bars


def _point_mass(m: float) -> pin.Inertia:
    return pin.Inertia(m, np.zeros(3), np.zeros((3, 3)))


def build_tree(p: RobotParams, config: ModelConfig) -> tuple[pin.Model, dict[str, object]]:
    """Primary tree: limbs + lower platform (translation) + end-effector RZ + upper PZ mimic."""
    kin = Kinematics(p)
    model = pin.Model()
    model.name = "parallel_scara"
    model.gravity = pin.Motion(np.array([0.0, 0.0, -p.g, 0.0, 0.0, 0.0]))
    links, bars = _add_limbs(model, p, kin, config)
    plat = model.addJoint(0, pin.JointModelTranslation(), pin.SE3.Identity(), "platform")
    model.appendBodyToJoint(plat, _point_mass(p.m_2), pin.SE3.Identity())
    ee = model.addJoint(plat, pin.JointModelRZ(), pin.SE3.Identity(), "end_effector")
    model.appendBodyToJoint(ee, pin.Inertia(0.0, np.zeros(3), np.diag([0, 0, config.ee_inertia])),
                            pin.SE3.Identity())
    up = model.addJoint(plat, pin.JointModelPZ(),
                        pin.SE3(np.eye(3), np.array([0.0, 0.0, p.platform_gap])), "upper")
    model.appendBodyToJoint(up, _point_mass(p.m_1), pin.SE3.Identity())
    for i in range(4):
        model.addFrame(pin.Frame(f"attach_{i + 1}", up if UPPER[i] else plat,
                                 pin.SE3(np.eye(3), p.r * kin.u[i]), pin.FrameType.OP_FRAME))
    model = pin.transformJointIntoMimic(model, ee, up, -kin.screw, 0.0)
    ids = {"links": links, "bars": bars, "platform": plat, "ee": ee, "upper": up}
    return model, ids


# -- primary: projection ---------------------------------------------------------------------
class ClosedChainDynamics:
    """Reduced dynamics of the closed chain by projection of the Pinocchio tree (plant truth).

    The Pinocchio model and the index maps are immutable after construction; `data` and the
    FK warm start are working data (one instance per thread).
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
        self.r0 = _link_rotations(self.kin)
        self._guess = self.kin.home_guess()
        sel = np.zeros((4, 3, 4))  # platform velocity of limb i's sub-platform = sel_i Xdot
        sel[:, :, :3] = np.eye(3)
        sel[:, 2, 3] = self.kin.dz_dphi
        self._sel = sel

    # -- kinematics of the tree --------------------------------------------------------------
    def pose(self, theta: Array) -> Array:
        """FK with a warm start from the previous call; home guess as a fallback."""
        try:
            pose = self.kin.forward(theta, guess=self._guess)
        except ForwardKinematicsError:
            pose = self.kin.forward(theta)
        self._guess = pose
        return pose

    def tree_state(self, theta: Array, dtheta: Array | None = None) -> TreeState:
        """q, v = S thdot and a0 = Sdot thdot of the tree for the actuated state."""
        theta = check_vector(theta, "theta")
        dtheta = np.zeros(4) if dtheta is None else check_vector(dtheta, "dtheta")
        return self._tree_state(theta, dtheta)

    def _tree_state(self, theta: Array, dtheta: Array) -> TreeState:
        p, kin = self.params, self.kin
        pose = self.pose(theta)
        c, s_th = np.cos(theta)[:, None], np.sin(theta)[:, None]
        radial = c * kin.u + s_th * K_HAT  # (B_i - A_i) / b
        tang = p.b * (-s_th * kin.u + c * K_HAT)  # dB_i / dtheta_i
        d = kin.attachment_points(pose) - kin.A_pts - p.b * radial  # C_i - B_i
        a = np.column_stack([d, d[:, 2] * kin.dz_dphi])
        bdiag = np.einsum("ij,ij->i", d, tang)
        self._check_regular(theta, a, bdiag)
        jac = np.linalg.solve(a, np.diag(bdiag))  # Xdot = J thdot
        xdot = jac @ dtheta
        # pose acceleration at ddtheta = 0 (second derivative of the closure)
        cdot = self._sel @ xdot  # (4, 3) platform velocity at C_i
        bdot = tang * dtheta[:, None]
        rel = cdot - bdot
        bdd = -p.b * radial * dtheta[:, None] ** 2
        xdd0 = np.linalg.solve(a, np.einsum("ij,ij->i", d, bdd) - np.einsum("ij,ij->i", rel, rel))
        cdd = self._sel @ xdd0
        # bar directions e in the link frame: e = Ry(theta)^T R0^T (C - B) / l
        rt = self._link_frames(theta)  # (4, 3, 3) world -> link
        dirs = np.einsum("ikj,ik->ij", rt, d) / p.l  # rt stores R (columns = link axes)
        # d(C - B)/dthdot: (4, 3, 4)
        dmap = self._sel @ jac  # (4,3,4)
        dmap[np.arange(4), :, np.arange(4)] -= tang
        omega = kin.w  # link angular velocity per unit thdot (world)
        wxd = np.cross(omega, d)  # (4, 3)
        dmap[np.arange(4), :, np.arange(4)] -= wxd
        emap = np.einsum("ikj,ikc->ijc", rt, dmap) / p.l  # de/dthdot in link frame (4,3,4)
        edot = emap @ dtheta  # (4, 3)
        # second derivative at ddtheta = 0: Rt (dd - 2 w x d' + w x (w x d)), w = thdot w_i
        w_t = omega * dtheta[:, None]
        dd_dot = rel
        dd_dd = cdd - bdd
        acc = dd_dd - 2.0 * np.cross(w_t, dd_dot) + np.cross(w_t, np.cross(w_t, d))
        edd = np.einsum("ikj,ik->ij", rt, acc) / p.l
        # universal angles: e = (cos q1 cos q2, sin q2, -sin q1 cos q2)
        ex, ey, ez = dirs[:, 0], dirs[:, 1], dirs[:, 2]
        q2 = np.arcsin(np.clip(ey, -1.0, 1.0))
        q1 = np.arctan2(-ez, ex)
        rho2 = ex * ex + ez * ez
        cq2 = np.cos(q2)
        # q1dot = (ez exdot - ex ezdot) / rho2, q2dot = eydot / cos q2 (linear in thdot)
        s_q1 = (ez[:, None] * emap[:, 0, :] - ex[:, None] * emap[:, 2, :]) / rho2[:, None]
        s_q2 = emap[:, 1, :] / cq2[:, None]
        q1d, q2d = s_q1 @ dtheta, s_q2 @ dtheta
        num = ez * edot[:, 0] - ex * edot[:, 2]
        q1dd = ((ez * edd[:, 0] - ex * edd[:, 2]) * rho2
                - num * 2.0 * (ex * edot[:, 0] + ez * edot[:, 2])) / rho2 ** 2
        q2dd = (edd[:, 1] + np.sin(q2) * q2d ** 2) / cq2
        # assemble
        q = np.empty(self.nq)
        smat = np.zeros((self.nv, 4))
        a0 = np.zeros(self.nv)
        q[self.i_theta] = theta
        smat[self.i_theta, np.arange(4)] = 1.0
        q[self.i_elbow], q[self.i_elbow + 1] = q1, q2
        smat[self.i_elbow], smat[self.i_elbow + 1] = s_q1, s_q2
        a0[self.i_elbow], a0[self.i_elbow + 1] = q1dd, q2dd
        ip = self.i_plat
        q[ip:ip + 3], q[self.i_ee] = pose[:3], pose[3]
        smat[ip:ip + 3], smat[self.i_ee] = jac[:3], jac[3]
        a0[ip:ip + 3], a0[self.i_ee] = xdd0[:3], xdd0[3]
        _ = q1d, q2d
        return TreeState(pose, q, smat @ dtheta, a0, smat)

    def _link_frames(self, theta: Array) -> Array:
        """R_i = R0_i Ry(theta_i): columns are link i's axes in the world, (4, 3, 3)."""
        c, s = np.cos(theta), np.sin(theta)
        ry = np.zeros((4, 3, 3))
        ry[:, 0, 0], ry[:, 0, 2], ry[:, 1, 1] = c, s, 1.0
        ry[:, 2, 0], ry[:, 2, 2] = -s, c
        return self.r0 @ ry

    def _check_regular(self, theta: Array, a: Array, bdiag: Array) -> None:
        """Cheap singularity test: serial (B_ii) and parallel (Hadamard ratio of A_h)."""
        p = self.params
        min_b = float(np.min(np.abs(bdiag))) / (p.b * p.l)
        a_h = a.copy()
        a_h[:, 3] /= self.kin.screw
        ratio = abs(np.linalg.det(a_h)) / float(np.prod(np.linalg.norm(a_h, axis=1)))
        if not (min_b > 1.0 / self.max_cond and ratio > 1.0 / self.max_cond):
            raise SingularConfigurationError(
                f"theta {np.round(theta, 6).tolist()} is too near a singularity "
                f"(serial measure {min_b:.3g}, parallel measure {ratio:.3g}, "
                f"limit {1.0 / self.max_cond:.3g})")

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
