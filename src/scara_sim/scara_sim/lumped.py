"""The paper's lumped dynamic model, Eq. (2)-(3): the controller's nominal model.

Reading of Eq. (2)-(3) (documented in src/scara_sim/README.md):

* J = A^-1 B maps thdot to the pose rate Xdot (kinematics). Sub-platform j's velocity is
  S_j Xdot with S_2 = [I3 0] (lower, at (x, y, z)) and S_1 = [I3, -(h/2pi) k] (upper, at
  z + gap - (h/2pi) phi); J_j = S_j J, padded with a zero 4th row to 4x4 (Eq. 3d/3e).
* M_j = (m_j + 2 m_l) diag[1, 1, 1, 0] (Eq. 3a): half of each of the platform's limbs' two
  bars is lumped at the platform. I_b = (m_b/3 + m_l) b^2 I_4 (Eq. 3b): the proximal rod about
  its axis plus the other half of the bars at the elbow.
* M = J_1^T M_1 J_1 + J_2^T M_2 J_2 + I_b (Eq. 2a); C = sum_j J_j^T M_j Jdot_j (Eq. 2b).
* Eq. (2c) reads J_1^T M_2, a typo for M_1, and omits b and g in M_b g; the consistent
  gravity (the gradient of the potential) is
  G = sum_j J_j^T M_j g (0, 0, 1, 0) + (m_b/2 + m_l) b g cos(theta_i).

Linear in the parameters (Property 3): tau = Y(theta, dtheta, ddtheta) p with
p = (m_1 + 2 m_l, m_2 + 2 m_l, (m_b/3 + m_l) b^2, (m_b/2 + m_l) b g).

Beyond the paper: `ee_inertia` I_e (default 0, the paper's model) adds the end-effector's
rotation about z, which Eq. 3a's diag[1, 1, 1, 0] leaves out: T += 1/2 I_e phidot^2 with
phidot = J_phi thdot (the screw reflects I_e by (2 pi / h)^2 onto the platforms' relative
height). It enters M, C dtheta and the energy, not the regressor Y (the paper's 4 parameters).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from scara_sim.kinematics import (UPPER, Kinematics, SingularConfigurationError,
                                  check_singularity, solve_closure)
from scara_sim.model_api import Array, Energy, check_vector
from scara_sim.params import RobotParams

E_Z = np.array([0.0, 0.0, 1.0])


@dataclass(frozen=True)
class LumpedParameters:
    """The four base parameters of the lumped model (Property 3's parameter vector)."""

    mu_1: float  # m_1 + 2 m_l, upper sub-platform with half of limbs 1, 3's bars  [kg]
    mu_2: float  # m_2 + 2 m_l, lower sub-platform with half of limbs 2, 4's bars  [kg]
    inertia_b: float  # (m_b/3 + m_l) b^2, each joint's rotor-side inertia  [kg m^2]
    gravity_b: float  # (m_b/2 + m_l) b g, each joint's gravity moment amplitude  [N m]

    @classmethod
    def from_robot(cls, p: RobotParams) -> "LumpedParameters":
        """Eq. (3a)-(3c) evaluated for RobotParams `p`."""
        return cls(p.m_1 + 2.0 * p.m_l, p.m_2 + 2.0 * p.m_l,
                   (p.m_b / 3.0 + p.m_l) * p.b ** 2, (p.m_b / 2.0 + p.m_l) * p.b * p.g)

    def vector(self) -> Array:
        """(mu_1, mu_2, inertia_b, gravity_b) as an array."""
        return np.array([self.mu_1, self.mu_2, self.inertia_b, self.gravity_b])


@dataclass(frozen=True)
class LumpedTerms:
    """Kinematic quantities of one state, shared by every lumped-model output."""

    pose: Array  # (x, y, z, phi)
    jac: tuple[Array, Array]  # J_1, J_2 as 3x4 (upper, lower sub-platform velocity maps)
    drift: tuple[Array, Array]  # Jdot_j dtheta: platform accelerations at ddtheta = 0
    phi_row: Array  # J_phi (4,): phidot = J_phi thdot
    phi_drift: float  # Jdot_phi thdot (0 without dtheta)


class LumpedDynamics:
    """Eq. (2)-(3) for the robot described by `params` (the controller's own copy).

    The FK that each call needs starts from the home pose (no warm start: an output depends
    only on the call's arguments, bit for bit; tested). `max_cond` sets the
    singularity limit 1/max_cond on the serial measure min|B_ii|/(b l) and the parallel
    measure (Hadamard ratio of A_h) before SingularConfigurationError.
    """

    def __init__(self, params: RobotParams, max_cond: float = 1.0e3,
                 ee_inertia: float = 0.0) -> None:
        if not isinstance(params, RobotParams):
            raise TypeError(f"params must be a RobotParams, got {type(params).__name__}")
        if not (np.isfinite(ee_inertia) and ee_inertia >= 0.0):
            raise ValueError(f"ee_inertia must be finite and >= 0, got {ee_inertia!r}")
        self.params = params
        self.ee_inertia = float(ee_inertia)
        self.kin = Kinematics(params, max_cond=max_cond)
        self.base = LumpedParameters.from_robot(params)
        self._s = [np.array([[1.0, 0, 0, 0], [0, 1.0, 0, 0], [0, 0, 1.0, -self.kin.screw]]),
                   np.array([[1.0, 0, 0, 0], [0, 1.0, 0, 0], [0, 0, 1.0, 0.0]])]
        self.max_cond = float(max_cond)
        self._home = self.kin.home_guess()  # FK start: the same for every call (no warm start)
        self._c0 = params.r * self.kin.u  # C_i - (x, y, z_j)
        self._c0[UPPER, 2] += params.platform_gap
        sel = np.zeros((4, 3, 4))  # velocity of C_i = sel_i Xdot
        sel[:, :, :3] = np.eye(3)
        sel[:, 2, 3] = self.kin.dz_dphi
        self._sel = sel

    # -- kinematic helpers ---------------------------------------------------------------
    def pose(self, theta: Array) -> Array:
        """FK (Newton from the home pose)."""
        theta = check_vector(theta, "theta")
        return self._terms(theta, None, check=False).pose

    def _terms(self, theta: Array, dtheta: Array | None, check: bool = True) -> LumpedTerms:
        p, kin = self.params, self.kin
        cth, sth = np.cos(theta)[:, None], np.sin(theta)[:, None]
        radial = cth * kin.u + sth * E_Z
        tang = p.b * (cth * E_Z - sth * kin.u)  # dB_i / dtheta_i
        pose, d = solve_closure(kin, self._c0, theta, kin.A_pts + p.b * radial, self._home)
        a = np.column_stack([d, d[:, 2] * kin.dz_dphi])
        bdiag = np.einsum("ij,ij->i", d, tang)
        if check:
            a_h = a.copy()
            a_h[:, 3] /= kin.screw
            check_singularity(theta, a_h, bdiag / (p.b * p.l), self.max_cond)
        try:
            a_inv = np.linalg.inv(a)
        except np.linalg.LinAlgError as exc:
            raise SingularConfigurationError(
                f"theta {theta.tolist()} is a singular configuration") from exc
        jac = a_inv * bdiag  # Xdot = J thdot = A^-1 B thdot
        j1, j2 = self._s[0] @ jac, self._s[1] @ jac
        if dtheta is None:
            z = np.zeros(3)
            return LumpedTerms(pose, (j1, j2), (z, z), jac[3], 0.0)
        # pose acceleration at ddtheta = 0 (second derivative of the closure):
        # A Xdd0 = (C - B) . Bdd0 - |Cdot - Bdot|^2, Bdd0 = -b thdot^2 radial
        xdot = jac @ dtheta
        rel = self._sel @ xdot - tang * dtheta[:, None]
        xdd0 = a_inv @ (-p.b * dtheta * dtheta * np.einsum("ij,ij->i", d, radial)
                        - np.einsum("ij,ij->i", rel, rel))
        return LumpedTerms(pose, (j1, j2), (self._s[0] @ xdd0, self._s[1] @ xdd0), jac[3],
                           float(xdd0[3]))

    def platform_masses(self) -> tuple[Array, Array]:
        """(M_1, M_2) of Eq. (3a), 4x4."""
        d = np.diag([1.0, 1.0, 1.0, 0.0])
        return self.base.mu_1 * d, self.base.mu_2 * d

    # -- DynamicsModel -------------------------------------------------------------------
    def mass_matrix(self, theta: Array) -> Array:
        """Eq. (2a)."""
        t = self._terms(check_vector(theta, "theta"), None)
        return self._mass(t)

    def _mass(self, t: LumpedTerms) -> Array:
        b = self.base
        j1, j2 = t.jac
        m = b.mu_1 * j1.T @ j1 + b.mu_2 * j2.T @ j2 + b.inertia_b * np.eye(4)
        if self.ee_inertia:
            m += self.ee_inertia * np.outer(t.phi_row, t.phi_row)
        return m

    def coriolis_matrix(self, theta: Array, dtheta: Array) -> Array:
        """C(theta, dtheta) = sum_j J_j^T M_j Jdot_j (Eq. 2b), 4x4."""
        theta = check_vector(theta, "theta")
        dtheta = check_vector(dtheta, "dtheta")
        t = self._terms(theta, None)
        pose = t.pose
        kin = self.kin
        a = kin.matrix_a(pose, theta)
        xdot = np.linalg.solve(a, kin.matrix_b(pose, theta) @ dtheta)
        # Jdot = A^-1 (Bdot - Adot J), with Adot, Bdot from d/dt of the rows of A and B
        d = kin.attachment_points(pose) - kin.elbow_points(theta)
        c_dot = np.tile(xdot[:3], (4, 1))
        c_dot[:, 2] += kin.dz_dphi * xdot[3]
        dd = c_dot - kin.elbow_tangents(theta) * dtheta[:, None]  # d/dt (C_i - B_i)
        a_dot = np.column_stack([dd, dd[:, 2] * kin.dz_dphi])
        th = theta[:, None]
        tan = kin.elbow_tangents(theta)
        tan_dot = -self.params.b * (np.cos(th) * kin.u + np.sin(th) * E_Z) * dtheta[:, None]
        b_dot = np.diag(np.einsum("ij,ij->i", dd, tan) + np.einsum("ij,ij->i", d, tan_dot))
        jac = np.linalg.solve(a, kin.matrix_b(pose, theta))
        jac_dot = np.linalg.solve(a, b_dot - a_dot @ jac)
        j1, j2 = t.jac
        return (self.base.mu_1 * j1.T @ (self._s[0] @ jac_dot)
                + self.base.mu_2 * j2.T @ (self._s[1] @ jac_dot)
                + self.ee_inertia * np.outer(t.phi_row, jac_dot[3]))

    def gravity(self, theta: Array) -> Array:
        """G(theta): corrected Eq. (2c), see the module docstring."""
        theta = check_vector(theta, "theta")
        return self._gravity(theta, self._terms(theta, None))

    def _gravity(self, theta: Array, t: LumpedTerms) -> Array:
        b, g = self.base, self.params.g
        j1, j2 = t.jac
        return g * (b.mu_1 * j1[2] + b.mu_2 * j2[2]) + b.gravity_b * np.cos(theta)

    def bias(self, theta: Array, dtheta: Array) -> Array:
        """C dtheta + G."""
        theta = check_vector(theta, "theta")
        dtheta = check_vector(dtheta, "dtheta")
        t = self._terms(theta, dtheta)
        return self._bias(theta, t)

    def _bias(self, theta: Array, t: LumpedTerms) -> Array:
        b = self.base
        (j1, j2), (a1, a2) = t.jac, t.drift
        out = b.mu_1 * j1.T @ a1 + b.mu_2 * j2.T @ a2 + self._gravity(theta, t)
        if self.ee_inertia:
            out += self.ee_inertia * t.phi_drift * t.phi_row
        return out

    def forward(self, theta: Array, dtheta: Array, tau: Array) -> Array:
        """ddtheta = M^-1 (tau - C dtheta - G)."""
        theta = check_vector(theta, "theta")
        dtheta = check_vector(dtheta, "dtheta")
        tau = check_vector(tau, "tau")
        t = self._terms(theta, dtheta)
        return np.linalg.solve(self._mass(t), tau - self._bias(theta, t))

    def inverse(self, theta: Array, dtheta: Array, ddtheta: Array) -> Array:
        """tau = M ddtheta + C dtheta + G (Eq. 1 without omega)."""
        theta = check_vector(theta, "theta")
        dtheta = check_vector(dtheta, "dtheta")
        ddtheta = check_vector(ddtheta, "ddtheta")
        t = self._terms(theta, dtheta)
        return self._mass(t) @ ddtheta + self._bias(theta, t)

    def energy(self, theta: Array, dtheta: Array) -> Energy:
        """T = 1/2 dtheta^T M dtheta; V = sum_j mu_j g z_j + (m_b/2 + m_l) b g sum sin(theta)."""
        theta = check_vector(theta, "theta")
        dtheta = check_vector(dtheta, "dtheta")
        t = self._terms(theta, None)
        b, p = self.base, self.params
        z_2 = t.pose[2]
        z_1 = z_2 + p.platform_gap - self.kin.screw * t.pose[3]
        kinetic = 0.5 * float(dtheta @ self._mass(t) @ dtheta)  # includes 1/2 I_e phidot^2
        potential = float(p.g * (b.mu_1 * z_1 + b.mu_2 * z_2)
                          + b.gravity_b * np.sum(np.sin(theta)))
        return Energy(kinetic, potential)

    # -- Property 3 ------------------------------------------------------------------------
    def parameter_vector(self) -> Array:
        """p = (m_1 + 2 m_l, m_2 + 2 m_l, (m_b/3 + m_l) b^2, (m_b/2 + m_l) b g)."""
        return self.base.vector()

    def regressor(self, theta: Array, dtheta: Array, ddtheta: Array) -> Array:
        """Y (4x4) with Y @ parameter_vector() == inverse(theta, dtheta, ddtheta).

        Columns: J_1^T (J_1 ddtheta + Jdot_1 dtheta + g k), the same for J_2, ddtheta and
        cos(theta). g is taken from the params (known, not identified). With ee_inertia > 0,
        inverse() = Y p + I_e J_phi^T (J_phi ddtheta + Jdot_phi dtheta).
        """
        theta = check_vector(theta, "theta")
        dtheta = check_vector(dtheta, "dtheta")
        ddtheta = check_vector(ddtheta, "ddtheta")
        t = self._terms(theta, dtheta)
        g = self.params.g * E_Z
        cols = [j.T @ (j @ ddtheta + a + g) for j, a in zip(t.jac, t.drift)]
        return np.column_stack(cols + [ddtheta, np.cos(theta)])

