"""D-type ILC on the feedback loop: u_k+1(n) = u_k(n) + Gd de_k(n + shift)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from scara_common.config import param
from scara_control.law_api import LawSpec
from scara_control.laws.base import LearnedTorqueLaw, check_lengths


@dataclass(frozen=True)
class DIlcConfig:
    """'d_ilc.*' (gain: python -m scara_control.gain_design)."""

    shift: int = param(1, "learn u_k+1(n) from errors at sample n + shift (causal ZOH)", "",
                       0, 1)
    gamma_d: list[float] = param([96.2] * 4, "D-type learning gain on de", "N m s/rad", 0.0)

    def __post_init__(self) -> None:
        check_lengths("d_ilc", self, {"gamma_d": 4})


class DTypeIlc(LearnedTorqueLaw):
    name = "d_ilc"

    def _learn(self) -> None:
        tgt, de = self._shifted(self.de)
        self.memory.get("u")[tgt] += np.array(self.config.gamma_d) * de


SPEC = LawSpec("d_ilc", DIlcConfig, "d_ilc", DTypeIlc,
               "D-type ILC: u_k+1(n) = u_k(n) + Gd de_k(n + shift)")
