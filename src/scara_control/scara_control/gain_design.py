"""Offline design of the learning gains the paper does not give (README, 'Learning gains').

The lifted (N-sample) map G of the sampled PD loop linearised along the reference, the
learning operator I - c Gamma G of an ILC update, and the scale c that minimises its norm
on the NOMINAL model. `python -m scara_control.gain_design` prints the gains for
params/controller.yaml. The runtime guard (spectral radius of the ZOH loop) is stability.py.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from scara_control.stability import gain_matrix

Array = NDArray[np.float64]


def lifted_response(model: Any, q_d: ArrayLike, dq_d: ArrayLike, ddq_d: ArrayLike,
                    kp: ArrayLike, kd: ArrayLike, dt: float, step: float = 1e-7) -> Array:
    """Lifted map G of the sampled PD loop linearised along the reference.

    Rows: state deviations dx(1..N-1) = [q - q_d, dq - dq_d] (8 per sample); columns:
    added torques u(0..N-2) (4 per sample, held over one sample). Linearisation of
    M q'' + C q' + G = tau (Eq. 1) about (q_d, dq_d, ddq_d) by central differences of
    `model.inverse`, exact ZOH, PD u = -Kp dq - Kd dq' sampled. Shape (8 S, 4 S), S = N-1.
    """
    from scipy.linalg import expm

    qs, vs, acc, k = _lifted_inputs(q_d, dq_d, ddq_d, kp, kd)
    s = qs.shape[0] - 1
    g = np.zeros((8 * s, 4 * s))
    row = np.zeros((8, 4 * s))  # dx(n) as a function of u (dx(0) = 0, Assumption 1)
    for n in range(s):
        ed = expm(_linearised(model, qs[n], vs[n], acc[n], step) * dt)
        a_d, b_d = ed[:8, :8], ed[:8, 8:]
        row = (a_d - b_d @ k) @ row
        row[:, 4 * n:4 * n + 4] += b_d
        g[8 * n:8 * n + 8] = row
    return g


def lifted_dense_positions(model: Any, q_d: ArrayLike, dq_d: ArrayLike, ddq_d: ArrayLike,
                           kp: ArrayLike, kd: ArrayLike, dt: float, points: int,
                           step: float = 1e-7) -> Array:
    """`lifted_response`'s position rows at `points` times inside each interval, t_n + j dt
    / points, j = 1..points (j = points: the sample n + 1), the same linearisation held over
    the interval. Rows (n, j, joint): shape (4 points S, 4 S)."""
    from scipy.linalg import expm

    qs, vs, acc, k = _lifted_inputs(q_d, dq_d, ddq_d, kp, kd)
    s = qs.shape[0] - 1
    p4 = 4 * points
    g = np.zeros((p4 * s, 4 * s))
    row = np.zeros((8, 4 * s))
    for n in range(s):
        e1 = expm(_linearised(model, qs[n], vs[n], acc[n], step) * (dt / points))
        ej = np.eye(12)
        start = row
        for j in range(points):
            ej = e1 @ ej  # expm(big j h)
            a_j, b_j = ej[:8, :8], ej[:8, 8:]
            out = (a_j - b_j @ k) @ start
            out[:, 4 * n:4 * n + 4] += b_j
            g[p4 * n + 4 * j:p4 * n + 4 * j + 4] = out[:4]
        row = out
    return g


def _lifted_inputs(q_d: ArrayLike, dq_d: ArrayLike, ddq_d: ArrayLike, kp: ArrayLike,
                   kd: ArrayLike) -> tuple[Array, Array, Array, Array]:
    qs, vs, acc = (np.asarray(a, dtype=float) for a in (q_d, dq_d, ddq_d))
    if qs.shape[0] < 2 or qs.shape != vs.shape or qs.shape != acc.shape or qs.shape[1] != 4:
        raise ValueError(f"reference arrays must share shape (N, 4), N >= 2, got {qs.shape}")
    return qs, vs, acc, np.hstack([gain_matrix(kp, 4), gain_matrix(kd, 4)])


def _linearised(model: Any, q: Array, v: Array, a: Array, step: float) -> Array:
    """The 12 x 12 generator [[0, I, 0], [-M^-1 H_q, -M^-1 H_v, M^-1], 0] of Eq. 1
    linearised at (q, v, a) by central differences of model.inverse (ZOH input rows)."""
    eye = np.eye(4)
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
    return big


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


def main(argv: Sequence[str] | None = None) -> int:
    """python -m scara_control.gain_design [--set NAME=YAML ...]: the computed learning
    gains for controller.yaml, on the experiment's own robot, path and nominal model."""
    import argparse
    import json

    from scara_control.config import load_experiment
    from scara_control.overrides import parse_sets
    from scara_sim.kinematics import Kinematics
    from scara_sim.lumped import LumpedDynamics
    from scara_traj.path import make_reference

    ap = argparse.ArgumentParser(prog="python -m scara_control.gain_design")
    ap.add_argument("--set", action="append", default=[], metavar="NAME=YAML",
                    help="override a parameter, e.g. --set robot.b=0.35")
    args = ap.parse_args(argv)
    cfg = load_experiment(iterations=1, overrides=parse_sets(args.set))
    c = cfg.controller
    ref = make_reference(cfg.path, Kinematics(cfg.robot))  # the geometry it is given
    ocl = cfg.sections["ocl_pd_ilc"]  # the open-closed-loop law's alpha, beta (Eq. 7b)
    lg = compute_learning_gains(LumpedDynamics(cfg.nominal), ref, c.kp0, c.kd0,
                                ocl.alpha, ocl.beta)
    print(json.dumps(lg.as_dict(), indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
