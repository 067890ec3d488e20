"""Building a law by name from the registry (scara_control.laws; the interface is
scara_control.law_api, the laws themselves are scara_control/laws/*.py), with its nominal
model: one path for the batch engine, the controller node and both cells."""

from __future__ import annotations

from typing import Any, Mapping

from scara_control.config import NominalExtras
from scara_control.law_api import Law, LawContext
from scara_control.laws import get_law
from scara_control.laws.base import ControllerError, FeedbackLaw, q_filter

Controller = FeedbackLaw  # the built-in laws' base (feedforward + PD)
__all__ = ["Controller", "ControllerError", "FeedbackLaw", "Law", "make_controller",
           "nominal_model", "q_filter"]


def nominal_model(name: str, params: Any, extras: NominalExtras | None = None) -> Any:
    """The controller's own model for law `name`: Eq. 2-3 (LumpedDynamics) with the
    nominal parameters; a model-based law (noilc) adds nominal.ee_inertia."""
    from scara_sim.lumped import LumpedDynamics

    inertia = (extras or NominalExtras()).ee_inertia if get_law(name).model_based else 0.0
    return LumpedDynamics(params, ee_inertia=inertia)


def make_controller(shared: Any, law_config: Any, reference: Any, nominal: Any,
                    sections: Mapping[str, Any] | None = None) -> Any:
    """The law named by shared.name (ControllerConfig), built by its spec's factory from its
    own config (None: the defaults) and the sections it asks for (missing: defaults)."""
    spec = get_law(shared.name)
    if law_config is None:
        law_config = spec.config()
    if not isinstance(law_config, spec.config):
        raise ControllerError(f"law '{spec.name}' needs a {spec.config.__name__}, got "
                              f"{type(law_config).__name__}")
    given = dict(sections or {})
    secs = {k: given[k] if k in given else cls() for k, cls in spec.sections.items()}
    ctx = LawContext(shared, law_config, reference, nominal,
                     float(getattr(reference, "dt", 1e-3)), secs)
    return spec.factory(ctx)
