"""The /planned_path message (trajectory_msgs/JointTrajectory, one point per sample) read
back into arrays; ROS-free apart from the message type. One reader for every node."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from scara_common.stamps import stamp_ns

Array = NDArray[np.float64]


class ConvertError(ValueError):
    """A planned-path message is malformed."""


@dataclass(frozen=True)
class PlannedPath:
    """Sample grid t = n dt and the joint reference q, dq, ddq (N, 4), read-only arrays."""

    t: Array
    q: Array
    dq: Array
    ddq: Array
    dt: float

    @property
    def n_samples(self) -> int:
        return int(self.t.shape[0])


def parse_planned_path(msg: Any) -> PlannedPath:
    """PlannedPath of a JointTrajectory; ConvertError naming what is wrong."""
    pts = msg.points
    if len(pts) < 2:
        raise ConvertError(f"planned path needs at least 2 points, got {len(pts)}")
    n = len(pts)
    arrays = []
    for name in ("positions", "velocities", "accelerations"):
        rows = [getattr(p, name) for p in pts]
        if any(len(r) != 4 for r in rows):
            raise ConvertError(f"planned path {name} must be finite, 4 per point")
        a = np.array(rows, dtype=float).reshape(n, 4)
        if not np.all(np.isfinite(a)):
            raise ConvertError(f"planned path {name} must be finite, 4 per point")
        arrays.append(a)
    dt_ns = stamp_ns(pts[1].time_from_start) - stamp_ns(pts[0].time_from_start)
    if not dt_ns > 0:
        raise ConvertError("planned path points must be increasing in time")
    stamps = np.array([stamp_ns(p.time_from_start) for p in pts])
    if np.any(np.diff(stamps) != dt_ns):
        raise ConvertError("planned path points must be evenly spaced in time")
    t = np.arange(n) * (dt_ns / 1e9)
    for a in (t, *arrays):
        a.setflags(write=False)
    return PlannedPath(t, arrays[0], arrays[1], arrays[2], dt_ns / 1e9)
