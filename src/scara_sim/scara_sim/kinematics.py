"""Kinematics of the four-limb parallel SCARA robot (layout in src/scara_sim/README.md).

Pose X = (x, y, z, phi) [m, m, m, rad]: (x, y, z) is the centre of the lower sub-platform
(limbs 2, 4; the end-effector point), phi the end-effector rotation about z. The upper
sub-platform (limbs 1, 3) sits at z_1 = z + gap - (h / 2 pi) phi (screw pair, Eq. 3d/3e).
Joints theta_i [rad]: proximal link i, measured up from the horizontal (Eq. 3c's cos).

Limb i: actuator axis through A_i = (sx a_x, sy a_y, 0), horizontal, along w_i = u_i x k
with u_i = A_i / |A_i| radial; elbow B_i = A_i + b (cos th u_i + sin th k); platform
attachment C_i = p_j + r u_i; closure |C_i - B_i| = l (the parallelogram's centre line).
Velocity map A(X, th) Xdot = B(X, th) thdot from d/dt of the closure.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from scara_sim.params import RobotParams

Array = NDArray[np.float64]

SIGNS = np.array([[1.0, 1.0], [-1.0, 1.0], [-1.0, -1.0], [1.0, -1.0]])  # (sx, sy) limbs 1..4
UPPER = np.array([True, False, True, False])  # limbs 1 and 3 on the upper sub-platform
K_HAT = np.array([0.0, 0.0, 1.0])


class KinematicsError(ValueError):
    """Base class of kinematic failures."""


class UnreachablePoseError(KinematicsError):
    """A pose outside the workspace: some limb cannot close."""


class SingularConfigurationError(KinematicsError):
    """A configuration at (or too near) a singularity."""


class ForwardKinematicsError(KinematicsError):
    """Newton's method did not converge for the forward kinematics."""


@dataclass(frozen=True)
class Conditioning:
    """Singularity measures at one configuration (see `Kinematics.conditioning`)."""

    cond_jacobian: float  # 2-norm condition number of J_h = A_h^-1 B  [-]
    cond_a: float  # condition number of the parallel (type II) matrix A_h  [-]
    min_b: float  # min |B_ii| / (b l): distance from a serial (type I) singularity  [-]


class Kinematics:
    """Immutable kinematic model built from RobotParams; all methods are pure."""

    def __init__(self, params: RobotParams, max_cond: float = 1.0e3) -> None:
        self.params = params
        self.max_cond = float(max_cond)
        a = np.column_stack([SIGNS[:, 0] * params.a_x, SIGNS[:, 1] * params.a_y,
                             np.zeros(4)])
        self.A_pts: Array = a  # actuator axis points A_i (rows)  [m]
        self.u: Array = a / np.linalg.norm(a, axis=1, keepdims=True)  # radial directions
        self.w: Array = np.cross(self.u, K_HAT)  # actuator axes (right-hand positive theta)
        self.screw = params.h / (2.0 * np.pi)  # [m/rad]
        # dz_j/dphi for each limb's sub-platform: upper -h/2pi, lower 0
        self.dz_dphi: Array = np.where(UPPER, -self.screw, 0.0)

    # -- positions -----------------------------------------------------------------------
    def platform_heights(self, pose: Array) -> Array:
        """z of the sub-platform each limb attaches to, shape (4,)  [m]."""
        base = np.where(UPPER, pose[2] + self.params.platform_gap, pose[2])
        return base + self.dz_dphi * pose[3]

    def attachment_points(self, pose: Array) -> Array:
        """C_i, shape (4, 3)  [m]."""
        pose = np.asarray(pose, dtype=float)
        c = self.params.r * self.u
        c[:, 0] += pose[0]
        c[:, 1] += pose[1]
        c[:, 2] += self.platform_heights(pose)
        return c

    def elbow_points(self, theta: Array) -> Array:
        """B_i, shape (4, 3)  [m]."""
        th = np.asarray(theta, dtype=float)[:, None]
        return self.A_pts + self.params.b * (np.cos(th) * self.u + np.sin(th) * K_HAT)

    def elbow_tangents(self, theta: Array) -> Array:
        """dB_i/dtheta_i, shape (4, 3)  [m/rad]."""
        th = np.asarray(theta, dtype=float)[:, None]
        return self.params.b * (-np.sin(th) * self.u + np.cos(th) * K_HAT)

    def closure(self, pose: Array, theta: Array) -> Array:
        """Loop-closure residuals |C_i - B_i|^2 - l^2, shape (4,)  [m^2]."""
        d = self.attachment_points(pose) - self.elbow_points(theta)
        return np.einsum("ij,ij->i", d, d) - self.params.l ** 2

    # -- inverse / forward kinematics ----------------------------------------------------
    def inverse(self, pose: Array) -> Array:
        """Closed-form IK, elbow-out mode: pose (x, y, z, phi) -> theta (4,)  [rad]."""
        pose = _finite_vector(pose, "pose")
        p = self.params
        d = self.attachment_points(pose) - self.A_pts
        rho = np.einsum("ij,ij->i", d, self.u)
        zeta = d[:, 2]
        big_k = (np.einsum("ij,ij->i", d, d) + p.b ** 2 - p.l ** 2) / (2.0 * p.b)
        radius = np.hypot(rho, zeta)
        ratio = big_k / radius
        bad = np.flatnonzero(np.abs(ratio) > 1.0)
        if bad.size:
            raise UnreachablePoseError(
                f"pose {_fmt(pose)} is unreachable: limb {bad[0] + 1} cannot close "
                f"(|K/R| = {abs(ratio[bad[0]]):.4f} > 1)")
        return np.arctan2(zeta, rho) + np.arccos(ratio)

    def forward(self, theta: Array, guess: Array | None = None, tol: float = 1e-13,
                max_iter: int = 50) -> Array:
        """FK by Newton on the closure equations: theta -> pose (4,).

        `guess` seeds the iteration (default: a pose below the base centre). Raises
        ForwardKinematicsError when it does not converge or lands on the other assembly
        mode (platform above the elbows).
        """
        theta = _finite_vector(theta, "theta")
        x = self.home_guess() if guess is None else np.array(guess, dtype=float)
        scale = self.params.l ** 2
        for _ in range(max_iter):
            res = self.closure(x, theta)
            if np.max(np.abs(res)) < tol * scale:
                break
            jac = 2.0 * self.matrix_a(x, theta)
            try:
                step = np.linalg.solve(jac, res)
            except np.linalg.LinAlgError as exc:
                raise ForwardKinematicsError(
                    f"forward kinematics hit a singular Jacobian at theta {_fmt(theta)}"
                ) from exc
            x = x - step
            if not np.all(np.isfinite(x)):
                break
        else:
            res = self.closure(x, theta)
        if not (np.all(np.isfinite(x)) and np.max(np.abs(res)) < 1e3 * tol * scale):
            raise ForwardKinematicsError(
                f"forward kinematics did not converge for theta {_fmt(theta)}")
        if np.any(self.attachment_points(x)[:, 2] > self.elbow_points(theta)[:, 2]):
            raise ForwardKinematicsError(
                f"forward kinematics for theta {_fmt(theta)} converged to the upper "
                "assembly mode; give a guess near the working pose")
        return x

    def home_guess(self) -> Array:
        """A pose in the working assembly mode, below the base centre."""
        p = self.params
        return np.array([0.0, 0.0, -0.8 * p.l, 0.0])

    # -- first and second order ----------------------------------------------------------
    def matrix_a(self, pose: Array, theta: Array) -> Array:
        """A (4x4): row i = (C_i - B_i)^T dC_i/dX  (A Xdot = B thdot)."""
        d = self.attachment_points(pose) - self.elbow_points(theta)
        return np.column_stack([d, d[:, 2] * self.dz_dphi])

    def matrix_b(self, pose: Array, theta: Array) -> Array:
        """B (4x4, diagonal): B_ii = (C_i - B_i) . dB_i/dtheta_i."""
        d = self.attachment_points(pose) - self.elbow_points(theta)
        return np.diag(np.einsum("ij,ij->i", d, self.elbow_tangents(theta)))

    def jacobian(self, pose: Array, theta: Array) -> Array:
        """J = A^-1 B: thdot -> Xdot (4x4)."""
        return np.linalg.solve(self.matrix_a(pose, theta), self.matrix_b(pose, theta))

    def joint_velocity(self, pose: Array, pose_dot: Array, theta: Array | None = None
                       ) -> Array:
        """thdot = B^-1 A Xdot  [rad/s]."""
        theta = self.inverse(pose) if theta is None else theta
        a, b = self.matrix_a(pose, theta), np.diag(self.matrix_b(pose, theta))
        return (a @ np.asarray(pose_dot, dtype=float)) / b

    def pose_velocity(self, theta: Array, theta_dot: Array, pose: Array | None = None
                      ) -> Array:
        """Xdot = A^-1 B thdot."""
        pose = self.forward(theta) if pose is None else pose
        return self.jacobian(pose, theta) @ np.asarray(theta_dot, dtype=float)

    def _accel_bias(self, pose: Array, pose_dot: Array, theta: Array, theta_dot: Array
                    ) -> Array:
        """c in A Xddot - B thddot = c, from d^2/dt^2 of the closure."""
        p = self.params
        d = self.attachment_points(pose) - self.elbow_points(theta)
        c_dot = np.tile(pose_dot[:3], (4, 1))
        c_dot[:, 2] += self.dz_dphi * pose_dot[3]
        b_dot = self.elbow_tangents(theta) * theta_dot[:, None]
        rel = c_dot - b_dot
        th = theta[:, None]
        b_ddot_vel = -p.b * (np.cos(th) * self.u + np.sin(th) * K_HAT) * theta_dot[:, None] ** 2
        return np.einsum("ij,ij->i", d, b_ddot_vel) - np.einsum("ij,ij->i", rel, rel)

    def joint_acceleration(self, pose: Array, pose_dot: Array, pose_ddot: Array,
                           theta: Array | None = None) -> Array:
        """thddot from Xddot: B thddot = A Xddot - c  [rad/s^2]."""
        pose_dot = np.asarray(pose_dot, dtype=float)
        theta = self.inverse(pose) if theta is None else theta
        theta_dot = self.joint_velocity(pose, pose_dot, theta)
        a, b = self.matrix_a(pose, theta), np.diag(self.matrix_b(pose, theta))
        c = self._accel_bias(pose, pose_dot, theta, theta_dot)
        return (a @ np.asarray(pose_ddot, dtype=float) - c) / b

    def pose_acceleration(self, theta: Array, theta_dot: Array, theta_ddot: Array,
                          pose: Array | None = None) -> Array:
        """Xddot from thddot: A Xddot = B thddot + c."""
        theta_dot = np.asarray(theta_dot, dtype=float)
        pose = self.forward(theta) if pose is None else pose
        a, b = self.matrix_a(pose, theta), self.matrix_b(pose, theta)
        pose_dot = np.linalg.solve(a, b @ theta_dot)
        c = self._accel_bias(pose, pose_dot, theta, theta_dot)
        return np.linalg.solve(a, b @ np.asarray(theta_ddot, dtype=float) + c)

    # -- singularities -------------------------------------------------------------------
    def conditioning(self, pose: Array, theta: Array | None = None) -> Conditioning:
        """Condition numbers with phi scaled to screw travel (h/2pi) so all columns are m."""
        theta = self.inverse(pose) if theta is None else theta
        a_h = self.matrix_a(pose, theta) @ np.diag([1.0, 1.0, 1.0, 1.0 / self.screw])
        b = self.matrix_b(pose, theta)
        min_b = float(np.min(np.abs(np.diag(b)))) / (self.params.b * self.params.l)
        if min_b < 1e-12:
            return Conditioning(np.inf, float(np.linalg.cond(a_h)), min_b)
        j_h = np.linalg.solve(a_h, b)
        return Conditioning(float(np.linalg.cond(j_h)), float(np.linalg.cond(a_h)), min_b)

    def check_regular(self, pose: Array, theta: Array | None = None) -> Conditioning:
        """Raise SingularConfigurationError when cond(J_h) or cond(A_h) exceeds max_cond,
        or min_b (serial measure) is below 1 / max_cond (a symmetric serial singularity
        leaves cond(J_h) finite)."""
        c = self.conditioning(pose, theta)
        worst = max(c.cond_jacobian, c.cond_a, 1.0 / max(c.min_b, 1e-300))
        if not np.isfinite(worst) or worst > self.max_cond:
            raise SingularConfigurationError(
                f"pose {_fmt(pose)} is too near a singularity: condition number "
                f"{worst:.3g} exceeds {self.max_cond:.3g}")
        return c



# -- shared by the dynamics models (lumped.py, dynamics.py) ------------------------------------
def solve_closure(kin: Kinematics, c0: Array, theta: Array, elbows: Array, guess: Array
                  ) -> tuple[Array, Array]:
    """FK: Newton on |C_i - B_i|^2 = l^2 from `guess`; returns (pose, C - B).

    `c0` = C_i - (x, y, z_j) (r u_i, plus the gap on the upper platform). Falls back to
    Kinematics.forward (home guess; raises ForwardKinematicsError) when Newton fails or
    lands on the upper assembly mode.
    """
    l2 = kin.params.l ** 2
    x = np.array(guess, dtype=float)
    d = None
    for _ in range(8):
        c = c0 + x[:3]
        c[:, 2] += kin.dz_dphi * x[3]
        d = c - elbows
        res = np.einsum("ij,ij->i", d, d) - l2
        if max(abs(r) for r in res.tolist()) < 1e-13 * l2:
            break
        a = np.column_stack([d, d[:, 2] * kin.dz_dphi])
        x = x - np.linalg.solve(2.0 * a, res)
        if not np.isfinite(x).all():
            d = None
            break
    else:
        d = None
    if d is None or max(d[:, 2].tolist()) > 0.0:
        x = kin.forward(theta)  # from the home guess; raises for the upper assembly mode
        d = kin.attachment_points(x) - elbows
    return x, d


def check_singularity(theta: Array, a_h: Array, serial: Array, max_cond: float) -> None:
    """The per-step singularity guard of the dynamics models (one implementation).

    `serial` (4,): B_ii / (b l); `a_h` (4x4): A with the phi column in length units (any
    row scaling: the measure is scale-free per row). SingularConfigurationError when the
    serial measure min |serial| or the parallel measure, the Hadamard ratio
    |det A_h| / prod |rows of A_h|, is not above 1 / max_cond.
    """
    limit = 1.0 / max_cond
    min_b = min(abs(v) for v in serial.tolist())
    ratio = abs(float(np.linalg.det(a_h))) / math.sqrt(
        math.prod(np.einsum("ij,ij->i", a_h, a_h).tolist()))
    if not (min_b > limit and ratio > limit):
        raise SingularConfigurationError(
            f"theta {np.round(theta, 6).tolist()} is too near a singularity "
            f"(serial measure {min_b:.3g}, parallel measure {ratio:.3g}, limit {limit:.3g})")

def _finite_vector(v: Array, name: str) -> Array:
    arr = np.asarray(v, dtype=float)
    if arr.shape != (4,):
        raise ValueError(f"{name} must have shape (4,), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {_fmt(arr)}")
    return arr


def _fmt(v: Array) -> str:
    return "[" + ", ".join(f"{float(x):.6g}" for x in np.asarray(v).ravel()) + "]"
