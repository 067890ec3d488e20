"""What the 3-D markers draw (ROS-free): the robot's geometry at a joint state, from the
kinematics module only (no second model of the robot).

`robot_geometry(kin, theta, guess)` solves the forward kinematics (Newton from `guess`, the
planned pose of the same sample when known, else the home guess: the result depends on the
sample alone, never on the samples before it) and returns every point a viewer draws:
actuator axes through A_i, proximal links A_i -> B_i (length b), distal bars B_i -> C_i
(length l, the parallelogram's centre line), both sub-platform centres, the screw and the
end-effector point X = (x, y, z) with its rotation phi as a tool triad. `marker_samples`
says which samples of a run get markers: every k-th and the last.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from scara_common.config import param
from scara_sim.kinematics import K_HAT, Kinematics
from scara_sim.model_api import Array


@dataclass(frozen=True)
class MarkerConfig:
    """`markers.*` parameters of the viewer (and of the coordinator's bag markers)."""

    every: int = param(10, "robot markers for every k-th sample of a run (and its last)",
                       "samples", 1, 10000)
    trail: bool = param(True, "draw the measured tool position over the current run")
    triad_length: float = param(0.05, "length of the tool triad's axes", "m", 0.0, 1.0)
    axis_length: float = param(0.12, "length drawn of each actuator axis", "m", 0.0, 1.0)
    screw_length: float = param(0.10, "length of the screw drawn above the upper "
                                "sub-platform and below the end-effector", "m", 0.0, 1.0)


@dataclass(frozen=True)
class RobotGeometry:
    """Points of one configuration, in the `base` frame [m]; rows are limbs 1..4."""

    theta: Array  # (4,) joint angles [rad]
    pose: Array  # (4,) x, y, z, phi from the forward kinematics
    A: Array  # (4, 3) actuator axis points
    B: Array  # (4, 3) elbows (proximal link ends)
    C: Array  # (4, 3) platform attachment points (distal bar ends)
    axes: Array  # (4, 2, 3) end points of each actuator axis segment
    upper: Array  # (3,) upper sub-platform centre (limbs 1, 3)
    lower: Array  # (3,) lower sub-platform centre (limbs 2, 4) = end-effector point
    screw: Array  # (2, 3) top and bottom of the screw
    tool: Array  # (3,) end-effector point (x, y, z)
    tool_axes: Array  # (3, 3) rows: the tool's x, y, z directions (rotated phi about z)


def robot_geometry(kin: Kinematics, theta: Array, config: MarkerConfig = MarkerConfig(),
                   guess: Array | None = None) -> RobotGeometry:
    """The geometry at joint angles `theta` (forward kinematics from `guess`, default the
    home guess; KinematicsError if the configuration does not close)."""
    theta = np.asarray(theta, dtype=float)
    pose = kin.forward(theta, guess=guess)
    lower = pose[:3].copy()
    upper = lower + K_HAT * (kin.params.platform_gap - kin.screw * pose[3])
    half = 0.5 * config.axis_length * kin.w
    axes = np.stack([kin.A_pts - half, kin.A_pts + half], axis=1)
    screw = np.stack([upper + config.screw_length * K_HAT,
                      lower - config.screw_length * K_HAT])
    c, s = np.cos(pose[3]), np.sin(pose[3])
    tool_axes = np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])
    return RobotGeometry(theta=theta, pose=pose, A=kin.A_pts.copy(),
                         B=kin.elbow_points(theta), C=kin.attachment_points(pose), axes=axes,
                         upper=upper, lower=lower, screw=screw, tool=lower.copy(),
                         tool_axes=tool_axes)


def marker_due(n: int, n_samples: int, every: int) -> bool:
    """Whether sample `n` of an `n_samples` run gets markers: every k-th, and the last."""
    return n % every == 0 or n == n_samples - 1


def marker_samples(n_samples: int, every: int) -> list[int]:
    """The samples of a run that get markers (0, k, 2k, ..., and N - 1)."""
    return [n for n in range(n_samples) if marker_due(n, n_samples, every)]
