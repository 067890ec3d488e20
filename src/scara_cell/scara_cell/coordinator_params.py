"""The coordinator's parameter declarations (its node, and the launcher's preflight, which
runs them without ROS: scara_cell.preflight; a module of its own so that the preflight,
which the coordinator runs on a goal's params, does not import the coordinator)."""

from __future__ import annotations

from scara_common.flat_params import ParameterSource
from scara_control.config import CoordinatorConfig


def declare(p: ParameterSource) -> CoordinatorConfig:
    """The coordinator's parameters (a live node's, or the launcher's ROS-free check)."""
    cfg = p.declare_config(CoordinatorConfig)
    p.check_unknown()
    return cfg
