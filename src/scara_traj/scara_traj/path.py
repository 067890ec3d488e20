"""Pick path of the paper's Section 4 and its joint references on the 1 ms grid.

Path shape: lift `lift` (25 mm), travel `travel` (305 mm) horizontally along `heading`,
descend `lift` again; 120 cycles per minute means `duration` = 0.25 s per pick move.
The corner polyline P0 -> P1 = P0 + lift k -> P2 = P3 + lift k -> P3 is smoothed by a
clamped quintic B-spline whose control polygon runs along that polyline (paper: "written
as a B-spline curve for trajectory smoothing"): the curve leaves P0 and reaches P3
vertically, cuts the two upper corners, and (convex hull property) never rises above the
lift nor dips below the start height; seven control points on the top segment make two
spans exactly flat at the full lift height. phi (x4) is part of the same spline; the
rotation happens during the horizontal travel.

Time law: sigma = s(tau), tau = t / T, s the 7th-order polynomial with zero velocity,
acceleration and jerk at both ends, acting on the normalised xyz arc length sigma of the
spline (u = u(sigma) by Newton on a Gauss-Legendre arc-length table); pose derivatives by
the chain rule with exact B-spline derivatives (BSpline.derivative). Joint references:
closed-form IK for q_d, the velocity map (A Xdot = B thdot) for dq_d and its time
derivative for ddq_d, never finite differences. Grid: dt, N = round(T / dt) + 1 samples
including both ends, t_n = n dt.
Size: the spline, its time law and the joint references are one construction (Section 4).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path as FilePath

import numpy as np
from numpy.polynomial import Polynomial
from numpy.typing import NDArray
from scipy.interpolate import BSpline

from scara_common.config import ParameterError, build, load_ros_params, param
from scara_sim.kinematics import Kinematics, KinematicsError
from scara_sim.params import PARAMS_DIR

Array = NDArray[np.float64]

DEGREE = 5  # quintic B-spline: C4 geometry, so the Cartesian jerk is continuous
TOP_SPANS = 6  # the top segment is cut into 6 pieces: 7 control points on it
ARC_SUBDIV = 32  # sub-intervals per knot span of the arc-length table
NEWTON_ITER = 6  # Newton steps for u(sigma)
GRID_TOL = 1e-9  # |T/dt - round(T/dt)| allowed, in samples
MAX_SAMPLES = 1_000_000  # samples of one path (10 s at 10 us): beyond, arrays of many GB
# s(tau) = 35 tau^4 - 84 tau^5 + 70 tau^6 - 20 tau^7: s(0)=0, s(1)=1, s', s'', s''' = 0 at ends
TIME_LAW = Polynomial([0.0, 0.0, 0.0, 0.0, 35.0, -84.0, 70.0, -20.0])


class PathError(ValueError):
    """A path refused before any motion: outside the workspace or near a singularity."""


@dataclass(frozen=True)
class PathConfig:
    """The pick path (`path.*` in params/trajectory.yaml, node `trajectory`)."""

    start: tuple[float, ...] = param(
        (-0.1525, 0.0, -0.55, 0.0),
        "start pose (x, y, z, phi) of the end-effector; the end pose is start + travel "
        "along heading, same z, phi + rotation", "m, m, m, rad")
    lift: float = param(0.025, "height of the lift above the start (and end) pose", "m",
                        0.0, 0.2)
    travel: float = param(0.305, "horizontal distance from the start to the end pose", "m",
                          0.0, 1.0)
    heading: float = param(0.0, "direction of the travel in the xy-plane, from +x", "rad",
                           -math.pi, math.pi)
    rotation: float = param(0.0, "end-effector rotation from start to end (phi change)",
                            "rad", -math.pi, math.pi)
    duration: float = param(0.25, "travelling time of one pick move (120 CPM: 0.25 s)", "s",
                            0.0, 10.0)
    dt: float = param(1.0e-3, "sample time of the reference grid", "s", 0.0, 0.1)
    max_cond: float = param(
        10.0, "refuse the path where cond(J_h) or cond(A_h) exceeds this (well-conditioned "
        "part of the workspace)", "", 1.0)

    def __post_init__(self) -> None:
        if len(self.start) != 4:
            raise ParameterError(
                f"parameter 'path.start' must have 4 entries (x, y, z, phi), "
                f"got {len(self.start)}")
        for i, v in enumerate(self.start):
            _require_finite(f"path.start[{i}]", v)
        for name in ("lift", "travel", "heading", "rotation", "duration", "dt", "max_cond"):
            _require_finite(f"path.{name}", getattr(self, name))
        for name in ("lift", "travel", "duration", "dt"):
            value = getattr(self, name)
            if value <= 0.0:
                raise ParameterError(f"parameter 'path.{name}' must be positive, got {value!r}")
        if self.max_cond < 1.0:
            raise ParameterError(
                f"parameter 'path.max_cond' must be at least 1, got {self.max_cond!r}")
        steps = self.duration / self.dt
        if abs(steps - round(steps)) > GRID_TOL * max(1.0, steps) or round(steps) < 1:
            raise ParameterError(
                f"parameter 'path.duration' = {self.duration!r} is not a whole number of "
                f"samples of path.dt = {self.dt!r}")
        if steps > MAX_SAMPLES:
            raise ParameterError(
                f"parameter 'path.dt' = {self.dt!r} gives {steps:.3g} samples over "
                f"path.duration = {self.duration!r} s (at most {MAX_SAMPLES})")

    @property
    def n_samples(self) -> int:
        """N = round(T / dt) + 1, both ends included."""
        return int(round(self.duration / self.dt)) + 1

    @property
    def start_pose(self) -> Array:
        return np.array(self.start, dtype=float)

    @property
    def end_pose(self) -> Array:
        """start + travel (cos heading, sin heading, 0) with phi + rotation."""
        p = self.start_pose
        p[0] += self.travel * math.cos(self.heading)
        p[1] += self.travel * math.sin(self.heading)
        p[3] += self.rotation
        return p


def _require_finite(name: str, value: float) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ParameterError(f"parameter '{name}' must be a number, got {value!r}")
    if not math.isfinite(value):
        raise ParameterError(f"parameter '{name}' must be finite, got {value!r}")


def load_path_config(path: str | FilePath | None = None, node_name: str = "trajectory"
                     ) -> PathConfig:
    """PathConfig from a ROS 2 params file (default params/trajectory.yaml, `path.*`)."""
    path = PARAMS_DIR / "trajectory.yaml" if path is None else FilePath(path)
    return build(PathConfig, load_ros_params(path, node_name), "path.")


def control_points(config: PathConfig) -> Array:
    """Control polygon (n, 4) along the corner polyline P0, P1, P2, P3 (see module doc)."""
    p0, p3 = config.start_pose, config.end_pose
    up = np.array([0.0, 0.0, config.lift, 0.0])
    p1, p2 = p0 + up, p3 + up
    p2_top = p2.copy()
    p2_top[3] = p0[3]  # phi is interpolated along the top from its start value
    pts = [p0, p0 + 0.5 * up]
    for j in range(TOP_SPANS + 1):
        f = j / TOP_SPANS
        pt = p1 + f * (p2_top - p1)
        pt[3] = p0[3] + f * config.rotation
        pts.append(pt)
    pts += [p3 + 0.5 * up, p3]
    return np.array(pts)


def knot_vector(points: Array, degree: int = DEGREE) -> Array:
    """Clamped knots by averaging chord-length parameters (de Boor / Piegl-Tiller 9.8)."""
    n = len(points)
    chords = np.linalg.norm(np.diff(points[:, :3], axis=0), axis=1)
    ubar = np.concatenate([[0.0], np.cumsum(chords)]) / np.sum(chords)
    inner = [np.mean(ubar[j:j + degree]) for j in range(1, n - degree)]
    return np.concatenate([np.zeros(degree + 1), inner, np.ones(degree + 1)])


class PickPath:
    """The smoothed pick path and its time law: pose and derivatives at any time.

    The spline C(u) is re-parametrised by its xyz arc length, u = u(sigma), and the time
    law acts on sigma = s(tau): the Cartesian speed is exactly L s'(tau) / T, a bell
    without the bumps a raw spline parameter gives at the corners.
    """

    def __init__(self, config: PathConfig) -> None:
        self.config = config
        self.points = control_points(config)
        self.knots = knot_vector(self.points)
        self.spline = BSpline(self.knots, self.points, DEGREE, extrapolate=False)
        self._d = [self.spline.derivative(k) for k in (1, 2, 3)]
        self._s = [TIME_LAW.deriv(k) for k in range(4)]
        breaks = np.unique(self.knots)
        self._u_tab = np.unique(np.concatenate(
            [np.linspace(a, b, ARC_SUBDIV + 1) for a, b in zip(breaks[:-1], breaks[1:])]))
        pieces = self._integral(self._u_tab[:-1], self._u_tab[1:])
        self._len_tab = np.concatenate([[0.0], np.cumsum(pieces)])
        self.length = float(self._len_tab[-1])  # xyz arc length L [m]

    def _speed(self, u: Array) -> Array:
        """g(u) = |dC_xyz/du|  [m]."""
        return np.linalg.norm(self._d[0](u)[:, :3], axis=1)

    def _integral(self, a: Array, b: Array) -> Array:
        """int_a^b g(u) du by 8-point Gauss-Legendre (a, b in one knot span)."""
        x, w = np.polynomial.legendre.leggauss(8)
        half, mid = 0.5 * (b - a), 0.5 * (b + a)
        nodes = mid[:, None] + half[:, None] * x[None, :]
        g = self._speed(nodes.ravel()).reshape(nodes.shape)
        return half * (g @ w)

    def arc_fraction(self, u: Array) -> Array:
        """sigma(u): xyz arc length from the start to C(u), over L."""
        u = np.clip(np.asarray(u, dtype=float), 0.0, 1.0)
        j = np.clip(np.searchsorted(self._u_tab, u, side="right") - 1,
                    0, len(self._u_tab) - 2)
        return (self._len_tab[j] + self._integral(self._u_tab[j], u)) / self.length

    def parameter(self, sigma: Array) -> Array:
        """u with arc length L sigma from the start, by Newton on the tabulated integral."""
        target = np.clip(np.asarray(sigma, dtype=float), 0.0, 1.0) * self.length
        j = np.clip(np.searchsorted(self._len_tab, target, side="right") - 1,
                    0, len(self._u_tab) - 2)
        lo, hi = self._u_tab[j], self._u_tab[j + 1]
        frac = (target - self._len_tab[j]) / (self._len_tab[j + 1] - self._len_tab[j])
        u = lo + frac * (hi - lo)
        for _ in range(NEWTON_ITER):
            resid = self._len_tab[j] + self._integral(lo, u) - target
            u = np.clip(u - resid / self._speed(u), lo, hi)
        return u

    def time_law(self, tau: Array) -> tuple[Array, Array, Array, Array]:
        """sigma = s(tau) and its time derivatives (sigma, dsigma/dt, d2, d3)."""
        big_t = self.config.duration
        s0, s1, s2, s3 = (law(tau) for law in self._s)
        return s0, s1 / big_t, s2 / big_t ** 2, s3 / big_t ** 3

    def evaluate(self, tau: Array) -> tuple[Array, Array, Array, Array]:
        """Pose, velocity, acceleration, jerk (each (len(tau), 4)) at tau = t / T in [0, 1]."""
        tau = np.clip(np.atleast_1d(np.asarray(tau, dtype=float)), 0.0, 1.0)
        sig, sd, sdd, sddd = self.time_law(tau)
        u = self.parameter(sig)
        c0 = self.spline(u)
        c1, c2, c3 = (d(u) for d in self._d)
        # u(sigma): u' = L/g, u'' = -L^2 g_u/g^3, u''' = -L^3 (g_uu/g^4 - 3 g_u^2/g^5)
        big_l = self.length
        g = np.linalg.norm(c1[:, :3], axis=1)
        g_u = np.einsum("ij,ij->i", c1[:, :3], c2[:, :3]) / g
        g_uu = (np.einsum("ij,ij->i", c2[:, :3], c2[:, :3])
                + np.einsum("ij,ij->i", c1[:, :3], c3[:, :3])) / g - g_u ** 2 / g
        u1 = big_l / g
        u2 = -big_l ** 2 * g_u / g ** 3
        u3 = -big_l ** 3 * (g_uu / g ** 4 - 3.0 * g_u ** 2 / g ** 5)
        ud = (u1 * sd)[:, None]
        udd = (u2 * sd ** 2 + u1 * sdd)[:, None]
        uddd = (u3 * sd ** 3 + 3.0 * u2 * sd * sdd + u1 * sddd)[:, None]
        vel = c1 * ud
        acc = c2 * ud ** 2 + c1 * udd
        jerk = c3 * ud ** 3 + 3.0 * c2 * ud * udd + c1 * uddd
        return c0, vel, acc, jerk


@dataclass(frozen=True)
class PathReport:
    """Figures of one reference (SI; *_deg fields in degrees for reports)."""

    n_samples: int
    duration: float  # [s]
    path_length: float  # arc length of the smoothed xyz curve [m]
    peak_lift: float  # max z above the start height [m]
    peak_speed: float  # max |d(x, y, z)/dt| [m/s]
    peak_accel: float  # max |d2(x, y, z)/dt2| [m/s^2]
    peak_jerk: float  # max |d3(x, y, z)/dt3| [m/s^3]
    peak_joint_speed: tuple[float, ...]  # per joint [rad/s]
    peak_joint_accel: tuple[float, ...]  # per joint [rad/s^2]
    worst_cond: float  # max over samples of max(cond(J_h), cond(A_h)) [-]
    worst_cond_time: float  # [s]
    min_serial_margin: float  # min over samples of Conditioning.min_b [-]
    start_pose: tuple[float, ...]
    end_pose: tuple[float, ...]

    @property
    def peak_joint_speed_deg(self) -> tuple[float, ...]:
        return tuple(math.degrees(v) for v in self.peak_joint_speed)

    @property
    def peak_joint_accel_deg(self) -> tuple[float, ...]:
        return tuple(math.degrees(v) for v in self.peak_joint_accel)


@dataclass(frozen=True, eq=False)
class JointReference:
    """Desired motion on the sample grid; arrays are read-only, shape (N,) or (N, 4)."""

    t: Array  # [s]
    q: Array  # q_d [rad]
    dq: Array  # dq_d [rad/s]
    ddq: Array  # ddq_d [rad/s^2]
    pose: Array  # X_d = (x, y, z, phi) [m, rad]
    pose_dot: Array
    pose_ddot: Array
    dt: float  # [s]
    # extras filled by make_reference; optional so consumers may build a reference by hand
    pose_dddot: Array | None = field(default=None, repr=False)  # Cartesian jerk
    report: PathReport | None = field(default=None, repr=False)
    config: PathConfig | None = field(default=None, repr=False)

    @property
    def n_samples(self) -> int:
        return int(self.t.shape[0])


def make_reference(config: PathConfig, kinematics: Kinematics) -> JointReference:
    """Joint references of the pick path; PathError names the first bad time and pose."""
    path = PickPath(config)
    n = config.n_samples
    idx = np.arange(n)
    t = idx * config.dt
    pose, vel, acc, jerk = path.evaluate(idx / (n - 1))
    q, dq, ddq = (np.empty((n, 4)) for _ in range(3))
    worst, worst_t, min_b = 0.0, 0.0, math.inf
    for i in range(n):
        try:
            q[i] = kinematics.inverse(pose[i])
            c = kinematics.conditioning(pose[i], q[i])
        except KinematicsError as exc:
            raise PathError(
                f"path leaves the workspace at t = {t[i]:.3f} s, pose {_fmt(pose[i])}: "
                f"{exc}") from exc
        cond = max(c.cond_jacobian, c.cond_a)
        if not math.isfinite(cond) or cond > config.max_cond:
            raise PathError(
                f"path nears a singularity at t = {t[i]:.3f} s, pose {_fmt(pose[i])}: "
                f"condition number {cond:.4g} exceeds path.max_cond = {config.max_cond:g}")
        if cond > worst:
            worst, worst_t = cond, float(t[i])
        min_b = min(min_b, c.min_b)
        dq[i] = kinematics.joint_velocity(pose[i], vel[i], q[i])
        ddq[i] = kinematics.joint_acceleration(pose[i], vel[i], acc[i], q[i])
    report = PathReport(
        n_samples=n, duration=config.duration, path_length=path.length,
        peak_lift=float(np.max(pose[:, 2]) - pose[0, 2]),
        peak_speed=_peak_norm(vel), peak_accel=_peak_norm(acc), peak_jerk=_peak_norm(jerk),
        peak_joint_speed=tuple(float(v) for v in np.max(np.abs(dq), axis=0)),
        peak_joint_accel=tuple(float(v) for v in np.max(np.abs(ddq), axis=0)),
        worst_cond=worst, worst_cond_time=worst_t, min_serial_margin=float(min_b),
        start_pose=tuple(float(v) for v in pose[0]),
        end_pose=tuple(float(v) for v in pose[-1]))
    arrays = [t, q, dq, ddq, pose, vel, acc, jerk]
    for a in arrays:
        a.flags.writeable = False
    return JointReference(t=t, q=q, dq=dq, ddq=ddq, pose=pose, pose_dot=vel, pose_ddot=acc,
                          dt=config.dt, pose_dddot=jerk, report=report, config=config)


def dense_times(config: PathConfig, points: int) -> Array:
    """t_n + j dt / points for every interval n and j = 0..points-1, then t_N-1  [s]."""
    if not (isinstance(points, int) and points >= 1):
        raise PathError(f"points per interval must be an integer >= 1, got {points!r}")
    count = (config.n_samples - 1) * points + 1
    return np.arange(count) * (config.dt / points)


def dense_reference(config: PathConfig, kinematics: Kinematics, points: int) -> Array:
    """q_d at `dense_times`: the B-spline path and the inverse kinematics themselves (not
    an interpolation of the samples), shape ((N - 1) points + 1, 4)  [rad]."""
    t = dense_times(config, points)
    pose = PickPath(config).evaluate(np.arange(t.size) / (t.size - 1))[0]
    q = np.empty((t.size, 4))
    for i, p in enumerate(pose):
        try:
            q[i] = kinematics.inverse(p)
        except KinematicsError as exc:
            raise PathError(f"path leaves the workspace between samples at t = {t[i]:.5f} s, "
                            f"pose {_fmt(p)}: {exc}") from exc
    q.flags.writeable = False
    return q


def _peak_norm(v: Array) -> float:
    return float(np.max(np.linalg.norm(v[:, :3], axis=1)))


def _fmt(v: Array) -> str:
    return "[" + ", ".join(f"{float(x):.4f}" for x in np.asarray(v).ravel()) + "]"
