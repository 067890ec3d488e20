"""Controller node: the chosen control law, one command per plant sample (lockstep).

After ~/reset_iteration it answers the n-th /joint_states sample of the run (n = 0 .. N-2)
with tau = command(n, q, dq) on /joint_torque_cmd (sensor_msgs/JointState: effort = tau,
header = the sample's stamp and run id) and records sample N-1 (observe); ~/learn runs the
learning update (end_iteration), and saves the memory to `memory.file` when set, so a
restarted cell resumes learning (the file is loaded at start when it exists).

It answers only samples of the run it was armed for (`run_id`, set by the coordinator before
~/reset_iteration, in header.frame_id) with consecutive stamps; a sample of another run, a
duplicate or a gap stops the run (reported by ~/timing, scara_interfaces/srv/GetTiming:
TimingReport). Held-state samples between runs (frame_id '') are ignored.

A managed node (scara_common.ros_lifecycle): configure builds the law on the received path
(and loads `memory.file` when it exists; refused before the path came); activate arms it:
only an active controller takes ~/reset_iteration and answers samples (a run's sample in
another state is counted, `refused_inactive` in ~/timing, and logged); deactivate stops a
run in progress; cleanup releases the law (its memory: only `memory.file` keeps it). With the live
parameter `params_dir` set (only while unconfigured: the coordinator does, for an experiment
goal with another law or overrides), configure reads the law, its sections, the nominal
model and memory.file from that params folder (this node's own `declare` on
scara_common.flat_params.folder_parameters) instead of the command line's.
Size: over 350 lines: the lifecycle, the services and the sample loop share one state.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import numpy as np
from sensor_msgs.msg import JointState
from rcl_interfaces.msg import SetParametersResult
from scara_interfaces.srv import GetTiming
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory

from scara_control.config import ControllerConfig, check_controller_name
from scara_control.controllers import make_controller, nominal_model
from scara_control.laws import get_law, law_sections
from scara_control.memory import ILCMemory, check_memory_file
from scara_control.nominal import (NominalExtras, NominalMismatch, check_no_absolute_nominal,
                                   nominal_params)
from scara_common.cdr import cdr_header, joint_state_arrays, joint_state_cdr
from scara_common.config import ParameterError, field_names
from scara_common.diagnostics import STALL_TIMEOUT, Diagnostics
from scara_common.flat_params import (PARAMS_DIR_DESCRIPTION, ParameterSource,
                                      folder_parameters)
from scara_common.health import STEP_WINDOW, Health
from scara_common.ros_io import LATCHED_QOS, STREAM_QOS, LeanLoop, node_loop, run_node
from scara_common.ros_params import make_node
from scara_common.reports import timing_msg
from scara_common.stamps import seconds_ns
from scara_sim.params import RobotParams

JOINTS = ["joint1", "joint2", "joint3", "joint4"]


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


def declare(p: ParameterSource) -> tuple[ControllerConfig, Any, dict[str, Any], RobotParams,
                                          NominalExtras, str]:
    """The controller's parameters (a live node's, or the launcher's ROS-free check): the
    shared 'controller.*', every installed law's sections ('<namespace>.*', with the
    descriptors of its config dataclass), nominal model (robot.* x nominal.mismatch.*, +
    extras), memory file (checked writable). Returns (shared, the chosen law's config,
    {section: config}, ...)."""
    if p.value("controller.name") is not None:
        try:
            check_controller_name(str(p.value("controller.name")))
        except ParameterError as exc:
            raise ParameterError(f"parameter 'controller.name': {exc}") from exc
    check_no_absolute_nominal({n for n in (f"nominal.{f}" for f in field_names(RobotParams))
                               if p.value(n) is not None})
    missing = [f"robot.{n}" for n in field_names(RobotParams)
               if p.value(f"robot.{n}") is None]
    if missing:
        raise ParameterError(f"missing required parameter '{missing[0]}'")
    config = p.declare_config(ControllerConfig, "controller.")
    spec = get_law(config.name)  # a broken plug-in: its name, distribution, exception
    sections = {prefix: p.declare_config(cls, prefix + ".")
                for prefix, cls in law_sections().items()}
    # the nominal model: the robot's own parameters x the named mismatch factors
    nominal = nominal_params(p.declare_config(RobotParams, "robot."),
                             p.declare_config(NominalMismatch, "nominal.mismatch."))
    extras = p.declare_config(NominalExtras, "nominal.")
    memory_file = p.declare_value("memory.file", "", "ILC memory file (.npz) loaded at start "
                                  "if present, saved after ~/learn")
    check_memory_file(memory_file)
    p.declare_value("run_id", "", "run whose samples to answer (header.frame_id; the "
                    "coordinator sets it, between runs only)",
                    live="at the next ~/reset_iteration")
    p.declare_value("params_dir", "", PARAMS_DIR_DESCRIPTION, live="at the next configure")
    p.check_unknown()
    return config, sections[spec.namespace], sections, nominal, extras, memory_file


class ControllerNode:
    def __init__(self, context: Any, args: list[str] | None = None,
                 loop: LeanLoop | None = None) -> None:
        """`args`: the node's own --ros-args; `loop`: a single-process cell's shared loop."""
        node, p = make_node("controller", context, args, managed=True)
        node.owner = self
        self.node = node
        (self.config, self.law_config, self.sections, self.nominal, self.nominal_extras,
         self.memory_file) = declare(p)
        # the command line's values; configure takes params_dir's when it is set
        self.cli = (self.config, self.law_config, self.sections, self.nominal,
                    self.nominal_extras, self.memory_file)
        self.ctrl: Any = None
        self.n = 0
        self.armed = False
        self.complete = False
        self.ignored = 0
        self.run_id = ""
        self.next_ns = -1
        self.active = False
        self.refused_inactive = 0
        self.reference: Any = None
        self.path_refused: list[str] = []  # later /planned_path messages (never applied)
        node.add_on_set_parameters_callback(self._on_set)
        self.pub = node.create_publisher(JointState, "joint_torque_cmd", STREAM_QOS)
        node.create_subscription(JointTrajectory, "planned_path", self._on_path, LATCHED_QOS)
        node.create_service(Trigger, "~/reset_iteration", self._on_reset)
        node.create_service(Trigger, "~/learn", self._on_learn)
        node.create_service(Trigger, "~/save_memory", self._on_save)
        node.create_service(GetTiming, "~/timing", self._on_timing)
        self.arrivals: list[float] = []
        self.computes: list[float] = []
        self.timing: dict[str, Any] = {}
        self.loop = node_loop(node, loop)
        self.loop.add_hot(JointState, "joint_states", self._on_state, node=node, raw=True)
        self.sq = np.zeros(4)  # sum of e^2 over the run's samples, for its E_rms
        self.health = Health("controller: control law", STALL_TIMEOUT)
        self.health.extra["step"] = "control law per sample [us]"
        self._health_n = -1
        Diagnostics(node, self.health, self._refresh_health)

    def _on_set(self, params: list[Any]) -> SetParametersResult:
        """run_id changes between runs only (the coordinator sets it before
        ~/reset_iteration and checks the answer); during a run any change is refused."""
        if self.armed and self.n > 0:
            return SetParametersResult(successful=False, reason="a run is in progress: "
                                       "run_id changes between runs only (the coordinator "
                                       "sets it)")
        if any(p.name == "params_dir" for p in params) and self.ctrl is not None:
            return SetParametersResult(successful=False, reason="params_dir is read at "
                                       "configure: set it while /controller is unconfigured")
        return SetParametersResult(successful=True)

    def _on_path(self, msg: JointTrajectory) -> None:
        from scara_sim.plant_node import path_refusal
        from scara_traj.ros_convert import reference_from_msg

        if self.reference is not None:  # the first path only: the cell's path is fixed
            why = path_refusal(self.node, msg, self.reference)
            self.path_refused.append(why)
            self.health.refused(why)
            if self.armed:
                self._stop(f"refused /planned_path: {why}")
            else:
                self.node.get_logger().error(f"planned path refused: {why}")
            return
        self.reference = reference_from_msg(msg)
        self.node.get_logger().info(f"planned path received: {self.reference.n_samples} "
                                    "samples")

    # -- lifecycle (ManagedNode) -------------------------------------------------------
    def configure(self) -> str | None:
        """The law on the received path (and its memory from memory.file, if present)."""
        if self.reference is None:
            return "no /planned_path received yet"
        folder = str(self.node.get_parameter("params_dir").value)
        try:  # the controller's declare() on that folder's values (its law, model, memory)
            values = declare(folder_parameters(folder, "controller")) if folder else self.cli
        except (OSError, ValueError) as exc:
            return f"params_dir {folder}: {exc}"
        (self.config, self.law_config, self.sections, self.nominal, self.nominal_extras,
         self.memory_file) = values
        ref = self.reference
        model = nominal_model(self.config.name, self.nominal, self.nominal_extras)
        self.ctrl = make_controller(self.config, self.law_config, ref, model, self.sections)
        self.samples, self.dt = ref.n_samples, ref.dt
        self.limit = self.config.stability.divergence_limit
        log = self.node.get_logger()
        if self.memory_file and Path(self.memory_file).is_file():
            try:
                self.ctrl.memory = ILCMemory.load(self.memory_file, self.ctrl.name,
                                                  self.samples)
            except (OSError, ValueError) as exc:
                self.ctrl = None
                return f"memory.file {self.memory_file}: {exc}"
            log.info(f"resumed ILC memory from {self.memory_file} "
                     f"({self.ctrl.memory.iterations} iterations learnt)")
        log.info(f"controller {self.ctrl.name} ready, {self.samples} samples")
        return None

    def activate(self) -> str | None:
        self.active = True
        return None

    def deactivate(self) -> str | None:
        if self.armed:
            self._stop(f"deactivated at sample {self.n}")
        self.active = self.armed = self.complete = False
        return None

    def cleanup(self) -> str | None:
        self.active = self.armed = self.complete = False
        self.ctrl = None
        return None

    def _fail(self, res: Trigger.Response, text: str) -> Trigger.Response:
        res.success, res.message = False, text
        return res

    def _on_reset(self, req: Trigger.Request, res: Trigger.Response) -> Trigger.Response:
        if not self.active:
            return self._fail(res, self.node.refusal("~/reset_iteration"))
        self.ctrl.reset_iteration()
        self.run_id = str(self.node.get_parameter("run_id").value)
        self.next_ns = -1
        self.n, self.armed, self.complete = 0, True, False
        self.timing = {}
        self.arrivals, self.computes = [], []
        self.sq = np.zeros(4)
        self.health.arm()
        res.success, res.message = True, f"armed for {self.samples} samples of run " \
            f"'{self.run_id}'"
        return res

    def _on_learn(self, req: Trigger.Request, res: Trigger.Response) -> Trigger.Response:
        if not self.complete:
            return self._fail(res, f"iteration incomplete ({self.n} of {self.samples} "
                              "samples): nothing learnt")
        events = getattr(self.ctrl, "events", [])  # a learning supervisor's actions
        seen = len(events)
        self.ctrl.end_iteration()
        self.complete = False
        self.timing = timing_stats(self.arrivals, self.computes, self.dt)
        self.timing["learning_events"] = list(events[seen:])
        self.health.learnt(np.degrees(np.sqrt(self.sq / max(self.n, 1))), events[seen:])
        self.health.iteration = self.ctrl.memory.iterations  # kept after a cleanup
        self.node.get_logger().info(
            f"iteration learnt; control law {self.timing['compute_us']['p50']:.0f} us per "
            f"sample (p50), period p99 {self.timing['period_us']['p99']:.0f} us")
        if self.memory_file:
            try:
                self.ctrl.memory.save(self.memory_file)
            except OSError as exc:
                return self._fail(res, f"learnt, but memory.file not saved: {exc}")
        res.success = True
        res.message = f"learnt: {self.ctrl.memory.iterations} iterations in memory"
        return res

    def _on_timing(self, req: GetTiming.Request, res: GetTiming.Response
                   ) -> GetTiming.Response:
        res.success = True
        res.timing = timing_msg(self.timing, self.run_id, self.path_refused,
                                self.refused_inactive)
        return res

    def _on_save(self, req: Trigger.Request, res: Trigger.Response) -> Trigger.Response:
        if self.ctrl is None or not self.memory_file:
            return self._fail(res, "no controller or memory.file not set")
        try:
            res.success, res.message = True, str(self.ctrl.memory.save(self.memory_file))
        except OSError as exc:
            return self._fail(res, f"memory.file not saved: {exc}")
        return res

    def _refresh_health(self) -> None:
        """/diagnostics, once a second: state, the run's progress and its timing."""
        h = self.health
        # a run's phase, else the lifecycle state (configure builds the law)
        h.state = ("running" if self.armed and self.n > 0 else "armed" if self.armed else
                   "active" if self.active else "inactive" if self.ctrl is not None else
                   "unconfigured")
        # after cleanup (the law released) the last learnt iteration is kept
        h.iteration = self.ctrl.memory.iterations if self.ctrl is not None else h.iteration
        h.steps_us.clear()
        h.steps(np.array(self.computes[-STEP_WINDOW:]) * 1e6)
        if self.arrivals:
            h.late_steps = int(np.sum(np.diff(self.arrivals) > 1.5 * self.dt))
        if not self.armed:
            h.disarm()
        elif self.n != self._health_n:
            self._health_n = self.n
            h.sample()

    def _stop(self, why: str, refused: bool = False) -> None:
        """Stop the run: a refused message (WARN on /diagnostics) or a fault (ERROR)."""
        if refused:
            self.health.refused(why)
        else:
            self.health.fault(why)
        self.armed = False
        self.timing = {"diverged": why}
        self.node.get_logger().error(f"run stopped: {why}")  # once per run

    def _on_state(self, data: bytes) -> None:
        stamp, frame = cdr_header(data)  # CDR read in place (scara_common.cdr)
        if not self.armed or not frame:
            if frame and not self.active:  # a run's sample, and this controller not active
                self.refused_inactive += 1
                self.node.get_logger().warn("refused /joint_states of run "
                                            f"'{frame}': " + self.node.refusal("a sample"),
                                            throttle_duration_sec=1.0)
            self.ignored += 1  # between runs, or the plant's held state
            return
        if frame != self.run_id:
            self._stop(f"sample {self.n}: /joint_states of run '{frame}' "
                       f"(this run is '{self.run_id}'): another plant on the domain?",
                       refused=True)
            return
        if self.next_ns >= 0 and stamp != self.next_ns:
            self._stop(f"sample {self.n}: /joint_states stamped {stamp} ns, expected "
                       f"{self.next_ns} ns (a duplicate or a lost sample)", refused=True)
            return
        self.next_ns = stamp + seconds_ns(self.dt)
        q, dq, _ = joint_state_arrays(data)
        t0 = time.perf_counter()
        self.arrivals.append(t0)
        e = self.ctrl.q_d[self.n] - q
        self.sq += e * e
        err = float(np.max(np.abs(e)))
        if not err <= self.limit:  # the batch engine's divergence guard, same message
            self._stop(f"sample {self.n}: |e| = {err:.3g} rad exceeds "
                       f"controller.stability.divergence_limit = {self.limit:g}")
            return
        if self.n < self.samples - 1:
            tau = self.ctrl.command(self.n, q, dq)
            # the sample's stamp and run id; effort = tau
            self.pub.publish(joint_state_cdr(stamp, frame, JOINTS, (), (), tau))
            self.computes.append(time.perf_counter() - t0)
            self.n += 1
            return
        self.ctrl.observe(self.n, q, dq)
        self.n += 1
        self.armed, self.complete = False, True


def main(args: list[str] | None = None) -> int:
    return run_node("controller", args, ControllerNode, lambda ctrl: ctrl.loop.spin())
