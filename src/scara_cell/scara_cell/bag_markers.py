"""/robot_markers for the iteration bags: the viewer's markers, rebuilt from the run's
recorded /joint_states with the viewer's own builder (`scara_sim.marker_msgs.run_markers`)
and parameters (`viewer` section of the run's params), so every bag carries them whether
or not a viewer ran, and a live viewer published the same messages."""

from __future__ import annotations

from pathlib import Path

from scara_common.config import build
from scara_common.paths import params_dir as default_params_dir
from scara_sim.kinematics import Kinematics
from scara_sim.markers import MarkerConfig
from scara_sim.params import RobotParams

MARKERS_TOPIC = ("/robot_markers", "visualization_msgs/msg/MarkerArray")


def bag_markers(params: Path | None = None) -> tuple[Kinematics, MarkerConfig]:
    """The viewer's kinematics (robot.*) and MarkerConfig (markers.*) from the params folder
    (default: the installed params), overrides included; ParameterError for a bad value."""
    from scara_control.overrides import node_params

    flat = node_params(Path(params) if params is not None else default_params_dir(),
                       "viewer")
    robot = build(RobotParams, flat, "robot.", strict=True, require_all=True)
    config = build(MarkerConfig, flat, "markers.", strict=True)
    return Kinematics(robot), config
