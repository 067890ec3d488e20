"""JointReference <-> standard ROS messages (no rclpy): the planned path and its samples.

float64 fields carry the reference bit for bit, so nodes that rebuild the reference from
/planned_path use exactly the arrays the batch engine computes.
"""

from __future__ import annotations

import math

import numpy as np
from builtin_interfaces.msg import Duration, Time
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Path
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from scara_common.path_msg import ConvertError, parse_planned_path
from scara_common.stamps import seconds_ns, split_ns
from scara_traj.path import JointReference

__all__ = ["ConvertError", "reference_from_msg", "planned_path", "sample_msg",
           "cartesian_path"]

JOINT_NAMES = ["joint1", "joint2", "joint3", "joint4"]
FRAME = "base"


def ns_to_time(ns: int) -> Time:
    sec, nanosec = split_ns(ns)
    return Time(sec=sec, nanosec=nanosec)


dt_ns = seconds_ns  # the sample time in integer nanoseconds


def point(ref: JointReference, n: int) -> JointTrajectoryPoint:
    """Sample n of the reference (positions, velocities, accelerations, time from start)."""
    return JointTrajectoryPoint(
        positions=ref.q[n].tolist(), velocities=ref.dq[n].tolist(),
        accelerations=ref.ddq[n].tolist(), time_from_start=_duration(n * dt_ns(ref.dt)))


def _duration(ns: int) -> Duration:
    sec, nanosec = split_ns(ns)
    return Duration(sec=sec, nanosec=nanosec)


def planned_path(ref: JointReference, stamp_ns: int = 0) -> JointTrajectory:
    """The whole reference as one JointTrajectory (one point per sample)."""
    msg = JointTrajectory(joint_names=list(JOINT_NAMES))
    msg.header.stamp = ns_to_time(stamp_ns)
    msg.header.frame_id = FRAME
    msg.points = [point(ref, n) for n in range(ref.n_samples)]
    return msg


def sample_msg(ref: JointReference, n: int, stamp_ns: int) -> JointTrajectory:
    """Sample n as a one-point JointTrajectory stamped with the sim time."""
    msg = JointTrajectory(joint_names=list(JOINT_NAMES), points=[point(ref, n)])
    msg.header.stamp = ns_to_time(stamp_ns)
    msg.header.frame_id = FRAME
    return msg


def cartesian_path(ref: JointReference, stamp_ns: int = 0) -> Path:
    """X_d as nav_msgs/Path: positions (x, y, z), orientation phi about z."""
    msg = Path()
    msg.header.stamp = ns_to_time(stamp_ns)
    msg.header.frame_id = FRAME
    for n in range(ref.n_samples):
        p = PoseStamped()
        p.header.frame_id = FRAME
        p.header.stamp = ns_to_time(stamp_ns + n * dt_ns(ref.dt))
        x, y, z, phi = (float(v) for v in ref.pose[n])
        p.pose.position.x, p.pose.position.y, p.pose.position.z = x, y, z
        p.pose.orientation.z, p.pose.orientation.w = math.sin(phi / 2), math.cos(phi / 2)
        msg.poses.append(p)
    return msg


def reference_from_msg(msg: JointTrajectory, cartesian: Path | None = None) -> JointReference:
    """Rebuild the JointReference (q, dq, ddq exact; pose from `cartesian`, else NaN)."""
    path = parse_planned_path(msg)
    n, t, q, dq, ddq, dt = path.n_samples, path.t, path.q, path.dq, path.ddq, path.dt
    pose = np.full((n, 4), np.nan)
    if cartesian is not None and len(cartesian.poses) == n:
        for i, ps in enumerate(cartesian.poses):
            o = ps.pose.orientation
            pose[i] = (ps.pose.position.x, ps.pose.position.y, ps.pose.position.z,
                       2.0 * math.atan2(o.z, o.w))
    nan = np.full((n, 4), np.nan)
    arrays = [t, q, dq, ddq, pose, nan, nan.copy()]
    for a in arrays:
        a.setflags(write=False)
    return JointReference(*arrays, dt=dt)
