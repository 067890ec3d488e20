"""Eq. 6-7: tau_k+1 = u_k+1 + (1-alpha) Kp e_k+1 + (1-beta) Kd de_k+1 (tau_back), with
u_k+1 = u_k + c (Kp e_k + Kd de_k) (tau_fore, previous iteration's errors, shifted)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from scara_common.config import param
from scara_control.law_api import LawSpec
from scara_control.laws.base import Array, LearnedTorqueLaw


@dataclass(frozen=True)
class OclPdIlcConfig:
    """'ocl_pd_ilc.*'."""

    shift: int = param(1, "learn u_k+1(n) from errors at sample n + shift (causal ZOH)", "",
                       0, 1)
    alpha: float = param(0.2, "alpha of Eq. 7b: feedback (1 - alpha) Kp", "", 0.0, 1.0)
    beta: float = param(0.2, "beta of Eq. 7b: feedback (1 - beta) Kd", "", 0.0, 1.0)
    gain: float = param(0.034, "scale c of Eq. 7a's learning gains: tau_fore = c (Kp e_k + "
                        "Kd de_k)", "", 0.0)


class OpenClosedPDIlc(LearnedTorqueLaw):
    name = "ocl_pd_ilc"

    def _law(self, n: int, e: Array, de: Array) -> Array:
        c = self.config
        return ((1.0 - c.alpha) * self.kp0 * e + (1.0 - c.beta) * self.kd0 * de
                + self.memory.get("u")[n])

    def _learn(self) -> None:
        tgt, e = self._shifted(self.e)
        _, de = self._shifted(self.de)
        c = self.config.gain  # learning-gain scale (README, 'Learning gains')
        self.memory.get("u")[tgt] += c * (self.kp0 * e + self.kd0 * de)

    def loop_gains(self, n: int) -> tuple[Array, Array]:
        c = self.config
        return np.diag((1.0 - c.alpha) * self.kp0), np.diag((1.0 - c.beta) * self.kd0)


SPEC = LawSpec("ocl_pd_ilc", OclPdIlcConfig, "ocl_pd_ilc", OpenClosedPDIlc,
               "open-closed-loop PD-ILC (Eq. 6-7)")
