"""Discrete closed-loop stability of the PD loop on a 1 ms zero-order hold.

The plant seen by the feedback is M(q) qdd = u (model feedforward cancels the rest); the
command u_n = -Kp q_{n-d} - Kd qd_{n-d} computed from sample n-d is held over [t_n, t_n+1].
Exact ZOH discretisation of the double integrator:
    q_{n+1}  = q_n + dt qd_n + dt^2/2 M^-1 u_n,    qd_{n+1} = qd_n + dt M^-1 u_n.
The loop is stable when the spectral radius of the closed-loop matrix is below 1.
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
    kp_m, kd_m = _gain_matrix(kp, n), _gain_matrix(kd, n)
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
    return _gain_matrix(a, n)[None]


def _gain_matrix(k: ArrayLike, n: int) -> Array:
    a = np.asarray(k, dtype=float)
    if a.ndim == 0:
        return float(a) * np.eye(n)
    if a.shape == (n,):
        return np.diag(a)
    if a.shape == (n, n):
        return a
    raise ValueError(f"gain must be scalar, ({n},) or ({n}, {n}), got shape {a.shape}")


# -- lifted (N-sample) learning operator ---------------------------------------------------
def lifted_response(model: Any, q_d: ArrayLike, dq_d: ArrayLike, ddq_d: ArrayLike,
                    kp: ArrayLike, kd: ArrayLike, dt: float, step: float = 1e-7) -> Array:
    """Lifted map G of the sampled PD loop linearised along the reference.

    Rows: state deviations dx(1..N-1) = [q - q_d, dq - dq_d] (8 per sample); columns:
    added torques u(0..N-2) (4 per sample, held over one sample). Linearisation of
    M q'' + C q' + G = tau (Eq. 1) about (q_d, dq_d, ddq_d) by central differences of
    `model.inverse`, exact ZOH, PD u = -Kp dq - Kd dq' sampled. Shape (8 S, 4 S), S = N-1.
    """
    from scipy.linalg import expm

    qs, vs, acc = (np.asarray(a, dtype=float) for a in (q_d, dq_d, ddq_d))
    s = qs.shape[0] - 1
    if s < 1 or qs.shape != vs.shape or qs.shape != acc.shape or qs.shape[1] != 4:
        raise ValueError(f"reference arrays must share shape (N, 4), N >= 2, got {qs.shape}")
    k = np.hstack([_gain_matrix(kp, 4), _gain_matrix(kd, 4)])
    g = np.zeros((8 * s, 4 * s))
    row = np.zeros((8, 4 * s))  # dx(n) as a function of u (dx(0) = 0, Assumption 1)
    eye = np.eye(4)
    for n in range(s):
        q, v, a = qs[n], vs[n], acc[n]
        hq = np.column_stack([(model.inverse(q + step * eye[i], v, a)
                               - model.inverse(q - step * eye[i], v, a)) / (2 * step)
                              for i in range(4)])
        hv = np.column_stack([(model.inverse(q, v + step * eye[i], a)
                               - model.inverse(q, v - step * eye[i], a)) / (2 * step)
                              for i in range(4)])
        minv = np.linalg.inv(model.mass_matrix(q))
        big = np.zeros((12, 12))
        big[:4, 4:8] = eye
        big[4:8, :4], big[4:8, 4:8], big[4:8, 8:] = -minv @ hq, -minv @ hv, minv
        ed = expm(big * dt)
        a_d, b_d = ed[:8, :8], ed[:8, 8:]
        row = (a_d - b_d @ k) @ row
        row[:, 4 * n:4 * n + 4] += b_d
        g[8 * n:8 * n + 8] = row
    return g


@dataclass(frozen=True)
class LearningReport:
    """Convergence numbers of an ILC update du_k(n) = Gamma_n [e, de]_k(n + shift)."""

    gain: float  # scalar multiplying the gain direction
    norm: float  # ||I - gain Gamma G||_2 (monotone convergence of the input when < 1)
    radius: float  # spectral radius of I - gain Gamma G (asymptotic convergence when < 1)

    def as_dict(self) -> dict[str, float]:
        return {"gain": self.gain, "norm": self.norm, "radius": self.radius}


def learning_operator(g: Array, gamma: Array, gain: float = 1.0, shift: int = 1) -> Array:
    """I - gain Gamma G in the input space (du_k+1 = T du_k). `gamma` (S, 4, 8): gain of
    sample n on [e, de]; `shift` 1 learns u(n) from the errors at n + 1 (G's row n),
    0 from those at n (the row before; sample 0 sees no error)."""
    s = gamma.shape[0]
    if g.shape != (8 * s, 4 * s) or gamma.shape != (s, 4, 8):
        raise ValueError(f"G {g.shape} and Gamma {gamma.shape} do not match")
    if shift not in (0, 1):
        raise ValueError(f"shift must be 0 or 1, got {shift}")
    gr = g.reshape(s, 8, 4 * s)
    if shift == 0:
        gr = np.concatenate([np.zeros((1, 8, 4 * s)), gr[:-1]])
    lg = np.einsum("nij,njk->nik", gamma, gr).reshape(4 * s, 4 * s)
    return np.eye(4 * s) - gain * lg


def learning_report(g: Array, gamma: Array, gain: float = 1.0, shift: int = 1
                    ) -> LearningReport:
    """Norm and spectral radius of `learning_operator`."""
    t = learning_operator(g, gamma, gain, shift)
    return LearningReport(float(gain), float(np.linalg.norm(t, 2)),
                          float(np.max(np.abs(np.linalg.eigvals(t)))))


@dataclass(frozen=True)
class LearningGains:
    """Learning gains computed from the nominal model's lifted operator (README)."""

    d_scale: float  # D-type: Gd = d_scale Kd0
    pd_scale: float  # PD-type and the fuzzy law's Eq. 6 backbone: (Gp, Gd) = s (Kp0, Kd0)
    ocl_scale: float  # Eq. 7a: tau_fore = s (Kp e + Kd de)
    q_cutoff: float  # Q filter of the backbone [Hz]
    reports: dict[str, LearningReport]

    def as_dict(self) -> dict[str, object]:
        return {"d_scale": self.d_scale, "pd_scale": self.pd_scale,
                "ocl_scale": self.ocl_scale, "q_cutoff": self.q_cutoff,
                "reports": {k: v.as_dict() for k, v in self.reports.items()}}


def gain_direction(kp: ArrayLike, kd: ArrayLike, samples: int) -> Array:
    """Gamma (S, 4, 8) of u(n) += Kp e(n + 1) + Kd de(n + 1) with diagonal gains."""
    gam = np.zeros((samples, 4, 8))
    gam[:, :, :4] = np.diag(np.broadcast_to(np.asarray(kp, dtype=float), (4,)))
    gam[:, :, 4:] = np.diag(np.broadcast_to(np.asarray(kd, dtype=float), (4,)))
    return gam


def best_scale(g: Array, gamma: Array, q: Array | None = None, high: float = 2.0
               ) -> LearningReport:
    """The scale c in (0, high] minimising ||Q (I - c Gamma G)||_2 (bounded search)."""
    from scipy.optimize import minimize_scalar

    qm = np.eye(g.shape[1]) if q is None else q

    def norm(c: float) -> float:
        return float(np.linalg.norm(qm @ learning_operator(g, gamma, c), 2))
    res = minimize_scalar(norm, bounds=(1e-3, high), method="bounded",
                          options={"xatol": 1e-3})
    t = qm @ learning_operator(g, gamma, float(res.x))
    return LearningReport(float(res.x), float(res.fun),
                          float(np.max(np.abs(np.linalg.eigvals(t)))))


def compute_learning_gains(nominal: Any, reference: Any, kp0: ArrayLike, kd0: ArrayLike,
                           ocl_alpha: float, ocl_beta: float) -> LearningGains:
    """The rule for the learning gains the paper does not give (README, 'Learning gains'):
    each baseline's scale c minimises ||I - c Gamma G||_2 of the NOMINAL model's lifted loop
    (monotone convergence of the learned torque when < 1). The backbone's Q cutoff is the
    nominal PD loop's lowest natural frequency along the path, min sqrt(Kp0 / lambda_max(M))
    / 2 pi: above it the sampled loop's phase turns and learning stops being monotone."""
    kp, kd = np.asarray(kp0, dtype=float), np.asarray(kd0, dtype=float)
    dt = float(reference.dt)
    g = lifted_response(nominal, reference.q, reference.dq, reference.ddq, kp, kd, dt)
    s = g.shape[1] // 4
    d = best_scale(g, gain_direction(0.0, kd, s))
    pd = best_scale(g, gain_direction(kp, kd, s))
    g_ocl = lifted_response(nominal, reference.q, reference.dq, reference.ddq,
                            (1.0 - ocl_alpha) * kp, (1.0 - ocl_beta) * kd, dt)
    ocl = best_scale(g_ocl, gain_direction(kp, kd, s))
    m_max = max(float(np.linalg.eigvalsh(nominal.mass_matrix(q)).max()) for q in reference.q)
    cut = float(np.sqrt(float(np.min(kp)) / m_max) / (2.0 * np.pi))
    return LearningGains(d.gain, pd.gain, ocl.gain, cut,
                         {"d_ilc": d, "pd_ilc": pd, "ocl_pd_ilc": ocl})


def main() -> int:
    """python -m scara_control.stability: the computed learning gains for controller.yaml."""
    import json

    from scara_control.config import load_experiment
    from scara_sim.kinematics import Kinematics
    from scara_sim.lumped import LumpedDynamics
    from scara_sim.params import load_robot_params
    from scara_traj.path import load_path_config, make_reference

    cfg = load_experiment(iterations=1)
    c = cfg.controller
    ref = make_reference(load_path_config(cfg.files.trajectory),
                         Kinematics(load_robot_params(cfg.files.robot)))
    lg = compute_learning_gains(LumpedDynamics(cfg.nominal), ref, c.kp0, c.kd0,
                                c.ilc.ocl_alpha, c.ilc.ocl_beta)
    print(json.dumps(lg.as_dict(), indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
