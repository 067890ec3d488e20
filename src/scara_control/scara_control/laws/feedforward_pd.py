"""Figure 8's feedforward PD: tau = tau_ff(q_d, dq_d, ddq_d) + Kp0 e + Kd0 de, no learning
(the shared 'controller.*' parameters only)."""

from __future__ import annotations

from dataclasses import dataclass

from scara_control.law_api import LawSpec
from scara_control.laws.base import FeedbackLaw


@dataclass(frozen=True)
class FeedforwardPdConfig:
    """No parameters of its own (kp0, kd0, feedforward: 'controller.*')."""


class FeedforwardPD(FeedbackLaw):
    name = "feedforward_pd"


SPEC = LawSpec("feedforward_pd", FeedforwardPdConfig, "feedforward_pd", FeedforwardPD,
               "torque feedforward + PD (Figure 8), no learning")
