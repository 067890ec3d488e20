"""Viewer node: the robot as visualization_msgs/MarkerArray on /robot_markers, frame `base`.

Off the lockstep path: an observer of /joint_states (woken in batches every
`BATCH_PERIOD`, taking every queued sample; only every k-th sample of a run, `markers.every`,
and its last are deserialized and drawn). The geometry comes from the kinematics module
(`scara_sim.markers`), the messages from `scara_sim.marker_msgs`, the same builder the
coordinator uses for the bags. The planned Cartesian path (/planned_path_cartesian) is
published as a LINE_STRIP when it arrives and again whenever a subscriber joins (one
publisher, reliable, volatile, depth 10: `ros_io.MARKER_QOS`, so every publisher of the
topic offers one durability).
Between runs the held state (frame_id '') is drawn with the last run's trail. While nothing
subscribes to /robot_markers the node draws nothing (a subscriber that joins during a run
sees the trail from then on). `~/clear_trail` (std_srvs/Trigger) forgets the last run's trail;
the launcher takes the service as the sign that the node is up.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from nav_msgs.msg import Path
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger
from visualization_msgs.msg import MarkerArray

from scara_common.cdr import cdr_header
from scara_common.ros_io import LATCHED_QOS, MARKER_QOS, LeanLoop, node_loop, run_node
from scara_common.stamps import stamp_ns as time_ns
from scara_common.flat_params import ParameterSource
from scara_common.ros_params import make_node
from scara_sim.kinematics import Kinematics
from scara_sim.marker_msgs import RunMarkers, path_markers, path_poses, robot_markers
from scara_sim.markers import MarkerConfig, robot_geometry
from scara_sim.params import RobotParams

BATCH_PERIOD = 0.02  # [s] wake-up period: one batch of queued /joint_states per wake-up
WATCH_PERIOD = 0.25  # [s] how often the viewer looks for /robot_markers subscribers


def declare(p: ParameterSource) -> tuple[RobotParams, MarkerConfig]:
    """The viewer's parameters (a live node's, or the launcher's ROS-free check)."""
    robot = p.declare_config(RobotParams, "robot.")
    config = p.declare_config(MarkerConfig, "markers.")
    p.check_unknown()
    return robot, config


class ViewerNode:
    def __init__(self, context: Any, args: list[str] | None = None,
                 loop: LeanLoop | None = None) -> None:
        """`args`: the node's own --ros-args; `loop`: a single-process cell's shared loop."""
        node, p = make_node("viewer", context, args)
        self.node = node
        robot, self.config = declare(p)
        self.kin = Kinematics(robot)
        self.pub = node.create_publisher(MarkerArray, "robot_markers", MARKER_QOS)
        self.path_msg: MarkerArray | None = None
        self.watchers = 0
        self.n_samples = 0
        self.dt_ns = 0
        self.planned = np.zeros((0, 4))
        self.run: RunMarkers | None = None
        node.create_subscription(Path, "planned_path_cartesian", self._on_path, LATCHED_QOS)
        node.create_service(Trigger, "~/clear_trail", self._on_clear)
        self.loop = node_loop(node, loop, batch_period=BATCH_PERIOD)
        # /joint_states only while someone watches /robot_markers: an unwatched viewer is
        # no reader of the 1 kHz stream, so it adds nothing to the plant's publish
        self.state_sub: Any = None
        node.create_timer(WATCH_PERIOD, self._watch)

    def _watch(self) -> None:
        count = self.pub.get_subscription_count()
        if count > self.watchers and self.path_msg is not None:
            self.pub.publish(self.path_msg)  # a new subscriber: the planned path again
        self.watchers = count
        watched = count > 0
        if watched and self.state_sub is None:
            self.state_sub = self.loop.add_hot(JointState, "joint_states", self._on_state,
                                               raw=True, node=self.node, observer=True)
        elif not watched and self.state_sub is not None:
            self.loop.remove_hot(self.state_sub)
            self.state_sub = None

    def _on_clear(self, req: Trigger.Request, res: Trigger.Response) -> Trigger.Response:
        """Forget the last run's trail (drawn with the held state); a run starts its own."""
        self.run = None
        res.success, res.message = True, "trail cleared"
        return res

    def _on_path(self, msg: Path) -> None:
        poses = msg.poses
        self.n_samples = len(poses)
        if len(poses) >= 2:
            self.dt_ns = time_ns(poses[1].header.stamp) - time_ns(poses[0].header.stamp)
        self.planned = path_poses(msg)
        self.path_msg = path_markers(self.planned[:, :3], time_ns(msg.header.stamp))
        self.pub.publish(self.path_msg)

    def _on_state(self, data: bytes) -> None:
        if self.pub.get_subscription_count() == 0:
            return  # nobody draws the robot (the bags get their markers from the coordinator)
        stamp, run_id = cdr_header(data)
        if not run_id:  # the held state between runs
            msg = deserialize_message(data, JointState)
            geom = robot_geometry(self.kin, np.array(msg.position), self.config)
            trail = self.run.trail if self.run is not None else ()
            self.pub.publish(robot_markers(geom, stamp, self.kin.params.r, trail,
                                           "held state", self.config))
            return
        if self.n_samples < 2 or self.dt_ns <= 0:
            return  # no plan yet: no run can be drawn
        if self.run is None or self.run.run_id != run_id:
            self.run = RunMarkers(self.kin, self.config, self.n_samples, self.dt_ns, run_id,
                                  stamp, self.planned)
        n = self.run.due(stamp)
        if n is not None:
            msg = deserialize_message(data, JointState)
            self.pub.publish(self.run.sample(n, np.array(msg.position)))


def main(args: list[str] | None = None) -> int:
    return run_node("viewer", args, ViewerNode, lambda v: v.loop.spin())
