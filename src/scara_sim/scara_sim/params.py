"""Geometric and mass parameters of the parallel SCARA robot (paper Table 1), in SI units."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from scara_common.config import ParameterError, build, load_ros_params, param
from scara_common.paths import params_dir

PARAMS_DIR = params_dir()


@dataclass(frozen=True)
class RobotParams:
    """Table 1 of the paper plus the layout choices documented in src/scara_sim/README.md."""

    a_x: float = param(0.286, "x-coordinate of the actuator axes (|A_i.x|)", "m", 0.0)
    a_y: float = param(0.132, "y-coordinate of the actuator axes (|A_i.y|)", "m", 0.0)
    b: float = param(0.300, "length of the proximal (driving) links", "m", 0.0)
    l: float = param(0.600, "length of the distal parallelogram bars", "m", 0.0)  # noqa: E741
    r: float = param(0.100, "radius of the moving platform (attachment points C_i)", "m", 0.0)
    h: float = param(0.010, "pitch of the lead screw", "m", 0.0)
    m_b: float = param(0.5101, "mass of one proximal link", "kg", 0.0)
    m_l: float = param(0.2670, "mass of one distal bar (two bars per parallelogram)", "kg", 0.0)
    m_1: float = param(0.9789, "mass of the upper sub-platform (limbs 1 and 3)", "kg", 0.0)
    m_2: float = param(0.8914, "mass of the lower sub-platform (limbs 2 and 4)", "kg", 0.0)
    g: float = param(9.81, "gravitational acceleration (along -z)", "m/s^2", 0.0)
    platform_gap: float = param(
        0.0, "height of the upper sub-platform's attachments above the lower's at phi = 0",
        "m", -0.2, 0.2)

    def __post_init__(self) -> None:
        for name in ("b", "l", "r", "h"):
            if getattr(self, name) <= 0.0:
                raise ParameterError(f"parameter 'robot.{name}' must be positive")


def load_robot_params(path: str | Path | None = None, node_name: str = "plant",
                      prefix: str = "robot.") -> RobotParams:
    """RobotParams from a ROS 2 params file (default `params/robot.yaml`); all required."""
    path = PARAMS_DIR / "robot.yaml" if path is None else Path(path)
    return build(RobotParams, load_ros_params(path, node_name), prefix, require_all=True)
