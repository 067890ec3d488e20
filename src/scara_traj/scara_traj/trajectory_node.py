"""Trajectory node: the B-spline pick path's joint references on the sim clock.

Publishes the whole plan once, transient local, on /planned_path (JointTrajectory, one point
per sample) and /planned_path_cartesian (nav_msgs/Path); then streams sample n on /reference
(a one-point JointTrajectory stamped with the sim time) for the n-th run sample on
/joint_states after ~/reset (n = 0 .. N-1; a run's samples carry its id in frame_id, the
plant's held state and its idle /clock between runs are no samples).
"""

from __future__ import annotations

from typing import Any

from nav_msgs.msg import Path
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory

from scara_sim.kinematics import Kinematics
from scara_sim.params import RobotParams
from scara_common.cdr import cdr_header, trajectory_point_cdr, with_stamp
from scara_common.flat_params import ParameterSource
from scara_common.ros_io import LATCHED_QOS, STREAM_QOS, LeanLoop, node_loop, run_node
from scara_common.ros_params import make_node
from scara_traj.path import PathConfig, make_reference
from scara_traj.ros_convert import (FRAME, JOINT_NAMES, cartesian_path, dt_ns,
                                    planned_path)


def declare(p: ParameterSource) -> tuple[RobotParams, PathConfig]:
    """The trajectory's parameters (a live node's, or the launcher's ROS-free check)."""
    robot = p.declare_config(RobotParams, "robot.")
    config = p.declare_config(PathConfig, "path.")
    p.check_unknown()
    return robot, config


class TrajectoryNode:
    def __init__(self, context: Any, args: list[str] | None = None,
                 loop: LeanLoop | None = None) -> None:
        """`args`: the node's own --ros-args; `loop`: a single-process cell's shared loop."""
        node, p = make_node("trajectory", context, args)
        self.node = node
        robot, config = declare(p)
        self.reference = make_reference(config, Kinematics(robot))
        self.n = 0
        self.pub_plan = node.create_publisher(JointTrajectory, "planned_path", LATCHED_QOS)
        self.pub_cart = node.create_publisher(Path, "planned_path_cartesian", LATCHED_QOS)
        self.pub_ref = node.create_publisher(JointTrajectory, "reference", STREAM_QOS)
        self.pub_plan.publish(planned_path(self.reference))
        self.pub_cart.publish(cartesian_path(self.reference))
        node.create_service(Trigger, "~/reset", self._on_reset)
        # each sample serialized once; a run's sample restamps it (scara_common.cdr)
        ref = self.reference
        self.samples = [trajectory_point_cdr(0, FRAME, JOINT_NAMES, ref.q[n], ref.dq[n],
                                             ref.ddq[n], (), n * dt_ns(ref.dt))
                        for n in range(ref.n_samples)]
        self.loop = node_loop(node, loop, batch_period=0.005)
        self.loop.add_hot(JointState, "joint_states", self._on_sample, node=node,
                          observer=True, raw=True)
        node.get_logger().info(f"planned path published: {self.reference.n_samples} samples")

    def _on_reset(self, req: Trigger.Request, res: Trigger.Response) -> Trigger.Response:
        self.n = 0
        res.success, res.message = True, "reference rewound to sample 0"
        return res

    def _on_sample(self, data: bytes) -> None:
        stamp, run_id = cdr_header(data)
        if not run_id or self.n >= self.reference.n_samples:
            return  # the held state between runs, or past the path's end
        self.pub_ref.publish(with_stamp(self.samples[self.n], stamp))
        self.n += 1


def main(args: list[str] | None = None) -> int:
    return run_node("trajectory", args, TrajectoryNode, lambda traj: traj.loop.spin())
