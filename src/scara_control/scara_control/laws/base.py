"""Shared code of the built-in laws: model torque feedforward (Figure 8) + PD feedback with
gains Kp0, Kd0 on a 1 ms zero-order hold, the per-step protocol of scara_control.law_api,
the shifted learning-error helper and the Q filter. A plug-in law may subclass FeedbackLaw
and override `_memory_shapes`, `_law` and `_learn` only.
"""

from __future__ import annotations

import functools
from typing import Any

import numpy as np
from numpy.typing import NDArray

from scara_control.law_api import LawContext
from scara_control.memory import ILCMemory

Array = NDArray[np.float64]


class ControllerError(ValueError):
    """A controller was used out of protocol (sample index, shapes)."""


class FeedbackLaw:
    """tau = tau_ff(q_d, dq_d, ddq_d) + Kp0 e + Kd0 de + _law's extra; `memory` carries the
    learnt arrays between iterations (`_memory_shapes`), `_learn` updates them."""

    name = "feedforward_pd"
    model_based = False  # True: the nominal model includes nominal.ee_inertia

    def __init__(self, ctx: LawContext) -> None:
        shared, reference, nominal = ctx.shared, ctx.reference, ctx.nominal
        self.shared = shared
        self.config = ctx.config
        self.q_d = np.asarray(reference.q, dtype=float)
        self.dq_d = np.asarray(reference.dq, dtype=float)
        self.ddq_d = np.asarray(reference.ddq, dtype=float)
        self.samples = self.q_d.shape[0]
        self.dt = float(ctx.dt)
        if self.q_d.shape != (self.samples, 4) or self.dq_d.shape != self.q_d.shape:
            raise ControllerError(f"reference must have shape (N, 4), got {self.q_d.shape}")
        self.nominal = nominal
        self.kp0 = np.array(shared.kp0, dtype=float)
        self.kd0 = np.array(shared.kd0, dtype=float)
        if shared.feedforward:  # omega_k(t) of Eq. 9 read as Figure 8's model feedforward
            self.tau_ff = np.array([nominal.inverse(q, dq, a) for q, dq, a in
                                    zip(self.q_d, self.dq_d, self.ddq_d)])
            if shared.feedforward_sampling == "average":  # mean over [t_n, t_n+1]
                self.tau_ff[:-1] = 0.5 * (self.tau_ff[:-1] + self.tau_ff[1:])
        else:
            self.tau_ff = np.zeros((self.samples, 4))
        self.memory = ILCMemory.zeros(self.name, self.samples, self._memory_shapes())
        self.e = np.zeros((self.samples, 4))
        self.de = np.zeros((self.samples, 4))
        self.observed = np.zeros(self.samples, dtype=bool)

    # -- protocol -------------------------------------------------------------------------
    def _memory_shapes(self) -> dict[str, int]:
        return {}

    def reset_iteration(self) -> None:
        self.e[:] = 0.0
        self.de[:] = 0.0
        self.observed[:] = False

    def observe(self, n: int, q: Array, dq: Array) -> tuple[Array, Array]:
        """Record the errors e = q_d - q, de = dq_d - dq of sample n; returns them."""
        self._check_sample(n)
        e = self.q_d[n] - q
        de = self.dq_d[n] - dq
        self.e[n], self.de[n] = e, de
        self.observed[n] = True
        return e, de

    def _check_sample(self, n: int) -> None:
        if not 0 <= n < self.samples:
            raise ControllerError(f"sample {n} outside 0..{self.samples - 1}")

    def command(self, n: int, q: Array, dq: Array) -> Array:
        """Torque (4,) to hold over [t_n, t_n+1] from the measurement of sample n."""
        e, de = self.observe(n, q, dq)
        return self.tau_ff[n] + self._law(n, e, de)

    def end_iteration(self) -> None:
        self._learn()
        self.memory.iterations += 1

    # -- law ------------------------------------------------------------------------------
    def _law(self, n: int, e: Array, de: Array) -> Array:
        return self.kp0 * e + self.kd0 * de

    def _learn(self) -> None:
        pass

    def loop_gains(self, n: int) -> tuple[Array, Array]:
        """Linear feedback gains (4x4 Kp, Kd) the law applies at sample n (stability)."""
        return np.diag(self.kp0), np.diag(self.kd0)

    def gain_corners(self) -> tuple[tuple[float, float], ...]:
        """Additive (dKp, dKd) extremes of gain scheduling (none here)."""
        return ((0.0, 0.0),)

    def _shifted(self, a: Array) -> tuple[slice, Array]:
        """(target samples, errors at n + shift) for the learning update; shift is the
        law config's `shift` (learn u_k+1(n) from errors at n + shift)."""
        s = self.config.shift
        valid = self.observed[s:] & self.observed[:self.samples - s]
        src = np.where(valid[:, None], a[s:], 0.0)
        return slice(0, self.samples - s), src


class LearnedTorqueLaw(FeedbackLaw):
    """FeedbackLaw + a learnt torque u (memory 'u'): tau = tau_ff + Kp0 e + Kd0 de + u(n)."""

    def _memory_shapes(self) -> dict[str, int]:
        return {"u": 4}

    def _law(self, n: int, e: Array, de: Array) -> Array:
        return self.kp0 * e + self.kd0 * de + self.memory.get("u")[n]


def check_lengths(namespace: str, obj: Any, lengths: dict[str, int]) -> None:
    """ParameterError naming '<namespace>.<field>' for a list of the wrong length."""
    from scara_common.config import ParameterError

    for key, n in lengths.items():
        v = obj
        for part in key.split("."):
            v = getattr(v, part)
        if len(v) != n:
            raise ParameterError(f"parameter '{namespace}.{key}' needs {n} entries, "
                                 f"got {len(v)}")


def q_filter(u: Array, cutoff: float, dt: float) -> Array:
    """Zero-phase low-pass (2nd-order Butterworth, forward-backward) along time."""
    from scipy.signal import sosfiltfilt
    return sosfiltfilt(_butter_sos(float(cutoff), float(dt)), u, axis=0, padtype="odd")


@functools.lru_cache(maxsize=16)
def _butter_sos(cutoff: float, dt: float) -> Array:
    """The Q filter's coefficients, computed once per (cutoff, dt)."""
    from scipy.signal import butter
    return butter(2, cutoff, fs=1.0 / dt, output="sos")  # (sosfiltfilt needs it writable)
