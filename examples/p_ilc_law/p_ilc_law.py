"""P-type ILC on the shared feedforward + PD loop, as a plug-in law (docs/laws.md):

    tau_k(n)   = tau_ff(n) + Kp0 e_k(n) + Kd0 de_k(n) + u_k(n)
    u_k+1(n)   = u_k(n) + Gamma_p e_k(n + shift)

Registered by one entry-point line (pyproject.toml, group 'scara.laws'); its parameters
are 'p_ilc.shift' and 'p_ilc.gamma_p'. The base class gives the feedforward, the PD
feedback, the protocol and the memory 'u' (scara_control.laws.base.LearnedTorqueLaw).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from scara_common.config import param
from scara_control.law_api import LawSpec
from scara_control.laws.base import LearnedTorqueLaw, check_lengths


@dataclass(frozen=True)
class PIlcConfig:
    """'p_ilc.*'."""

    shift: int = param(1, "learn u_k+1(n) from errors at sample n + shift (causal ZOH)", "",
                       0, 1)
    gamma_p: list[float] = param([6100.0] * 4, "P-type learning gain on e per joint",
                                 "N m/rad", 0.0)

    def __post_init__(self) -> None:
        check_lengths("p_ilc", self, {"gamma_p": 4})


class PTypeIlc(LearnedTorqueLaw):
    name = "p_ilc"

    def _learn(self) -> None:
        tgt, e = self._shifted(self.e)  # e_k(n + shift), zero where not observed
        self.memory.get("u")[tgt] += np.array(self.config.gamma_p) * e


SPEC = LawSpec("p_ilc", PIlcConfig, "p_ilc", PTypeIlc,
               "P-type ILC: u_k+1(n) = u_k(n) + Gamma_p e_k(n + shift)")
