"""Controller node: the chosen control law, one command per plant sample (lockstep).

After ~/reset_iteration it answers the n-th /joint_states sample (n = 0 .. N-2) with
tau = command(n, q, dq) on /joint_torque_cmd and records sample N-1 (observe); ~/learn runs
the learning update (end_iteration), and saves the memory to `memory.file` when set, so a
restarted cell resumes learning (the file is loaded at start when it exists).
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

import numpy as np
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, MultiArrayDimension
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory

from scara_control.config import ControllerConfig, check_controller_name
from scara_control.controllers import make_controller
from scara_control.fuzzy import FuzzyConfig
from scara_control.memory import ILCMemory
from scara_sim.config import ParameterError, field_names
from scara_sim.lumped import LumpedDynamics
from scara_sim.params import RobotParams
from scara_sim.ros_io import LATCHED_QOS, STREAM_QOS, LeanLoop, run_node
from scara_sim.ros_params import check_unknown, declare_config, declare_value


def _pct(a: np.ndarray) -> dict[str, float]:
    if a.size == 0:
        return {"p50": 0.0, "p99": 0.0, "max": 0.0}
    return {"p50": float(np.percentile(a, 50)), "p99": float(np.percentile(a, 99)),
            "max": float(a.max())}


def timing_stats(arrivals: list[float], computes: list[float], dt: float) -> dict[str, Any]:
    """Period between state arrivals and its jitter |period - dt|, control-law time (us);
    `late_periods`: states that came more than 1.5 dt after the previous one."""
    period = np.diff(np.array(arrivals)) * 1e6
    mean = float(period.mean()) if period.size else 0.0
    return {"period_us": {"mean": mean, **_pct(period)},
            "jitter_us": _pct(np.abs(period - dt * 1e6)),
            "compute_us": _pct(np.array(computes) * 1e6),
            "late_periods": int(np.sum(period > 1.5 * dt * 1e6))}


class ControllerNode:
    def __init__(self, context: Any) -> None:
        self.node = node = Node("controller", context=context)
        overrides = node._parameter_overrides
        if "controller.name" in overrides:
            try:
                check_controller_name(str(overrides["controller.name"].value))
            except ParameterError as exc:
                raise ParameterError(f"parameter 'controller.name': {exc}") from exc
        missing = [f"nominal.{n}" for n in field_names(RobotParams)
                   if f"nominal.{n}" not in overrides]
        if missing:
            raise ParameterError(f"missing required parameter '{missing[0]}'")
        self.config = declare_config(node, ControllerConfig, "controller.")
        self.fuzzy = declare_config(node, FuzzyConfig, "fuzzy.")
        self.nominal = declare_config(node, RobotParams, "nominal.")
        self.memory_file = declare_value(node, "memory.file", "", "ILC memory file (.npz) "
                                         "loaded at start if present, saved after ~/learn")
        check_unknown(node, ("",))
        self.ctrl: Any = None
        self.n = 0
        self.armed = False
        self.complete = False
        self.ignored = 0
        self.cmd = Float64MultiArray()
        self.cmd.layout.dim = [MultiArrayDimension(label="joint", size=4, stride=4)]
        self.pub = node.create_publisher(Float64MultiArray, "/joint_torque_cmd", STREAM_QOS)
        node.create_subscription(JointTrajectory, "/planned_path", self._on_path, LATCHED_QOS)
        node.create_service(Trigger, "~/reset_iteration", self._on_reset)
        node.create_service(Trigger, "~/learn", self._on_learn)
        node.create_service(Trigger, "~/save_memory", self._on_save)
        node.create_service(Trigger, "~/timing", self._on_timing)
        self.arrivals: list[float] = []
        self.computes: list[float] = []
        self.timing: dict[str, Any] = {}
        self.loop = LeanLoop(node)
        self.loop.add_hot(JointState, "/joint_states", self._on_state)

    def _on_path(self, msg: JointTrajectory) -> None:
        from scara_traj.ros_convert import reference_from_msg
        ref = reference_from_msg(msg)
        self.ctrl = make_controller(self.config, ref, LumpedDynamics(self.nominal), self.fuzzy)
        self.samples, self.dt = ref.n_samples, ref.dt
        self.limit = self.config.stability.divergence_limit
        log = self.node.get_logger()
        if self.memory_file and Path(self.memory_file).is_file():
            self.ctrl.memory = ILCMemory.load(self.memory_file, self.ctrl.name, self.samples)
            log.info(f"resumed ILC memory from {self.memory_file} "
                     f"({self.ctrl.memory.iterations} iterations learnt)")
        log.info(f"controller {self.ctrl.name} ready, {self.samples} samples")

    def _fail(self, res: Trigger.Response, text: str) -> Trigger.Response:
        res.success, res.message = False, text
        return res

    def _on_reset(self, req: Trigger.Request, res: Trigger.Response) -> Trigger.Response:
        if self.ctrl is None:
            return self._fail(res, "no planned path yet")
        self.ctrl.reset_iteration()
        self.n, self.armed, self.complete = 0, True, False
        self.diverged, self.timing = "", {}
        self.arrivals, self.computes = [], []
        res.success, res.message = True, f"armed for {self.samples} samples"
        return res

    def _on_learn(self, req: Trigger.Request, res: Trigger.Response) -> Trigger.Response:
        if not self.complete:
            return self._fail(res, f"iteration incomplete ({self.n} of {self.samples} "
                              "samples): nothing learnt")
        self.ctrl.end_iteration()
        self.complete = False
        self.timing = timing_stats(self.arrivals, self.computes, self.dt)
        self.node.get_logger().info(
            f"iteration learnt; control law {self.timing['compute_us']['p50']:.0f} us per "
            f"sample (p50), period p99 {self.timing['period_us']['p99']:.0f} us")
        if self.memory_file:
            self.ctrl.memory.save(self.memory_file)
        res.success = True
        res.message = f"learnt: {self.ctrl.memory.iterations} iterations in memory"
        return res

    def _on_timing(self, req: Trigger.Request, res: Trigger.Response) -> Trigger.Response:
        res.success, res.message = True, json.dumps(self.timing)
        return res

    def _on_save(self, req: Trigger.Request, res: Trigger.Response) -> Trigger.Response:
        if self.ctrl is None or not self.memory_file:
            return self._fail(res, "no controller or memory.file not set")
        res.success, res.message = True, str(self.ctrl.memory.save(self.memory_file))
        return res

    def _on_state(self, msg: JointState) -> None:
        if not self.armed:
            self.ignored += 1
            return
        q = np.array(msg.position, dtype=float)
        dq = np.array(msg.velocity, dtype=float)
        t0 = time.perf_counter()
        self.arrivals.append(t0)
        err = float(np.max(np.abs(self.ctrl.q_d[self.n] - q)))
        if err > self.limit:  # the batch engine's divergence guard, same message
            self.armed = False
            self.diverged = (f"sample {self.n}: |e| = {err:.3g} rad exceeds "
                             f"controller.stability.divergence_limit = {self.limit:g}")
            self.timing = {"diverged": self.diverged}
            self.node.get_logger().error(f"run stopped: {self.diverged}")
            return
        if self.n < self.samples - 1:
            self.cmd.data = self.ctrl.command(self.n, q, dq).tolist()
            self.pub.publish(self.cmd)
            self.computes.append(time.perf_counter() - t0)
            self.n += 1
            return
        self.ctrl.observe(self.n, q, dq)
        self.n += 1
        self.armed, self.complete = False, True


def main(args: list[str] | None = None) -> int:
    return run_node("controller", args, ControllerNode, lambda ctrl: ctrl.loop.spin())
