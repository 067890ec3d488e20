"""The plant's stepper: pinocchio.constraintDynamics on a mimic-free tree of the robot.

`ClosedChainDynamics` (dynamics.py) projects a tree with a mimic joint onto the actuated
coordinates; constraintDynamics rejects mimic joints, so this module builds the same limbs,
platform and end-effector with the screw as a helical nut welded to the upper sub-platform
(`build_constraint_tree`). `ConstraintStepper` evaluates it for the plant's RK4 on the tree
state (plant.py) and serves the tests as an independent check of the projection.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin

from scara_sim.dynamics import (ClosedChainDynamics, ModelConfig, limbs_platform_effector,
                                point_mass)
from scara_sim.kinematics import UPPER, ForwardKinematicsError, Kinematics, check_singularity
from scara_sim.model_api import Array, check_vector
from scara_sim.params import RobotParams


def build_constraint_tree(p: RobotParams, config: ModelConfig
                      ) -> tuple[pin.Model, dict[str, object], pin.StdVec_RigidConstraintModel]:
    """Mimic-free tree for pinocchio.constraintDynamics (which rejects mimic joints).

    Same limbs, platform and end-effector as `build_tree`; the screw is a helical joint
    (pitch h/2pi) from the end-effector to a nut, and the upper sub-platform is a free PZ
    slider on the lower one, welded to the nut (CONTACT_6D): psi = -phi and
    dz = (h/2pi) psi. The upper mass m_1 is split evenly between nut and slider (they
    move as one body; the nut's spin inertia never acts since the weld stops its spin).
    4 CONTACT_3D constraints close the limbs.
    """
    kin = Kinematics(p)
    model, links, bars, plat, ee = limbs_platform_effector(p, kin, config,
                                                            "parallel_scara_constrained")
    gap = pin.SE3(np.eye(3), np.array([0.0, 0.0, p.platform_gap]))
    nut = model.addJoint(ee, pin.JointModelHZ(kin.screw), gap, "nut")
    # the weld keeps the nut from turning (psi + phi = 0), so its inertia about z never
    # acts; it is nonzero only to keep the tree's mass matrix definite when ee_inertia = 0
    nut_inertia = np.diag([0.0, 0.0, 0.5 * p.m_1 * p.r ** 2])
    model.appendBodyToJoint(nut, pin.Inertia(0.5 * p.m_1, np.zeros(3), nut_inertia),
                            pin.SE3.Identity())
    up = model.addJoint(plat, pin.JointModelPZ(), gap, "upper")
    model.appendBodyToJoint(up, point_mass(0.5 * p.m_1), pin.SE3.Identity())
    cms = pin.StdVec_RigidConstraintModel()
    lwa = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
    end = pin.SE3(np.eye(3), np.array([p.l, 0.0, 0.0]))
    for i in range(4):
        cms.append(pin.RigidConstraintModel(
            pin.ContactType.CONTACT_3D, model, bars[i], end, up if UPPER[i] else plat,
            pin.SE3(np.eye(3), p.r * kin.u[i]), lwa))
    cms.append(pin.RigidConstraintModel(pin.ContactType.CONTACT_6D, model, nut,
                                        pin.SE3.Identity(), up, pin.SE3.Identity(),
                                        pin.ReferenceFrame.LOCAL))
    ids = {"links": links, "bars": bars, "platform": plat, "ee": ee, "nut": nut, "upper": up}
    return model, ids, cms


class ConstraintStepper:
    """pinocchio.constraintDynamics on the mimic-free tree: the plant's stepper, and the
    tests' oracle for ClosedChainDynamics.

    `stabilization` [rad/s] sets Baumgarte gains Kp = w^2, Kd = 2 w on every constraint
    (0: none, the exact constrained acceleration).
    """

    def __init__(self, params: RobotParams, config: ModelConfig | None = None,
                 stabilization: float = 0.0) -> None:
        config = ModelConfig() if config is None else config
        self.primary = ClosedChainDynamics(params, config)
        self.model, ids, self.constraints = build_constraint_tree(params, config)
        self.data = self.model.createData()
        w = float(stabilization)
        if not (np.isfinite(w) and w >= 0.0):
            raise ValueError(f"stabilization must be finite and >= 0, got {stabilization!r}")
        for c in self.constraints:
            c.setBaumgarteCorrectorParameters(pin.BaumgarteCorrectorParameters(w * w, 2.0 * w))
        self.cdata = pin.StdVec_RigidConstraintData()
        for c in self.constraints:
            self.cdata.append(c.createData())
        pin.initConstraintDynamics(self.model, self.data, self.constraints, self.cdata)
        # the weld has 4 structurally zero rows: proximal regularisation mu, which converges
        # in 2 iterations to ~1e-14 relative here (its residual test never passes)
        self.prox = pin.ProximalSettings(1e-12, 1e-8, 3)
        m, pm = self.model, self.primary.model
        self.nv = m.nv
        i_theta = [m.idx_vs[j] for j in ids["links"]]  # type: ignore
        # a (strided) slice when evenly spaced (it is: 0, 3, 6, 9), else an index array
        step = i_theta[1] - i_theta[0]
        evenly = step > 0 and i_theta == list(range(i_theta[0], i_theta[0] + 4 * step, step))
        self.i_theta: slice | Array = (slice(i_theta[0], i_theta[0] + 4 * step, step)
                                       if evenly else np.array(i_theta))
        self._tau_tree = np.zeros(m.nv)
        i_el = np.array([m.idx_vs[j] for j in ids["bars"]])  # type: ignore
        self._i_q1, self._i_q2 = i_el, i_el + 1  # nq = nv for every joint here
        self._a_h = np.zeros((4, 4))
        self._sigma = self.primary.kin.dz_dphi / self.primary.kin.screw  # -1 upper, 0 lower
        # primary v index -> oracle v index for every primary joint but the mimic
        dst, src = [], []
        for j in range(1, pm.njoints):
            name = pm.names[j]
            if name == "upper":
                continue
            jo = m.getJointId(name)
            for k in range(pm.joints[j].nv):
                src.append(pm.idx_vs[j] + k)
                dst.append(m.idx_vs[jo] + k)
        self._src, self._dst = np.array(src), np.array(dst)
        self.i_phi = m.idx_vs[ids["ee"]]  # type: ignore
        self.i_plat = m.idx_vs[ids["platform"]]  # type: ignore
        self.i_nut = m.idx_vs[ids["nut"]]  # type: ignore
        self.i_up = m.idx_vs[ids["upper"]]  # type: ignore
        self.screw = self.primary.kin.screw
        # the check's tables as python scalars, per limb (passes_check, the compiled step):
        # v indices of theta_i and the elbow angles q1_i, q2_i; ((u_x, u_y), (w_x, w_y)) of
        # limb i's frame; sigma_i = dz/dphi / (h/2pi) (-1 upper, 0 lower). Read only.
        idx = np.arange(m.nv)
        self.it_list: list[int] = idx[self.i_theta].tolist()
        self.q1_list: list[int] = self._i_q1.tolist()
        self.q2_list: list[int] = self._i_q2.tolist()
        kin = self.primary.kin
        self.uw = [((float(kin.u[i, 0]), float(kin.u[i, 1])),
                    (float(kin.w[i, 0]), float(kin.w[i, 1]))) for i in range(4)]
        self.sigma_list: list[float] = np.broadcast_to(self._sigma, (4,)).astype(float).tolist()

    def from_primary(self, x: Array) -> Array:
        """A primary q or v (or a) -> the oracle's (nut psi = -phi, slider dz = -(h/2pi) phi)."""
        out = np.zeros(self.nv)
        out[self._dst] = x[self._src]
        out[self.i_nut] = -out[self.i_phi]
        out[self.i_up] = -self.screw * out[self.i_phi]
        return out

    def tree(self, theta: Array, dtheta: Array) -> tuple[Array, Array]:
        """Consistent oracle (q, v) for an actuated state (via the primary's FK and S)."""
        ts = self.primary.tree_state(theta, dtheta)
        return self.from_primary(ts.q), self.from_primary(ts.v)

    def tree_acceleration(self, q: Array, v: Array, tau: Array) -> Array:
        """constraintDynamics with tau on the actuated joints only (returns a new array)."""
        tau_tree = self._tau_tree
        tau_tree[self.i_theta] = tau
        return pin.constraintDynamics(self.model, self.data, q, v, tau_tree, self.constraints,
                                      self.cdata, self.prox)

    def check(self, q: Array) -> None:
        """Assembly-mode and singularity test on an oracle configuration, from the elbow
        angles: with psi = theta + q1, (C - B)/l = cos q2 (cos psi u + sin psi k) + sin q2 w,
        so B_ii/(b l) = sin q1 cos q2 (serial) and A_h follows row by row (parallel); the
        same guard as ClosedChainDynamics (kinematics.check_singularity)."""
        th, q1, q2 = q[self.i_theta], q[self._i_q1], q[self._i_q2]
        psi = th + q1
        cq2 = np.cos(q2)
        dz = cq2 * np.sin(psi)
        if max(dz.tolist()) > 0.0:  # builtin reductions: cheaper than numpy's on 4 values
            raise ForwardKinematicsError(
                f"theta {np.round(th, 6).tolist()} gives the upper assembly mode")
        kin = self.primary.kin
        a_h = self._a_h
        a_h[:, :2] = ((cq2 * np.cos(psi))[:, None] * kin.u[:, :2]
                      + np.sin(q2)[:, None] * kin.w[:, :2])
        a_h[:, 2] = dz
        a_h[:, 3] = dz * self._sigma
        check_singularity(th, a_h, np.sin(q1) * cq2, self.primary.max_cond)

    def passes_check(self, q: Array) -> bool:
        """The decision of `check` in scalar arithmetic (no numpy temporaries): True when
        `check(q)` would pass. The fast plant step calls it and, on False, `check` for the
        error (tests hold the two equal on random and near-singular configurations)."""
        qq = q.tolist()
        cos, sin = math.cos, math.sin
        rows, serial = [], []
        for i in range(4):
            th, q1, q2 = qq[self.it_list[i]], qq[self.q1_list[i]], qq[self.q2_list[i]]
            psi = th + q1
            c2 = cos(q2)
            dz = c2 * sin(psi)
            if dz > 0.0:
                return False
            cp, s2 = c2 * cos(psi), sin(q2)
            (ux, uy), (wx, wy) = self.uw[i]
            rows.append((cp * ux + s2 * wx, cp * uy + s2 * wy, dz, dz * self.sigma_list[i]))
            serial.append(abs(sin(q1) * c2))
        limit = 1.0 / self.primary.max_cond
        if not min(serial) > limit:
            return False
        prod = 1.0
        for r in rows:
            prod *= r[0] * r[0] + r[1] * r[1] + r[2] * r[2] + r[3] * r[3]
        return abs(_det4(rows)) / math.sqrt(prod) > limit

    def forward(self, theta: Array, dtheta: Array, tau: Array) -> Array:
        """ddtheta from constraintDynamics (compare with ClosedChainDynamics.forward)."""
        q, v = self.tree(check_vector(theta, "theta"), check_vector(dtheta, "dtheta"))
        return self.tree_acceleration(q, v, check_vector(tau, "tau"))[self.i_theta]


def _det4(r: list[tuple[float, float, float, float]]) -> float:
    """Determinant of a 4x4 given as rows (Laplace expansion on 2x2 minors)."""
    (a0, a1, a2, a3), (b0, b1, b2, b3), (c0, c1, c2, c3), (d0, d1, d2, d3) = r
    s0, s1, s2 = a0 * b1 - a1 * b0, a0 * b2 - a2 * b0, a0 * b3 - a3 * b0
    s3, s4, s5 = a1 * b2 - a2 * b1, a1 * b3 - a3 * b1, a2 * b3 - a3 * b2
    m23, m13, m12 = c2 * d3 - c3 * d2, c1 * d3 - c3 * d1, c1 * d2 - c2 * d1
    m03, m02, m01 = c0 * d3 - c3 * d0, c0 * d2 - c2 * d0, c0 * d1 - c1 * d0
    return s0 * m23 - s1 * m13 + s2 * m12 + s3 * m03 - s4 * m02 + s5 * m01
