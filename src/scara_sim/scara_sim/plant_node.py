"""Plant node: the Pinocchio closed-chain robot (PlantSimulator) stepped in lockstep.

Publishes /clock and /joint_states (measured q, dq; effort = torque applied over the step
that led to the sample, after clipping) for every sample of a run; takes /joint_torque_cmd
(sensor_msgs/JointState, effort = four torques). Lockstep: after publishing sample n it
waits for the command computed from it, applies it over [t_n, t_n+1] and publishes sample
n+1; a run is samples 0..N-1 of the path received on /planned_path.

Run identity: the coordinator sets `run_id` before ~/reset; every sample of the run carries
it in header.frame_id, and a command is applied only when it carries the same run id and the
stamp of the sample it answers. Anything else on /joint_torque_cmd during a run (a foreign
publisher, a duplicate, a command for a sample that was not asked for, non-finite torques)
stops the run with a reason in ~/run_report. Between runs the plant publishes its held state
at `idle_rate` (frame_id '', stamped with the current sim time; never recorded), and /clock
at the same rate, also while armed: the held time, the stamp of the last sample (0 before
the first run, which starts at one dt), so an idle tick is never a run's sample stamp.
Services: ~/reset (scara_interfaces/srv/ResetRun: back to the start state; answers the run
armed, RunStart), ~/start (std_srvs/Trigger: run), ~/run_report (GetRunReport: RunReport;
after a finished run the true states at the samples and at `dense_points` points per
interval between them, float64[], for the coordinator's sampled and continuous errors).

A managed node (scara_common.ros_lifecycle): configure builds the plant model and its
simulator on the received path (refused before the path came); activate arms it: only an
active plant takes ~/reset, ~/start and commands (refused with the reason otherwise, and a
command counted in ~/run_report's `refused_inactive`); deactivate aborts a run in progress;
cleanup releases the model. The held state between runs is published while configured.
With the live parameter `params_dir` set (only while unconfigured: the coordinator does, for
an experiment goal with overrides), configure reads the model's values (robot, plant,
scenario, reset_state) from that params folder through this node's own `declare` on
scara_common.flat_params.folder_parameters, instead of the command line's; '' goes back to
the command line's. (`ros2 param get` still shows the command line's read-only values.)
Size: over 350 lines: the lifecycle, the services and the sample loop share one state.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from rcl_interfaces.msg import SetParametersResult
from scara_interfaces.msg import RunStart
from scara_interfaces.srv import GetRunReport, ResetRun
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory

from scara_common.cdr import cdr_header, clock_cdr, joint_state_arrays, joint_state_cdr
from scara_common.config import ParameterError
from scara_common.diagnostics import STALL_TIMEOUT, Diagnostics
from scara_common.flat_params import (PARAMS_DIR_DESCRIPTION, ParameterSource,
                                      folder_parameters)
from scara_common.health import Health
from scara_common.path_msg import ConvertError, parse_planned_path
from scara_common.reports import run_report_msg
from scara_common.ros_io import (LATCHED_QOS, STREAM_QOS, LeanLoop, node_loop,
                                 publisher_names, run_node)
from scara_common.ros_params import make_node
from scara_common.stamps import seconds_ns, split_ns
from scara_sim.disturbance import Disturbance, ScenarioConfig, Sensor
from scara_sim.params import RobotParams
from scara_sim.plant import PlantConfig, make_plant
from scara_sim.simulator import PlantSimulator

JOINTS = ["joint1", "joint2", "joint3", "joint4"]
CMD_TOPIC = "joint_torque_cmd"


MODES = ("lockstep", "realtime")


def path_refusal(node: Any, msg: JointTrajectory, reference: Any) -> str:
    """Why a /planned_path after the first is refused: a copy or another path, and the
    topic's publishers (the path of a cell is fixed while its nodes live)."""
    pubs = ", ".join(publisher_names(node, "planned_path")) or "none left"
    try:
        q = np.array([p.positions for p in msg.points], dtype=float)
        same = q.shape == reference.q.shape and bool(np.all(q == reference.q))
    except (TypeError, ValueError):
        same = False
    what = "a copy of the path" if same else "a different path"
    return f"a second /planned_path ({what}; publishers: {pubs})"


def declare(p: ParameterSource) -> tuple[RobotParams, PlantConfig, ScenarioConfig, str, float,
                                          np.ndarray]:
    """The plant's parameters (a live node's, or the launcher's ROS-free check of them):
    robot, plant config, scenario, mode, idle rate, reset state (8 values)."""
    robot = p.declare_config(RobotParams, "robot.")
    config = p.declare_config(PlantConfig, "")
    scenario = p.declare_config(ScenarioConfig, "")
    p.declare_value("iteration", 1, "index of the next run (seeds disturbance and noise "
                    "streams; the coordinator sets it, between runs only)", 1, 1_000_000,
                    live="at the next ~/reset")
    p.declare_value("run_id", "", "tag of the next run, carried in header.frame_id of its "
                    "samples and commands (the coordinator sets it, between runs only)",
                    live="at the next ~/reset")
    reset = p.declare_value("reset_state", [float("nan")] * 8, "state [theta(4), "
                            "dtheta(4)] ~/reset puts the plant in; NaN entries mean the "
                            "path's start state [rad, rad/s] (read at start only)")
    if len(reset) != 8:
        raise ParameterError(f"parameter 'reset_state' needs 8 entries [theta(4), "
                             f"dtheta(4)], got {len(reset)}")
    mode = p.declare_value("mode", "lockstep", "lockstep: step when the command of the "
                           "current sample arrived; realtime: free-running at 1/dt of wall "
                           "time, holding the last command when late")
    if mode not in MODES:
        raise ParameterError(f"parameter 'mode' = {mode!r} is not one of: "
                             + ", ".join(MODES))
    idle_rate = p.declare_value("idle_rate", 10.0, "rate of the held-state /joint_states "
                                "between runs (wall clock)", 0.1, 1000.0)
    p.declare_value("params_dir", "", PARAMS_DIR_DESCRIPTION, live="at the next configure")
    p.check_unknown()
    return robot, config, scenario, mode, idle_rate, np.array(reset, dtype=float)


class PlantNode:
    def __init__(self, context: Any, args: list[str] | None = None,
                 loop: LeanLoop | None = None) -> None:
        """`args`: the node's own --ros-args; `loop`: a single-process cell's shared loop."""
        node, p = make_node("plant", context, args, managed=True)
        node.owner = self
        self.node = node
        self.robot, self.config, self.scenario, self.mode, idle_rate, self.reset_state = \
            declare(p)
        self.idle_period = 1.0 / idle_rate
        # the command line's model values; configure takes params_dir's when it is set
        self.cli = (self.robot, self.config, self.scenario, self.reset_state)
        self.plant: Any = None
        self.active = False
        self.refused_inactive = 0
        self.sim: PlantSimulator | None = None
        self.reference: Any = None
        self.running = False
        self.armed = False
        self.run_id = ""
        self.clock_ns = 0
        self.run_start_ns = 0
        self.dt_ns = 1_000_000
        self.pub_js = node.create_publisher(JointState, "joint_states", STREAM_QOS)
        self.pub_clock = node.create_publisher(Clock, "clock", STREAM_QOS)
        node.create_subscription(JointTrajectory, "planned_path", self._on_path, LATCHED_QOS)
        node.create_service(ResetRun, "~/reset", self._on_reset)
        node.create_service(Trigger, "~/start", self._on_start)
        node.create_service(GetRunReport, "~/run_report", self._on_report)
        self.cmds: dict[int, np.ndarray] = {}
        self.report: dict[str, Any] = {}
        self.truth: tuple[np.ndarray, np.ndarray] | None = None  # of the finished run
        self.path_refused: list[str] = []  # later /planned_path messages (never applied)
        node.add_on_set_parameters_callback(self._on_set)
        self.rt_pending = False
        self.last_idle = 0.0
        self.loop = node_loop(node, loop)
        self.loop.add_hot(JointState, CMD_TOPIC, self._on_cmd, node=node, raw=True)
        self.loop.after_spin.append(self._idle_tick)
        self.health = Health("plant: simulation", STALL_TIMEOUT)
        self.health.extra["step"] = "plant integration per sample [us]"
        self._health_n = -1
        Diagnostics(node, self.health, self._refresh_health)

    # -- path and reset ---------------------------------------------------------------
    def _on_set(self, params: list[Any]) -> SetParametersResult:
        """The live parameters change between runs only (the coordinator sets them before
        ~/reset and checks its answer); during a run any change is refused."""
        if self.running:
            names = ", ".join(p.name for p in params)
            return SetParametersResult(successful=False, reason=f"a run is in progress: "
                                       f"{names} change between runs only (the coordinator "
                                       "sets them)")
        if any(p.name == "params_dir" for p in params) and self.plant is not None:
            return SetParametersResult(successful=False, reason="params_dir is read at "
                                       "configure: set it while /plant is unconfigured")
        return SetParametersResult(successful=True)

    def _on_path(self, msg: JointTrajectory) -> None:
        if self.reference is not None:  # the path is fixed for the life of the node
            why = path_refusal(self.node, msg, self.reference)
            self.path_refused.append(why)
            self.health.refused(why)
            self.node.get_logger().error(f"planned path refused: {why}")
            if self.running:
                self._abort(f"refused /planned_path: {why}")
            return
        try:
            self.reference = parse_planned_path(msg)
        except ConvertError as exc:
            self.node.get_logger().error(f"planned path refused: {exc}",
                                         throttle_duration_sec=1.0)
            return
        self.node.get_logger().info(f"planned path received: {self.reference.n_samples} "
                                    "samples")

    # -- lifecycle (ManagedNode) -------------------------------------------------------
    def configure(self) -> str | None:
        """The model and its simulator on the received path."""
        if self.reference is None:
            return "no /planned_path received yet"
        folder = str(self.node.get_parameter("params_dir").value)
        if folder:  # the plant's declare() on that folder's values (mode: the launcher's)
            try:
                robot, config, scenario, _, _, reset = declare(folder_parameters(
                    folder, "plant", {"mode": self.mode}))
            except (OSError, ValueError) as exc:
                return f"params_dir {folder}: {exc}"
            self.robot, self.config, self.scenario = robot, config, scenario
            self.reset_state = np.array(reset, dtype=float)
        else:
            self.robot, self.config, self.scenario, self.reset_state = self.cli
        try:
            self.plant = make_plant(self.config, self.robot)
        except ValueError as exc:
            return f"plant model: {exc}"
        ref, scen = self.reference, self.scenario
        dist = (Disturbance(scen.disturbance, ref.t, ref.q, ref.dq, scen.seed)
                if scen.disturbance.any_enabled else None)
        sensor = Sensor(scen.sensor, scen.seed, ref.n_samples) if scen.sensor.any_enabled \
            else None
        self.sim = PlantSimulator(self.plant, dist, sensor, ref.dt, scen.dense_points)
        self.dt_ns = seconds_ns(ref.dt)
        self.clock_ns = self.dt_ns  # the held time before the first run is 0 (idle /clock)
        self._reset()
        self.armed = False
        return None

    def activate(self) -> str | None:
        self.active = True
        return None

    def deactivate(self) -> str | None:
        if self.running:
            self._abort(f"deactivated at sample {self.sim.n}")
        self.active = self.armed = self.rt_pending = False
        return None

    def cleanup(self) -> str | None:
        self.active = self.running = self.armed = False
        self.sim = self.plant = None
        return None

    def _reset(self) -> None:
        ref, sim = self.reference, self.sim
        x0 = np.concatenate([ref.q[0], ref.dq[0]])
        x0 = np.where(np.isnan(self.reset_state), x0, self.reset_state)
        sim.reset(x0, int(self.node.get_parameter("iteration").value))
        self.run_id = str(self.node.get_parameter("run_id").value)
        self.running, self.armed = False, True
        self.run_start_ns = self.clock_ns

    def _on_reset(self, req: ResetRun.Request, res: ResetRun.Response) -> ResetRun.Response:
        if not self.active:
            res.success, res.message = False, self.node.refusal("~/reset")
            return res
        if self.running:
            self.node.get_logger().warn(f"reset during a run at sample {self.sim.n}: "
                                        "run aborted")
            self.report["aborted"] = f"reset at sample {self.sim.n}"
        self._reset()
        res.success = True
        res.run = RunStart(iteration=int(self.sim.iteration), run_id=self.run_id,
                           start_ns=int(self.run_start_ns), dt_ns=int(self.dt_ns))
        return res

    def _on_start(self, req: Trigger.Request, res: Trigger.Response) -> Trigger.Response:
        if not self.active or self.running or not self.armed:
            res.success = False
            res.message = (self.node.refusal("~/start") if not self.active else
                           "already running" if self.running else "reset first")
            return res
        self.running, self.armed = True, False
        self.health.arm()
        self.t_start = time.perf_counter()
        self.cmds = {}
        self.report = {"mode": self.mode, "run_id": self.run_id, "refused": 0, "stray": 0}
        self.truth = None
        res.success, res.message = True, f"{self.mode} run of {self.reference.n_samples} samples"
        if self.mode == "realtime":
            self.rt_pending = True  # the main loop runs it (this is a service callback)
        else:
            self._publish()
        return res

    def _on_report(self, req: GetRunReport.Request,
                   res: GetRunReport.Response) -> GetRunReport.Response:
        res.success = True
        res.report = run_report_msg(self.report, self.truth, self.path_refused,
                                    self.refused_inactive)
        return res

    # -- samples ----------------------------------------------------------------------
    def _stamp(self, n: int) -> int:
        return self.run_start_ns + n * self.dt_ns

    def _publish(self) -> None:
        sim = self.sim
        stamp = self._stamp(sim.n)
        self.clock_ns = stamp + self.dt_ns  # the next run starts one sample later
        q, dq = sim.measure()
        # first: the controller waits for it (CDR written in place: scara_common.cdr)
        self.pub_js.publish(joint_state_cdr(stamp, self.run_id, JOINTS, q, dq,
                                            sim.last_torque))
        self.pub_clock.publish(clock_cdr(stamp))
        if sim.n == self.reference.n_samples - 1:
            self.running = False
            self.report["wall_s"] = time.perf_counter() - self.t_start
            self.truth = sim.truth()

    def _publish_idle(self) -> None:
        """Between runs: /clock at the held time; unless armed, the held state (true q,
        dq, no torque) stamped with the current sim time."""
        self.last_idle = time.monotonic()
        self.pub_clock.publish(clock_cdr(max(self.clock_ns - self.dt_ns, 0)))
        if self.sim is None or self.armed:
            return
        js = JointState(name=list(JOINTS))
        js.header.stamp.sec, js.header.stamp.nanosec = split_ns(self.clock_ns)
        js.position = self.sim.state[:4].tolist()
        js.velocity = self.sim.state[4:].tolist()
        js.effort = [0.0] * 4
        self.pub_js.publish(js)

    def _command_index(self, stamp: int, frame: str, tau: np.ndarray) -> tuple[int, str]:
        """Sample index a command answers, or -1 and why it is refused."""
        n = (stamp - self.run_start_ns) // self.dt_ns
        if frame != self.run_id:
            return -1, f"a command of run '{frame}' (this run is '{self.run_id}')"
        if len(tau) != 4 or not all(np.isfinite(tau)):
            return -1, f"a command without 4 finite torques: {tau.tolist()!r}"
        if (stamp - self.run_start_ns) % self.dt_ns or not 0 <= n < self.sim.n + 1:
            return -1, f"a command stamped {stamp} ns, for no sample asked for so far"
        if n in self.cmds or (self.mode == "lockstep" and n != self.sim.n):
            return -1, f"a second command for sample {n}"
        return int(n), ""

    def _on_cmd(self, data: bytes) -> None:
        if not self.active:
            self.refused_inactive += 1
            self.node.get_logger().warn(f"refused /{CMD_TOPIC}: "
                                        + self.node.refusal("a command"),
                                        throttle_duration_sec=1.0)
            last = f"the last run is '{self.run_id}'" if self.run_id else "no run yet"
            self.health.refused(f"a command of run '{cdr_header(data)[1]}' while /plant is "
                                f"{self.node.state()} ({last})")
            return
        if not self.running:
            if self.report:
                self.report["stray"] = self.report.get("stray", 0) + 1
            frame = cdr_header(data)[1]
            if not self.report or frame != self.run_id:  # not a late one of the last run
                last = f"the last run is '{self.run_id}'" if self.report else "no run yet"
                self.health.refused(f"a command of run '{frame}' while no run is armed "
                                    f"({last})")
            return
        stamp, frame = cdr_header(data)
        tau = joint_state_arrays(data)[2]
        n, why = self._command_index(stamp, frame, tau)
        if n < 0:
            self.report["refused"] += 1
            self.health.refused(why)
            pubs = ", ".join(publisher_names(self.node, CMD_TOPIC)) or "none"
            self._abort(f"refused {why} at sample {self.sim.n}; publishers of "
                        f"/{CMD_TOPIC}: {pubs}")
            return
        self.cmds[n] = tau
        if self.mode == "realtime":
            return
        t0 = time.perf_counter()
        try:
            self.sim.step(tau)
        except ValueError as exc:
            self._abort(f"plant step failed at sample {self.sim.n}: {exc}")
            self.health.fault(self.report["aborted"])
            return
        self.health.steps_us.append((time.perf_counter() - t0) * 1e6)
        self._publish()

    def _abort(self, reason: str) -> None:
        self.node.get_logger().error(f"run aborted: {reason}")  # once per run
        self.running = False
        self.report["aborted"] = reason

    def run_realtime(self) -> None:
        """Free-running run: tick n+1 integrates [t_n, t_n+1] with command n if it arrived
        before the tick, else with the last command received (a late step)."""
        self.rt_pending = False
        sim, period = self.sim, self.dt_ns / 1e9
        late, lateness, aborted = 0, [], ""
        last = np.zeros(4)
        t0 = time.monotonic()
        self._publish()
        while self.running and self.node.context.ok():
            n = sim.n
            deadline = t0 + (n + 1) * period
            while (now := time.monotonic()) < deadline and self.running:
                self.loop.spin_once(timeout_ns=max(int((deadline - now) * 1e9), 0))
            if not self.running:  # reset or refused command during the run
                break
            lateness.append(now - deadline)
            if n in self.cmds:
                last = self.cmds[n]
            else:
                late += 1
            t1 = time.perf_counter()
            try:
                sim.step(last)
            except ValueError as exc:
                aborted = f"plant step failed at sample {sim.n} after {late} late steps: {exc}"
                self.health.fault(aborted)
                self.running = False
                break
            self.health.steps_us.append((time.perf_counter() - t1) * 1e6)
            self._publish()
        us = np.array(lateness) * 1e6 if lateness else np.zeros(1)
        self.report.update({"wall_s": time.perf_counter() - self.t_start,
                            "steps": len(lateness), "late_steps": late,
                            "tick_lateness_us": {"p50": float(np.percentile(us, 50)),
                                                 "p99": float(np.percentile(us, 99)),
                                                 "max": float(us.max())}})
        if aborted:
            self._abort(aborted)
        self.node.get_logger().info(f"realtime run: {late} of {len(lateness)} steps late")

    def _refresh_health(self) -> None:
        """/diagnostics, once a second: the plant's state; a run's progress (sim.n)."""
        h, sim = self.health, self.sim
        # a run's phase, else the lifecycle state (configure builds the simulator)
        h.state = ("running" if self.running else "armed" if self.armed else
                   "active" if self.active else "inactive" if sim is not None else
                   "unconfigured")
        h.iteration = sim.iteration if sim is not None else h.iteration  # the last one kept
        h.late_steps = int(self.report.get("late_steps", 0))
        h.extra["mode"] = self.mode
        if not self.running:
            h.disarm()
        elif sim.n != self._health_n:
            self._health_n = sim.n
            h.sample()

    def _idle_tick(self) -> None:
        """After every wake-up of the loop: the held state, when due between runs."""
        if not self.running and time.monotonic() - self.last_idle >= self.idle_period:
            self._publish_idle()

    def spin(self) -> None:
        while self.node.context.ok():
            if self.rt_pending:
                self.run_realtime()
            self.loop.spin_once(timeout_ns=None if self.running or self.armed else
                                int(min(self.idle_period, 0.05) * 1e9))


def main(args: list[str] | None = None) -> int:
    return run_node("plant", args, PlantNode, lambda plant: plant.spin())
