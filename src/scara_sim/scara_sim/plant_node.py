"""Plant node: the Pinocchio closed-chain robot (PlantSimulator) stepped in lockstep.

Publishes /clock and /joint_states (measured q, dq; effort = torque applied over the step
that led to the sample) for every sample; takes /joint_torque_cmd (std_msgs/Float64MultiArray,
four torques). Lockstep: after publishing sample n it waits for the command computed from it,
applies it over [t_n, t_n+1] and publishes sample n+1; a run is samples 0..N-1 of the path
received on /planned_path. Services: ~/reset (back to the start state), ~/start (run).
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass
from typing import Any

import numpy as np
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory

from scara_sim.config import ParameterError
from scara_sim.disturbance import Disturbance, ScenarioConfig, Sensor
from scara_sim.params import RobotParams
from scara_sim.plant import Plant, PlantConfig
from scara_sim.ros_io import LATCHED_QOS, STREAM_QOS, LeanLoop, run_node
from scara_sim.ros_params import check_unknown, declare_config, declare_value
from scara_sim.simulator import PlantSimulator

JOINTS = ["joint1", "joint2", "joint3", "joint4"]


@dataclass(frozen=True)
class PathSamples:
    """What the plant needs of the planned path: the sample grid and q_d, dq_d."""

    t: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    dt: float

    @property
    def n_samples(self) -> int:
        return int(self.t.shape[0])

    @classmethod
    def from_msg(cls, msg: JointTrajectory) -> "PathSamples":
        pts = msg.points
        if len(pts) < 2:
            raise ValueError(f"need at least 2 points, got {len(pts)}")
        q = np.array([p.positions for p in pts], dtype=float)
        dq = np.array([p.velocities for p in pts], dtype=float)
        if q.shape != (len(pts), 4) or dq.shape != q.shape or not np.all(np.isfinite(q)):
            raise ValueError("positions and velocities must be 4 finite values per point")
        d = pts[1].time_from_start
        dt = (d.sec * 1_000_000_000 + d.nanosec) / 1e9
        if not dt > 0:
            raise ValueError("points must be increasing in time")
        return cls(np.arange(len(pts)) * dt, q, dq, dt)


class PlantNode:
    def __init__(self, context: Any) -> None:
        self.node = node = Node("plant", context=context)
        self.robot = declare_config(node, RobotParams, "robot.")
        self.config = declare_config(node, PlantConfig, "")
        self.scenario = declare_config(node, ScenarioConfig, "")
        declare_value(node, "iteration", 1, "index of the next run (seeds disturbance and "
                      "noise streams; the coordinator sets it)", 1, 1_000_000)
        self.reset_state = declare_value(
            node, "reset_state", [float("nan")] * 8, "state [theta(4), dtheta(4)] ~/reset "
            "puts the plant in; NaN entries mean the path's start state [rad, rad/s]")
        self.mode = declare_value(node, "mode", "lockstep", "lockstep: step when the command "
                                  "of the current sample arrived; realtime: free-running at "
                                  "1/dt of wall time, holding the last command when late")
        if self.mode not in ("lockstep", "realtime"):
            raise ParameterError(f"parameter 'mode' = {self.mode!r} is not one of: "
                                 "lockstep, realtime")
        check_unknown(node, ("",))
        self.plant = Plant(None, self.config, self.robot)
        self.sim: PlantSimulator | None = None
        self.reference: Any = None
        self.running = False
        self.refused = 0
        self.stray = 0
        self.clock_ns = 0
        self.dt_ns = 1_000_000
        self.pub_js = node.create_publisher(JointState, "/joint_states", STREAM_QOS)
        self.pub_clock = node.create_publisher(Clock, "/clock", STREAM_QOS)
        node.create_subscription(JointTrajectory, "/planned_path", self._on_path, LATCHED_QOS)
        node.create_service(Trigger, "~/reset", self._on_reset)
        node.create_service(Trigger, "~/start", self._on_start)
        node.create_service(Trigger, "~/run_report", self._on_report)
        self.cmds: list[np.ndarray] = []
        self.report: dict[str, Any] = {}
        self.rt_pending = False
        self.loop = LeanLoop(node)
        self.loop.add_hot(Float64MultiArray, "/joint_torque_cmd", self._on_cmd)
        self.js = JointState(name=list(JOINTS))
        self.clk = Clock()

    # -- path and reset ---------------------------------------------------------------
    def _on_path(self, msg: JointTrajectory) -> None:
        try:
            self.reference = ref = PathSamples.from_msg(msg)
        except ValueError as exc:
            self.node.get_logger().error(f"planned path refused: {exc}")
            return
        scen = self.scenario
        dist = (Disturbance(scen.disturbance, ref.t, ref.q, ref.dq, scen.seed)
                if scen.disturbance.any_enabled else None)
        sensor = Sensor(scen.sensor, scen.seed, ref.n_samples) if scen.sensor.any_enabled \
            else None
        self.sim = PlantSimulator(self.plant, dist, sensor, ref.dt)
        self.dt_ns = int(round(ref.dt * 1e9))
        self._reset()
        self.node.get_logger().info(f"planned path received: {ref.n_samples} samples")

    def _reset(self) -> None:
        ref, sim = self.reference, self.sim
        x0 = np.concatenate([ref.q[0], ref.dq[0]])
        given = np.array(self.node.get_parameter("reset_state").value, dtype=float)
        x0 = np.where(np.isnan(given), x0, given) if given.shape == (8,) else x0
        sim.reset(x0, int(self.node.get_parameter("iteration").value))
        self.running = False

    def _on_reset(self, req: Trigger.Request, res: Trigger.Response) -> Trigger.Response:
        if self.sim is None:
            res.success, res.message = False, "no planned path yet"
            return res
        if self.running:
            self.node.get_logger().warn(f"reset during a run at sample {self.sim.n}: "
                                        "run aborted")
            self.report["aborted"] = f"reset at sample {self.sim.n}"
        self._reset()
        res.success, res.message = True, f"reset (iteration {self.sim.iteration})"
        return res

    def _on_start(self, req: Trigger.Request, res: Trigger.Response) -> Trigger.Response:
        if self.sim is None or self.running or self.sim.n != 0:
            res.success = False
            res.message = ("no planned path yet" if self.sim is None else
                           "already running" if self.running else "reset first")
            return res
        self.running = True
        self.t_start = time.perf_counter()
        self.run_start_ns = self.clock_ns
        self.cmds = []
        res.success, res.message = True, f"{self.mode} run of {self.reference.n_samples} samples"
        if self.mode == "realtime":
            self.rt_pending = True  # the main loop runs it (this is a service callback)
        else:
            self.report = {"mode": "lockstep", "refused": self.refused}
            self._publish()
        return res

    def _on_report(self, req: Trigger.Request, res: Trigger.Response) -> Trigger.Response:
        res.success, res.message = True, json.dumps(self.report)
        return res

    # -- lockstep ---------------------------------------------------------------------
    def _publish(self) -> None:
        sim = self.sim
        stamp = self.run_start_ns + sim.n * self.dt_ns
        self.clock_ns = stamp + self.dt_ns  # the next run starts one sample later
        clk = self.clk
        clk.clock.sec, clk.clock.nanosec = divmod(stamp, 1_000_000_000)
        q, dq = sim.measure()
        js = self.js
        js.header.stamp = clk.clock
        js.position, js.velocity, js.effort = q.tolist(), dq.tolist(), \
            sim.last_torque.tolist()
        self.pub_js.publish(js)  # first: the controller waits for it
        self.pub_clock.publish(clk)
        if sim.n == self.reference.n_samples - 1:
            self.running = False
            self.report["wall_s"] = time.perf_counter() - self.t_start

    def _on_cmd(self, msg: Float64MultiArray) -> None:
        tau = np.asarray(msg.data, dtype=float)
        if tau.shape != (4,) or not np.all(np.isfinite(tau)):
            self.refused += 1
            self.node.get_logger().error(
                f"refused torque command #{self.refused}: need 4 finite values, got "
                f"{list(msg.data)!r}")
            return
        if not self.running:
            self.stray += 1
            return
        if self.mode == "realtime":
            self.cmds.append(tau)
            return
        try:
            self.sim.step(tau)
        except ValueError as exc:
            self._abort(f"plant step failed at sample {self.sim.n}: {exc}")
            return
        self._publish()

    def _abort(self, reason: str) -> None:
        self.node.get_logger().error(f"run aborted: {reason}")
        self.running = False
        self.report["aborted"] = reason


    def run_realtime(self) -> None:
        """Free-running run: tick n+1 integrates [t_n, t_n+1] with command n if it arrived
        before the tick, else with the last command received (a late step)."""
        self.rt_pending = False
        sim, period = self.sim, self.dt_ns / 1e9
        late, lateness, aborted = 0, [], ""
        t0 = time.monotonic()
        self._publish()
        while self.running and self.node.context.ok():
            n = sim.n
            deadline = t0 + (n + 1) * period
            while (now := time.monotonic()) < deadline and self.running:
                self.loop.spin_once(timeout_ns=max(int((deadline - now) * 1e9), 0))
            if not self.running:  # reset during the run
                break
            lateness.append(now - deadline)
            if len(self.cmds) > n:
                tau = self.cmds[n]
            else:
                late += 1
                tau = self.cmds[-1] if self.cmds else np.zeros(4)
            try:
                sim.step(tau)
            except ValueError as exc:
                aborted = f"plant step failed at sample {sim.n} after {late} late steps: {exc}"
                self.running = False
                break
            self._publish()
        us = np.array(lateness) * 1e6 if lateness else np.zeros(1)
        self.report = {"mode": "realtime", "wall_s": time.perf_counter() - self.t_start,
                       "steps": len(lateness), "late_steps": late,
                       "tick_lateness_us": {"p50": float(np.percentile(us, 50)),
                                            "p99": float(np.percentile(us, 99)),
                                            "max": float(us.max())},
                       "refused": self.refused}
        if aborted:
            self._abort(aborted)
        self.node.get_logger().info(f"realtime run: {late} of {len(lateness)} steps late")

    def spin(self) -> None:
        while self.node.context.ok():
            if self.rt_pending:
                self.run_realtime()
            else:
                self.loop.spin_once()


def main(args: list[str] | None = None) -> int:
    return run_node("plant", args, PlantNode, lambda plant: plant.spin())
