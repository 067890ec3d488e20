"""Lifted (whole-iteration) linear algebra of the sampled loop: the norm-optimal learning
gain of `noilc` and the fixed point ("floor") every other law learns towards.

G is `gain_design.lifted_response`: the PD loop linearised along the reference under the
1 ms ZOH, mapping added torques u(0..N-2) to state deviations dx(1..N-1) = [q - q_d,
dq - dq_d]. With errors E = [e, de] = -dx and E0 the errors of an iteration without learned
input, an iteration with input u has E(u) = E0 - G u.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]


class NonMonotoneError(ValueError):
    """The nominal lifted loop would not make the error shrink at every iteration."""


def position_rows(g: Array) -> Array:
    """The position rows of G (8 S x 4 S -> 4 S x 4 S): e(1..N-1) per unit input."""
    s = g.shape[1] // 4
    if g.shape != (8 * s, 4 * s):
        raise ValueError(f"G must have shape (8 S, 4 S), got {g.shape}")
    return g.reshape(s, 8, 4 * s)[:, :4].reshape(4 * s, 4 * s)


@dataclass(frozen=True)
class NormOptimalGain:
    """L = (G^T W G + w I)^-1 G^T W and its convergence figures (nominal model)."""

    learning: Array  # L, (4 S, 4 S): du(0..N-2) = L e(1..N-1)
    w: float  # input weight [rad^2 / (N m)^2 scale of G]
    contraction: float  # ||I - G L||_2: worst per-iteration error ratio (<= 1: monotone)
    fast_modes: float  # fraction of W^1/2 G's singular values with sigma^2 > w (ratio < 1/2)
    sigma_max: float  # ||W^1/2 G||_2
    sigma_min: float
    build_seconds: float
    offset: Array | None = None  # continuous design: du = L e + offset (ContinuousDesign)

    @property
    def margin(self) -> float:
        """1 - ||I - G L||_2 (>= 0; near 0 because G's weakest modes learn slowly)."""
        return 1.0 - self.contraction

    def as_dict(self) -> dict[str, float]:
        return {"w": self.w, "contraction": self.contraction, "margin": self.margin,
                "fast_modes": self.fast_modes, "sigma_max": self.sigma_max,
                "sigma_min": self.sigma_min, "build_seconds": self.build_seconds}


MONOTONE_TOL = 1e-9  # round-off allowed on ||I - G L||_2 <= 1


def norm_optimal_gain(g_pos: Array, weights: Array, w_rel: float) -> NormOptimalGain:
    """The norm-optimal ILC gain minimising ||e_k+1||_W^2 + w ||u_k+1 - u_k||^2 for
    e_k+1 = e_k - G du (Amann, Owens, Rogers 1996), with the rule w = w_rel ||W^1/2 G||_2^2.

    Guard: on the nominal model the error must never grow, ||I - G L||_2 <= 1, in the plain
    2-norm of all joints' errors; NonMonotoneError otherwise (with W = I it always holds;
    joint weights so uneven that a barely weighted joint's error grows break it).
    """
    t0 = time.perf_counter()
    n = g_pos.shape[0]
    wts = np.asarray(weights, dtype=float)
    if wts.shape != (4,) or np.any(wts < 0.0) or not np.any(wts > 0.0):
        raise ValueError(f"weights must be 4 values >= 0, not all 0, got {wts.tolist()}")
    wdiag = np.tile(wts, n // 4)
    gtw = g_pos.T * wdiag  # G^T W
    gram = gtw @ g_pos
    sv2 = np.clip(np.linalg.eigvalsh(gram), 0.0, None)  # singular values^2 of W^1/2 G
    w = float(w_rel * sv2[-1])
    gram[np.diag_indices(n)] += w
    learning = np.linalg.solve(gram, gtw)
    contraction = _norm2(np.eye(n) - g_pos @ learning)
    if contraction > 1.0 + MONOTONE_TOL:
        raise NonMonotoneError(
            f"noilc: the nominal lifted loop is not monotone: ||I - G L||_2 = "
            f"{contraction:.4f} > 1 (noilc.weights {wts.tolist()}, w = {w:.4g})")
    return NormOptimalGain(learning, w, contraction, float(np.mean(sv2 > w)),
                           float(np.sqrt(sv2[-1])), float(np.sqrt(sv2[0])),
                           time.perf_counter() - t0)


def dense_weights(joint: Array, sample_weight: float, points: int, intervals: int) -> Array:
    """Diagonal of W over dense rows (n, j, joint): joint weights times 1 between the
    samples (j < points) and sample_weight at the sample (j = points)."""
    per = np.ones(points)
    per[-1] = sample_weight
    return np.tile(np.outer(per, np.asarray(joint, dtype=float)).ravel(), intervals)


class SampledDesign:
    """Today's sampled-only law (subsamples = 1): norm_optimal_gain, exactly."""

    def __init__(self, g_pos: Array, weights: Array) -> None:
        self.g_pos, self.weights = g_pos, np.asarray(weights, dtype=float)
        self.wdiag = np.tile(self.weights, g_pos.shape[0] // 4)

    def gain(self, w_rel: float) -> NormOptimalGain:
        return norm_optimal_gain(self.g_pos, self.weights, w_rel)

    def score(self, e: Array) -> float:
        """Weighted rms of the sampled position errors e (4 S,)."""
        return float(np.sqrt(np.sum(self.wdiag * e * e) / np.sum(self.wdiag)))


class ContinuousDesign:
    """Norm-optimal ILC on dense rows: minimise ||e_k+1||_W^2 + w ||du||^2 over the
    positions at `points` times per interval, learning from the sampled errors e_s only.

    The dense error is estimated from the samples through the nominal model,
    e_hat = z + G G_s^-1 e_s: the sample rows are e_s itself, the others the model's image
    of e_s plus z, the model's between-sample error when its sampled error is zero (its
    sample rows are 0). Then du = (G^T W G + w I)^-1 G^T W e_hat = L e_s + c with
    L = (Gamma + w I)^-1 Gamma G_s^-1, c = (Gamma + w I)^-1 G^T W z, Gamma = G^T W G: only
    4 S square products after Gamma. Without z the fixed point would be e_s = 0 whatever
    W (L is invertible); z moves it to the model's best continuous error.
    """

    def __init__(self, g_dense: Array, z: Array, wdiag: Array, points: int) -> None:
        t0 = time.perf_counter()
        n = g_dense.shape[1]
        g_s = g_dense.reshape(n // 4, points, 4, n)[:, -1].reshape(n, n)
        gtw = g_dense.T * wdiag
        self.gram = gtw @ g_dense
        self.sv2 = np.clip(np.linalg.eigvalsh(self.gram), 0.0, None)
        self.gram_sinv = np.linalg.solve(g_s.T, self.gram.T).T  # Gamma G_s^-1
        self.b = gtw @ z
        self.quad = np.linalg.solve(g_s.T, self.gram_sinv)  # G_s^-T Gamma G_s^-1
        self.lin = np.linalg.solve(g_s.T, self.b)
        self.z0 = float(z @ (wdiag * z))
        self.total = float(np.sum(wdiag))
        self.g_s = g_s
        self.seconds = time.perf_counter() - t0

    def gain(self, w_rel: float) -> NormOptimalGain:
        from scipy.linalg import cho_factor, cho_solve

        t0 = time.perf_counter()
        n = self.gram.shape[0]
        w = float(w_rel * self.sv2[-1])
        fac = cho_factor(self.gram + w * np.eye(n))
        learning = cho_solve(fac, self.gram_sinv)
        offset = cho_solve(fac, self.b)
        contraction = _norm2(np.eye(n) - self.g_s @ learning)  # sampled map (may be > 1)
        return NormOptimalGain(learning, w, contraction, float(np.mean(self.sv2 > w)),
                               float(np.sqrt(self.sv2[-1])), float(np.sqrt(self.sv2[0])),
                               time.perf_counter() - t0 + self.seconds, offset)

    def score(self, e: Array) -> float:
        """Weighted rms of the estimated dense error e_hat(e_s)."""
        v = self.z0 + 2.0 * float(self.lin @ e) + float(e @ (self.quad @ e))
        return float(np.sqrt(max(v, 0.0) / self.total))


def _norm2(a: Array) -> float:
    """Largest singular value (LAPACK; ARPACK's svds was 15x slower on the clustered
    spectrum of I - G L)."""
    return float(np.linalg.norm(a, 2))


def learning_gain_matrix(gamma: Array) -> Array:
    """Block form (4 S, 8 S) of an update du(n) = gamma[n] E(n + 1), gamma (S, 4, 8)."""
    s = gamma.shape[0]
    out = np.zeros((4 * s, 8 * s))
    for n in range(s):
        out[4 * n:4 * n + 4, 8 * n:8 * n + 8] = gamma[n]
    return out


def learning_floor(g: Array, e0: Array, gamma: Array) -> Array:
    """The errors E* (S, 8) the update du(n) = gamma[n] E(n + 1) converges to, if it does:
    learning stops where gamma E(u*) = 0, so u* = (Gamma G)^-1 Gamma E0 and
    E* = E0 - G u* (one dense solve). `e0` (S, 8): [e, de] at samples 1..N-1 without
    learned input."""
    s = gamma.shape[0]
    gam = learning_gain_matrix(gamma)
    x0 = np.asarray(e0, dtype=float).reshape(8 * s)
    u = np.linalg.solve(gam @ g, gam @ x0)
    return (x0 - g @ u).reshape(s, 8)
