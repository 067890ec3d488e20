"""PD-type ILC: u_k+1(n) = u_k(n) + Gp e_k(n + shift) + Gd de_k(n + shift)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from scara_common.config import param
from scara_control.law_api import LawSpec
from scara_control.laws.base import LearnedTorqueLaw, check_lengths


@dataclass(frozen=True)
class PdIlcConfig:
    """'pd_ilc.*' (gains: python -m scara_control.gain_design)."""

    shift: int = param(1, "learn u_k+1(n) from errors at sample n + shift (causal ZOH)", "",
                       0, 1)
    gamma_p: list[float] = param([6100.0] * 4, "PD-type learning gain on e", "N m/rad", 0.0)
    gamma_d: list[float] = param([30.5] * 4, "PD-type learning gain on de", "N m s/rad", 0.0)

    def __post_init__(self) -> None:
        check_lengths("pd_ilc", self, {"gamma_p": 4, "gamma_d": 4})


class PDTypeIlc(LearnedTorqueLaw):
    name = "pd_ilc"

    def _learn(self) -> None:
        c = self.config
        tgt, e = self._shifted(self.e)
        _, de = self._shifted(self.de)
        self.memory.get("u")[tgt] += np.array(c.gamma_p) * e + np.array(c.gamma_d) * de


SPEC = LawSpec("pd_ilc", PdIlcConfig, "pd_ilc", PDTypeIlc,
               "PD-type ILC: u_k+1(n) = u_k(n) + Gp e_k(n + shift) + Gd de_k(n + shift)")
