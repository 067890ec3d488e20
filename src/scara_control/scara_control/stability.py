"""Discrete closed-loop stability of the PD loop on a 1 ms zero-order hold.

The plant seen by the feedback is M(q) qdd = u (model feedforward cancels the rest); the
command u_n = -Kp q_{n-d} - Kd qd_{n-d} computed from sample n-d is held over [t_n, t_n+1].
Exact ZOH discretisation of the double integrator:
    q_{n+1}  = q_n + dt qd_n + dt^2/2 M^-1 u_n,    qd_{n+1} = qd_n + dt M^-1 u_n.
The loop is stable when the spectral radius of the closed-loop matrix is below 1. This is
the runtime guard (engine and controller node, before each run); the offline design of the
learning gains is gain_design.py.
For one joint (M = 0.08 kg m^2, Kp = 2.4e4, Kd = 120, dt = 1 ms) the radius is 0.79;
it reaches 1 at M = Kd dt / 2 = 0.06 kg m^2 (Jury: 1 + tr + det = 4 - 2 Kd dt / M).
"""

from __future__ import annotations

import enum
import warnings
from dataclasses import dataclass, replace
from typing import Any, Callable

import numpy as np
from numpy.typing import ArrayLike, NDArray

Array = NDArray[np.float64]


class UnstableLoopError(ValueError):
    """The discrete PD loop is unstable for the configured gains and plant inertia."""


class UnstableLoopWarning(UserWarning):
    """Part of the gain range (e.g. a fuzzy corner) gives an unstable discrete loop."""


class Stability(enum.Enum):
    STABLE = "stable"
    MARGINAL = "marginal"  # nominal gains stable, some corner of the gain range not
    UNSTABLE = "unstable"


@dataclass(frozen=True)
class StabilityReport:
    """Spectral radii along a path (max over the samples checked)."""

    outcome: Stability
    radius_nominal: float  # max over samples, nominal gains
    radius_worst: float  # max over samples and gain-range corners
    worst_corner: tuple[float, float]  # (dKp, dKd) of the worst gain corner
    worst_sample: int  # sample index of the nominal maximum
    min_inertia_diag: float  # smallest diagonal inertia entry seen [kg m^2]
    delay: int  # extra samples of delay assumed

    def as_dict(self) -> dict[str, object]:
        return {"outcome": self.outcome.value, "radius_nominal": self.radius_nominal,
                "radius_worst": self.radius_worst, "worst_corner": list(self.worst_corner),
                "worst_sample": self.worst_sample,
                "min_inertia_diag": self.min_inertia_diag, "delay": self.delay}


def closed_loop_matrix(inertia: ArrayLike, kp: ArrayLike, kd: ArrayLike, dt: float,
                       delay: int = 0) -> Array:
    """Closed-loop transition matrix of the ZOH PD loop, state [q, qd, u-history].

    `inertia` is a scalar or an (n, n) joint-space inertia; `kp`, `kd` scalars, (n,)
    diagonals or (n, n) matrices. `delay` extra samples between measuring and acting.
    """
    m = np.atleast_2d(np.asarray(inertia, dtype=float))
    n = m.shape[0]
    if m.shape != (n, n):
        raise ValueError(f"inertia must be square, got shape {m.shape}")
    if dt <= 0.0:
        raise ValueError(f"dt must be positive, got {dt}")
    if delay < 0:
        raise ValueError(f"delay must be >= 0, got {delay}")
    kp_m, kd_m = gain_matrix(kp, n), gain_matrix(kd, n)
    minv = np.linalg.inv(m)
    eye = np.eye(n)
    a = np.block([[eye, dt * eye], [np.zeros((n, n)), eye]])
    b = np.vstack([0.5 * dt * dt * minv, dt * minv])
    k = np.hstack([kp_m, kd_m])  # u = -k x
    if delay == 0:
        return a - b @ k
    # augmented state [x_n, x_{n-1}, ..., x_{n-delay}]; u_n = -k x_{n-delay}
    s = 2 * n
    size = s * (delay + 1)
    out = np.zeros((size, size))
    out[:s, :s] = a
    out[:s, s * delay:] = -b @ k
    for i in range(delay):
        out[s * (i + 1):s * (i + 2), s * i:s * (i + 1)] = np.eye(s)
    return out


def spectral_radius(inertia: ArrayLike, kp: ArrayLike, kd: ArrayLike, dt: float,
                    delay: int = 0) -> float:
    """Largest eigenvalue modulus of `closed_loop_matrix` (stable when < 1)."""
    return float(np.max(np.abs(np.linalg.eigvals(
        closed_loop_matrix(inertia, kp, kd, dt, delay)))))


def critical_inertia(kp: float, kd: float, dt: float, delay: int = 0,
                     low: float = 1e-4, high: float = 10.0) -> float:
    """Single-joint inertia below which the loop is unstable (bisection on radius = 1)."""
    def unstable(m: float) -> bool:
        return spectral_radius(m, kp, kd, dt, delay) >= 1.0
    if not unstable(low) or unstable(high):
        raise ValueError(f"no stability boundary between {low} and {high} kg m^2")
    for _ in range(60):
        mid = np.sqrt(low * high)
        if unstable(mid):
            low = mid
        else:
            high = mid
    return float(high)


def check_path(inertias: ArrayLike, kp: ArrayLike, kd: ArrayLike, dt: float,
               delay: int = 0,
               corners: tuple[tuple[float, float], ...] = ((0.0, 0.0),)) -> StabilityReport:
    """Spectral radius along a path: inertias (S, n, n), gains (S, n, n) or one set for all
    samples; a corner (dkp, dkd) adds dkp, dkd to every diagonal gain (fuzzy range)."""
    ms = np.asarray(inertias, dtype=float)
    if ms.ndim != 3 or ms.shape[1] != ms.shape[2]:
        raise ValueError(f"inertias must have shape (S, n, n), got {ms.shape}")
    s, n = ms.shape[0], ms.shape[1]
    kps = np.broadcast_to(_gains_per_sample(kp, s, n), (s, n, n))
    kds = np.broadcast_to(_gains_per_sample(kd, s, n), (s, n, n))
    eye = np.eye(n)
    r_nom = np.array([spectral_radius(m, p, d, dt, delay) for m, p, d in zip(ms, kps, kds)])
    worst, worst_corner = float(r_nom.max()), (0.0, 0.0)
    for dkp, dkd in corners:
        for m, p, d in zip(ms, kps, kds):
            r = spectral_radius(m, p + dkp * eye, d + dkd * eye, dt, delay)
            if r > worst:
                worst, worst_corner = r, (float(dkp), float(dkd))
    if r_nom.max() >= 1.0:
        outcome = Stability.UNSTABLE
    elif worst >= 1.0:
        outcome = Stability.MARGINAL
    else:
        outcome = Stability.STABLE
    min_diag = float(np.min(np.diagonal(ms, axis1=1, axis2=2)))
    return StabilityReport(outcome, float(r_nom.max()), worst, worst_corner,
                           int(np.argmax(r_nom)), min_diag, delay)


def check_controller(controller: Any, mass_matrix: Callable[[Array], Array], dt: float,
                     delay: int = 0, stride: int = 10) -> StabilityReport:
    """`check_path` for a controller's loop gains with the plant's inertia at q_d(n)
    (every stride-th sample and the last); worst_sample is a path sample index."""
    idx = np.unique(np.r_[np.arange(0, controller.samples, stride), controller.samples - 1])
    ms = np.array([mass_matrix(controller.q_d[i]) for i in idx])
    gains = [controller.loop_gains(int(i)) for i in idx]
    rep = check_path(ms, np.array([g[0] for g in gains]), np.array([g[1] for g in gains]),
                     dt, delay, controller.gain_corners())
    return replace(rep, worst_sample=int(idx[rep.worst_sample]))


def enforce(report: StabilityReport, action: str = "error") -> None:
    """Raise (action 'error') or warn ('warn') on an unstable loop; warn when marginal."""
    if action not in ("error", "warn", "ignore"):
        raise ValueError(f"stability action must be error, warn or ignore, got {action!r}")
    if action == "ignore":
        return
    if report.outcome is Stability.UNSTABLE:
        msg = (f"discrete PD loop unstable: spectral radius {report.radius_nominal:.3f} >= 1 "
               f"at sample {report.worst_sample} (min joint inertia "
               f"{report.min_inertia_diag:.4f} kg m^2, delay {report.delay})")
        if action == "error":
            raise UnstableLoopError(msg)
        warnings.warn(msg, UnstableLoopWarning, stacklevel=2)
    elif report.outcome is Stability.MARGINAL:
        warnings.warn(
            f"discrete PD loop unstable at gain corner {report.worst_corner}: spectral radius "
            f"{report.radius_worst:.3f} (nominal {report.radius_nominal:.3f})",
            UnstableLoopWarning, stacklevel=2)


def _gains_per_sample(k: ArrayLike, s: int, n: int) -> Array:
    a = np.asarray(k, dtype=float)
    if a.ndim == 3:
        if a.shape != (s, n, n):
            raise ValueError(f"per-sample gains must have shape ({s}, {n}, {n}), got {a.shape}")
        return a
    return gain_matrix(a, n)[None]


def gain_matrix(k: ArrayLike, n: int) -> Array:
    """A scalar, (n,) diagonal or (n, n) gain as an (n, n) matrix."""
    a = np.asarray(k, dtype=float)
    if a.ndim == 0:
        return float(a) * np.eye(n)
    if a.shape == (n,):
        return np.diag(a)
    if a.shape == (n, n):
        return a
    raise ValueError(f"gain must be scalar, ({n},) or ({n}, {n}), got shape {a.shape}")
