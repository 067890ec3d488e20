#!/usr/bin/env python3
"""An external controller for the SCARA cell, written only against docs/protocol.md.

PD-type ILC without model feedforward (the project's `pd_ilc` with
controller.feedforward=false), in its arithmetic order:
    tau(n) = 0 + ((Kp0 e(n) + Kd0 de(n)) + u_k(n)),   e = q_d - q, de = dq_d - dq
    u_k+1(n) = u_k(n) + (Gp e_k(n + s) + Gd de_k(n + s)),   n = 0 .. N-1-s
learnt at the last sample (N-1) of every complete run. Imports rclpy, numpy and message
packages only. Run it with
    python examples/external_controller/pd_ilc_controller.py [--ros-args -p NAME:=VALUE]
or, after scripts/build_ws.sh,  ros2 run scara_external_example pd_ilc_controller
and then  scripts/run_experiment.sh --controller external --iterations 15.
"""

from __future__ import annotations

import sys

import numpy as np
import rclpy
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

# docs/protocol.md, "Topics"
STREAM = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=500,
                    reliability=ReliabilityPolicy.RELIABLE,
                    durability=DurabilityPolicy.VOLATILE)
LATCHED = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                     reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
JOINTS = ["joint1", "joint2", "joint3", "joint4"]
# the gains of the project's params/controller.yaml (same names, so that file can be given)
GAINS = {"controller.kp0": [24000.0] * 4, "controller.kd0": [120.0] * 4,
         "pd_ilc.gamma_p": [6100.0] * 4,
         "pd_ilc.gamma_d": [30.5] * 4}


def ns(t) -> int:
    return int(t.sec) * 1_000_000_000 + int(t.nanosec)


class PdIlcController(Node):
    def __init__(self) -> None:
        super().__init__("pd_ilc_external")
        g = {k: np.array(self.declare_parameter(k, v).value, dtype=float)
             for k, v in GAINS.items()}
        self.kp, self.kd = g["controller.kp0"], g["controller.kd0"]
        self.gp, self.gd = g["pd_ilc.gamma_p"], g["pd_ilc.gamma_d"]
        self.shift = int(self.declare_parameter("pd_ilc.shift", 1).value)
        # what summary.json records about this node (docs/protocol.md, "Declaring the law")
        self.declare_parameter("law", "pd_ilc, no feedforward (examples/external_controller"
                               f"); kp0 {self.kp.tolist()}, kd0 {self.kd.tolist()}, gamma_p "
                               f"{self.gp.tolist()}, gamma_d {self.gd.tolist()}, shift "
                               f"{self.shift}")
        self.pub = None  # made once the path is here: the coordinator's "ready" signal
        self.run_id = ""
        self.n = 0
        self.start_ns = 0
        self.create_subscription(JointTrajectory, "planned_path", self.on_path, LATCHED)
        self.create_subscription(JointState, "joint_states", self.on_state, STREAM)

    def on_path(self, msg: JointTrajectory) -> None:
        if self.pub is not None:  # the path is fixed for the node's life
            self.get_logger().error("a second /planned_path: ignored")
            return
        pts = msg.points
        self.q_d = np.array([p.positions for p in pts], dtype=float)
        self.dq_d = np.array([p.velocities for p in pts], dtype=float)
        self.samples = len(pts)
        self.dt_ns = ns(pts[1].time_from_start) - ns(pts[0].time_from_start)
        self.u = np.zeros((self.samples, 4))  # the learnt input, kept across runs
        self.e = np.zeros((self.samples, 4))
        self.de = np.zeros((self.samples, 4))
        self.pub = self.create_publisher(JointState, "joint_torque_cmd", STREAM)
        self.get_logger().info(f"ready: {self.samples} samples, dt {self.dt_ns} ns")

    def on_state(self, msg: JointState) -> None:
        run, stamp = msg.header.frame_id, ns(msg.header.stamp)
        if self.pub is None or run == "":
            return  # no path yet, or the plant's held state between runs
        if run != self.run_id:  # a new run: sample 0 (an unfinished run is dropped)
            self.run_id, self.n, self.start_ns = run, 0, stamp
            self.e[:] = 0.0
            self.de[:] = 0.0
        n = self.n
        if n >= self.samples or stamp != self.start_ns + n * self.dt_ns:
            self.get_logger().error(f"run {run}: sample stamped {stamp} ns out of order")
            return
        e = self.q_d[n] - np.array(msg.position, dtype=float)
        de = self.dq_d[n] - np.array(msg.velocity, dtype=float)
        self.e[n], self.de[n] = e, de
        self.n += 1
        if n < self.samples - 1:  # answer samples 0 .. N-2, same stamp and run id
            tau = 0.0 + (self.kp * e + self.kd * de + self.u[n])
            cmd = JointState(name=JOINTS, effort=tau.tolist())
            cmd.header.stamp, cmd.header.frame_id = msg.header.stamp, run
            self.pub.publish(cmd)
            return
        s = self.shift  # sample N-1: not answered; learn
        self.u[:self.samples - s] += self.gp * self.e[s:] + self.gd * self.de[s:]


def main(args: list[str] | None = None) -> int:
    rclpy.init(args=args if args is not None else sys.argv)
    node = PdIlcController()
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, rclpy.executors.ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
