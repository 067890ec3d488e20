"""Iteration coordinator: runs N iterations of the cell, records them, writes summary.json.

Before the first run and at every reset it checks the graph: exactly one plant, trajectory
and controller (and no other coordinator) on the domain, and one publisher, the right node,
on each stream topic. Per iteration k: give the run a fresh id (plant and controller
`run_id`), set the plant's `iteration`, reset controller, trajectory and plant, start the
run, collect its samples (lockstep; `recording.RunRecord` refuses anything that is not the
run's own), have the controller learn, compute the errors from the recorded /joint_states
(e = q_d - q, as the batch engine), publish them on /iteration_errors, write the iteration's
rosbag2 MCAP bag (with /robot_markers: the viewer's markers, rebuilt from the recorded
/joint_states by the viewer's builder, `bag_markers`) and then summary.json and errors.csv (both atomically, `complete: false`
until the last iteration), print one progress line. (Over 350 lines: the graph checks, the
iteration protocol and the results share one lifecycle and its state; the ROS-free parts
live in recording, bag and metrics.)

Managed nodes (scara_common.ros_lifecycle): the coordinator is one itself (configure: the
experiment's setup, its stability check and path; active while it runs an experiment), and
it drives the plant's and the controller's transitions through their lifecycle services:
before the first iteration it brings both to active (configure builds their model and law
on the cell's path, activate arms them), after the last back to unconfigured (deactivate,
cleanup: released).
With `external_controller` (the launcher's --controller external) no project controller
node is expected: any one node publishing /joint_torque_cmd answers the plant under the
protocol of docs/protocol.md; the coordinator then calls none of the controller's services
and sets none of its parameters (it learns at its run's last sample, by itself), and drives only the plant's transitions.

Exit codes: 0 done; 1 the cell failed (the reason in summary.json's `failed`); 2 a
parameter error; 128 + signal number when stopped by SIGINT / SIGTERM (`interrupted`).
"""

from __future__ import annotations

import dataclasses
import errno
import json
import os
import secrets
import signal
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
from nav_msgs.msg import Path as PathMsg
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.msg import ParameterType, ParameterValue
from rcl_interfaces.srv import GetParameters, SetParameters
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from scara_interfaces.msg import IterationErrors
from scara_interfaces.srv import GetRunReport, GetTiming, ResetRun
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory

from scara_common.cdr import cdr_header, cdr_time, joint_state_arrays
from scara_common.diagnostics import Diagnostics
from scara_common.health import Health
from scara_common.ros_io import (EVENT_QOS, LATCHED_QOS, MARKER_QOS, STREAM_QOS, LeanLoop,
                                 check_interrupted, node_loop, publisher_names, run_node)
from scara_common.ros_lifecycle import LifecycleClient
from scara_common.reports import errors_msg, report_dict, timing_dict
from scara_common.ros_params import make_node
from scara_common.stamps import stamp_ns
from scara_cell.bag import BagWriter, QosInfo
from scara_cell.bag import prepare as prepare_types
from scara_cell.bag_markers import MARKERS_TOPIC, bag_markers
from scara_cell.coordinator_params import declare
from scara_control.config import load_experiment
from scara_control.engine import format_table, scenario_dict
from scara_control.metrics import (error_rows, iteration_errors, tracking_errors,
                                   true_errors, write_errors, write_summary)
from scara_control.engine import stability_report
from scara_control.nominal import mismatch_line
from scara_cell.recording import ForeignMessageError, RunRecord
from scara_sim.marker_msgs import marker_array_cdr, path_poses, path_spec, run_markers
from scara_traj.ros_convert import reference_from_msg

# topic -> (type, type name, the node that alone may publish it)
STREAMS = {"/clock": (Clock, "rosgraph_msgs/msg/Clock", "plant"),
           "/joint_states": (JointState, "sensor_msgs/msg/JointState", "plant"),
           "/reference": (JointTrajectory, "trajectory_msgs/msg/JointTrajectory", "trajectory"),
           "/joint_torque_cmd": (JointState, "sensor_msgs/msg/JointState", "controller")}
LATCHED = {"/planned_path": (JointTrajectory, "trajectory_msgs/msg/JointTrajectory"),
           "/planned_path_cartesian": (PathMsg, "nav_msgs/msg/Path")}
ERRORS_TOPIC = ("/iteration_errors", "scara_interfaces/msg/IterationErrors")
# the services answering typed messages (scara_interfaces); the others are std_srvs/Trigger
TYPED = {"plant_reset": ResetRun, "plant_report": GetRunReport, "ctrl_timing": GetTiming}
NODES = ("plant", "trajectory", "controller")
OPTIONAL = ("viewer",)  # at most one; the bags get /robot_markers with or without it
BATCH_PERIOD = 0.02  # [s] the recorder's wake-up period during a run
UNKNOWN = "_NODE_NAME_UNKNOWN_"  # rmw's name of a publisher whose node is not known yet
EXTERNAL = "external"  # summary.json's controller name with external_controller
DECLARED = "law"  # an external controller's optional self-description (docs/protocol.md)


def _qos_info(q: Any) -> QosInfo:
    return QosInfo(history="keep_last", depth=q.depth, reliability=q.reliability.name.lower(),
                   durability=q.durability.name.lower())


class CellError(RuntimeError):
    """The cell did not answer in time, refused a request, or is not alone on the domain."""


def _header_of(topic: str, data: bytes) -> tuple[int, str]:
    """(stamp ns, frame_id) of a stream message, read from its CDR bytes."""
    if topic == "/clock":
        return cdr_time(data), ""
    return cdr_header(data)


class Coordinator:
    def __init__(self, context: Any, args: list[str] | None = None,
                 loop: LeanLoop | None = None) -> None:
        """`args`: the node's own --ros-args; `loop`: a single-process cell's shared loop
        (then the coordinator's waits serve the whole cell, and it never sleeps)."""
        node, p = make_node("coordinator", context, args, managed=True)
        node.owner = self
        self.node = node
        self.cfg = cfg = declare(p)
        self.iterations = cfg.iterations
        self.out = Path(cfg.out_dir) if cfg.out_dir else Path.cwd() / "runs" / time.strftime(
            f"ros_%Y%m%d_%H%M%S_{os.getpid()}")
        self.params_dir = Path(cfg.params_dir)
        self.startup_timeout = cfg.startup_timeout
        self.service_timeout = cfg.service_timeout
        self.run_timeout = cfg.run_timeout
        self.record = cfg.record
        self.mode = cfg.mode
        self.external = cfg.external_controller
        self.external_info: dict[str, Any] = {}
        self.required = ("plant", "trajectory") if self.external else NODES
        self._setup_error: Exception | None = None
        self._paths: dict[str, tuple[Any, Any]] = {}  # _load's path of the last params
        node.trigger_configure()  # the experiment's setup (configure)
        if self._setup_error is not None:
            raise self._setup_error  # a parameter error: exit 2
        if node.transition_error is not None:  # a bug in configure: its traceback, exit 1
            raise node.transition_error
        self.shared = loop is not None
        self.loop = node_loop(node, loop, batch_period=BATCH_PERIOD)
        self.run: RunRecord | None = None
        self.stream_subs = [
            self.loop.add_hot(typ, topic[1:], lambda b, t=topic: self._on_stream(t, b),
                              raw=True, node=node, observer=True)
            for topic, (typ, _, _) in STREAMS.items()]
        self.latched: dict[str, bytes] = {}
        self.path_refused: list[str] = []  # later messages on the latched path topics
        for topic, (typ, _) in LATCHED.items():
            node.create_subscription(typ, topic[1:], lambda b, t=topic: self._on_latched(
                t, b), LATCHED_QOS, raw=True)
        self.live: list[dict[str, Any]] = []  # the live parameters set per iteration
        self.pub_err = node.create_publisher(IterationErrors, ERRORS_TOPIC[0][1:], EVENT_QOS)
        srv = {"plant_reset": "plant/reset", "plant_start": "plant/start",
               "traj_reset": "trajectory/reset", "ctrl_reset": "controller/reset_iteration",
               "ctrl_learn": "controller/learn", "plant_report": "plant/run_report",
               "ctrl_timing": "controller/timing"}
        if self.external:
            srv = {k: v for k, v in srv.items() if not k.startswith("ctrl_")}
        self.clients = {k: node.create_client(TYPED.get(k, Trigger), v) for k, v in srv.items()}
        self.set_params = {n: node.create_client(SetParameters, f"{n}/set_parameters")
                           for n in self.required if n != "trajectory"}
        self.lifecycle = {n: LifecycleClient(node, n, lambda c, r, w: self._wait_future(
            c.call_async(r), w)) for n in self.required if n != "trajectory"}
        self.errors: list[Any] = []
        self.first: Any = None
        self.last: Any = None
        self.timing: list[dict[str, Any]] = []
        self.k = 0
        self.t_up = time.monotonic()
        self.session = cfg.session or secrets.token_hex(4)
        self.server: Any = None  # the experiment action (serve:=true)
        self.goals = 0
        self.reference: Any = None
        self._reports: tuple[dict[str, Any], dict[str, Any]] = ({}, {})
        self._path_markers: tuple[bytes, np.ndarray, bytes] | None = None
        self.health = Health("coordinator: experiment", self.run_timeout)
        self.health.extra["step"] = "one iteration, wall time [us]"
        self.health.state = "waiting for the cell"
        self._health_seen = -1
        # 1 Hz, and once after every iteration and on failure (a short run may end first)
        self.diagnostics = Diagnostics(node, self.health, self._refresh_health)

    # -- lifecycle (ManagedNode) ---------------------------------------------------------
    def configure(self) -> str | None:
        """The experiment of the run's params: its stability check (UnstableLoopError: exit
        2, as the engine's), its path and the dense path between the samples."""
        try:
            self._load(self._cell_folder())
            self.cell_law = self.experiment.controller.name
            self.loaded: Path | None = None  # a goal's params folder loaded (None: the cell's)
        except (TypeError, ValueError) as exc:
            self._setup_error = exc
            return str(exc)
        return None

    def _cell_folder(self) -> Path | None:
        return None if str(self.params_dir) in ("", ".") else self.params_dir

    def _load(self, folder: Path | None) -> None:
        """The experiment, stability check, path and dense path of params folder `folder`
        (the cell's, or a goal's with overrides)."""
        from scara_common.config import to_dict

        self.experiment = exp = load_experiment(None, self.iterations, params_dir=folder)
        # the path and its dense grid: built once per path, robot and grid (a goal's
        # params have the cell's path: ~0.3 s saved per goal)
        key = json.dumps([to_dict(exp.path), to_dict(exp.robot), exp.scenario.dense_points],
                         sort_keys=True)
        ref, dense = self._paths.get(key, (None, None))
        if self.external:  # the law is not known here: no stability check of it
            from scara_control.engine import build_setup
            setup, self.stability = build_setup(exp, ref, dense_q_d=dense), None
        else:
            setup, self.stability, warning = stability_report(exp, reference=ref,
                                                              dense_q_d=dense)
            if warning:
                print(f"[coordinator] warning: {warning}", file=sys.stderr, flush=True)
        self.expected_q = setup.reference.q  # the path of the run's params
        # the path between the samples, for the continuous error (the engine's grid)
        self.dense_points = setup.simulator.dense_points
        self.dense_q_d = setup.dense_q_d
        self._paths = {key: (setup.reference, setup.dense_q_d)}
        self.kin, self.marker_config = bag_markers(folder)

    def bring_cell(self, goal: str, end: float) -> None:
        """Plant and controller (an external controller: the plant only) to `goal` through
        their lifecycle services; a refused
        configure (no path yet) is retried until `end` (monotonic)."""
        for name, client in self.lifecycle.items():
            while True:
                why = client.bring_to(goal)
                if not why:
                    break
                if time.monotonic() > end:
                    raise CellError(f"the cell's /{name} did not become {goal}: {why}")
                self.loop.spin_once(timeout_ns=50_000_000)

    def release_cell(self) -> None:
        """Plant and controller back to unconfigured (deactivate, cleanup)."""
        self.bring_cell("unconfigured", time.monotonic() + self.service_timeout)

    # -- plumbing -----------------------------------------------------------------------
    def _on_latched(self, topic: str, data: bytes) -> None:
        """The first message of each path topic is the cell's path; any later one (a copy
        or another path, from any publisher) is refused and stops the run."""
        if topic not in self.latched:
            self.latched[topic] = data
            return
        what = "a copy of the path" if data == self.latched[topic] else "a different path"
        pubs = ", ".join(publisher_names(self.node, topic[1:])) or "none left"
        self.path_refused.append(f"a second {topic} ({what}; publishers: {pubs})")
        self.health.refused(self.path_refused[-1])

    def _refresh_health(self) -> None:
        """/diagnostics, once a second: the iteration and the run's progress."""
        h, run = self.health, self.run
        h.iteration = self.k
        if run is None:
            h.disarm()
            return
        h.state = "running"
        seen = sum(len(m) for m in run.messages.values())
        if h.armed_since is None:
            h.arm()
        elif seen != self._health_seen:
            h.sample()
        self._health_seen = seen

    def _check_path(self, k: int) -> None:
        if self.path_refused:
            raise CellError(f"iteration {k}: refused {self.path_refused[0]}: the path is "
                            f"fixed during an experiment ({len(self.path_refused)} "
                            "message(s) refused)")

    def _on_stream(self, topic: str, data: bytes) -> None:
        if self.run is None:
            return  # between runs: held-state samples, late duplicates
        stamp, frame = _header_of(topic, data)
        self.run.add(topic, stamp, frame, data)

    def _fq(self, name: str) -> str:
        ns = self.node.get_namespace().rstrip("/")
        return f"{ns}/{name}"

    def _domain(self) -> int:
        return int(self.node.context.get_domain_id())

    def _missing_nodes(self) -> list[str]:
        names = {self._fq(n) for n in self._node_list()}
        return [n for n in self.required if self._fq(n) not in names]

    def _node_list(self) -> list[str]:
        return [n for n, ns in self.node.get_node_names_and_namespaces()
                if ns.rstrip("/") == self.node.get_namespace().rstrip("/")]

    def check_graph(self) -> None:
        """CellError naming every duplicate node and foreign publisher on the domain.

        A publisher whose node is not known yet (graph information lags endpoint
        discovery) is waited for, up to a second; then it counts by number alone."""
        end = time.monotonic() + 1.0
        while time.monotonic() < end and any(
                UNKNOWN in p for t in STREAMS for p in publisher_names(self.node, t[1:])):
            self.loop.spin_once(timeout_ns=20_000_000)
        names = self._node_list()
        problems = [f"{names.count(n)} nodes {self._fq(n)}"
                    for n in (*NODES, *OPTIONAL, "coordinator") if names.count(n) > 1]
        owners = {**{t: o for t, (_, _, o) in STREAMS.items()},
                  **{t: "trajectory" for t in LATCHED}}
        for topic, owner in owners.items():
            pubs = publisher_names(self.node, topic[1:])
            if self.external and owner == "controller":  # any one node
                if len(pubs) > 1:
                    problems.append(f"{topic} published by {', '.join(pubs)} (an external "
                                    "controller must be the one publisher)")
                continue
            if any(p != self._fq(owner) and UNKNOWN not in p for p in pubs) or len(pubs) > 1:
                problems.append(f"{topic} published by {', '.join(pubs)}")
        pubs = publisher_names(self.node, MARKERS_TOPIC[0][1:])  # the viewer's
        if any(p != self._fq("viewer") and UNKNOWN not in p for p in pubs):
            problems.append(f"{MARKERS_TOPIC[0]} published by {', '.join(pubs)}")
        if problems:
            raise CellError(f"ROS_DOMAIN_ID={self._domain()} is not this cell's alone: "
                            f"{'; '.join(problems)}. Stop the other cell or publisher "
                            "(scripts/stop_cell.sh), or use another ROS_DOMAIN_ID")

    def _wait_future(self, fut: Any, what: str) -> Any:
        end = time.monotonic() + self.service_timeout
        batch, self.loop.batch_period = self.loop.batch_period, 0.0
        try:
            while not fut.done() and time.monotonic() < end:
                # short waits: a stop signal is handled between them, never after the
                # timeout (a shared loop also serves the other nodes meanwhile)
                self.loop.spin_once(timeout_ns=50_000_000)
                check_interrupted()
                self._check_cancel()
        finally:
            self.loop.batch_period = batch
        if not fut.done():
            missing = self._missing_nodes()
            raise CellError(f"{what}: no answer in {self.service_timeout:g} s"
                            + (f" (node gone: {', '.join(missing)})" if missing else ""))
        return fut.result()

    def _call(self, key: str) -> Any:
        """The answer of the service `key` (CellError when it refuses)."""
        client = self.clients[key]
        res = self._wait_future(client.call_async(client.srv_type.Request()),
                                client.srv_name)
        if not res.success:
            raise CellError(f"{client.srv_name} refused: {res.message}")
        return res

    def _trigger(self, key: str) -> str:
        return self._call(key).message

    def _plant_report(self, k: int) -> dict[str, Any]:
        """The plant's ~/run_report as the dict summary.json keeps (reports.py)."""
        try:
            return report_dict(self._call("plant_report").report)
        except ValueError as exc:  # true states that do not fit their shape
            raise CellError(f"iteration {k}: the plant's report is malformed ({exc})") from exc

    def _set(self, node: str, **values: Any) -> None:
        params = []
        for name, v in values.items():
            pv = (ParameterValue(type=ParameterType.PARAMETER_INTEGER, integer_value=v)
                  if isinstance(v, int) else
                  ParameterValue(type=ParameterType.PARAMETER_STRING, string_value=v))
            params.append(ParameterMsg(name=name, value=pv))
        client = self.set_params[node]
        res = self._wait_future(client.call_async(SetParameters.Request(parameters=params)),
                                client.srv_name)
        for name, r in zip(values, res.results):
            if not r.successful:
                raise CellError(f"{node} refused {name} = {values[name]!r}: {r.reason}")

    def wait_for_cell(self) -> None:
        end = time.monotonic() + self.startup_timeout
        clients = list(self.clients.values()) + list(self.set_params.values()) + [
            c for lc in self.lifecycle.values() for c in lc.clients()]
        while time.monotonic() < end:
            ready = all(c.service_is_ready() for c in clients) and len(self.latched) == 2
            matched = all(sub.get_publisher_count() > 0 for sub in self.stream_subs)
            if ready and matched:
                break
            self.loop.spin_once(timeout_ns=20_000_000)
        else:
            if self.external and self.stream_subs[3].get_publisher_count() == 0:
                raise CellError(f"no external controller after {self.startup_timeout:g} s: "
                                "nothing publishes /joint_torque_cmd (start your node, "
                                "docs/protocol.md)")
            raise CellError(f"cell not up after {self.startup_timeout:g} s (missing nodes: "
                            f"{', '.join(self._missing_nodes()) or 'none'}; planned path "
                            f"{'received' if self.latched else 'not received'})")
        self.check_graph()
        self.reference = reference_from_msg(
            deserialize_message(self.latched["/planned_path"], JointTrajectory))
        q = self.reference.q
        if q.shape != self.expected_q.shape or not np.array_equal(q, self.expected_q):
            diff = (f"max |q difference| {np.max(np.abs(q - self.expected_q)):.3g} rad"
                    if q.shape == self.expected_q.shape else f"{len(q)} samples, not "
                    f"{len(self.expected_q)}")
            raise CellError(f"the /planned_path received is not the path of the run's "
                            f"params ({diff}; publishers: "
                            f"{', '.join(publisher_names(self.node, 'planned_path'))})")
        if self.record:  # the bags' type definitions: at start-up, not in the first pause
            prepare_types([t for _, t in LATCHED.values()] + [t for _, t, _ in STREAMS.values()]
                          + [ERRORS_TOPIC[1], MARKERS_TOPIC[1]])
        # plant and controller: configured on the path (once they have it too), armed
        self.bring_cell("active", end)
        # first calls carry the services' discovery delay: make them here, not in a run
        self._warm_up(end)

    def _warm_up(self, end: float) -> None:
        """The calls of a run, once before the first (what a fresh cell's first run meets)."""
        self._set("plant", iteration=1)
        if self.external:
            self._declared()
        for key in ("ctrl_reset", "traj_reset", "plant_reset", "plant_report", "ctrl_timing"):
            if key not in self.clients:
                continue
            while True:
                try:
                    self._call(key)
                    break
                except CellError:
                    if time.monotonic() > end:
                        raise
                    self.loop.spin_once(timeout_ns=50_000_000)

    def _declared(self) -> None:
        """The external controller's node name, and its `law` parameter when it declares
        one (optional: a node without it, or without parameter services, is run as well)."""
        pubs = publisher_names(self.node, "joint_torque_cmd")
        self.external_info = {"node": pubs[0] if pubs else ""}
        if not pubs or UNKNOWN in pubs[0]:
            return
        client = self.node.create_client(GetParameters, f"{pubs[0]}/get_parameters")
        try:
            end = time.monotonic() + min(self.service_timeout, 2.0)
            while not client.service_is_ready() and time.monotonic() < end:
                self.loop.spin_once(timeout_ns=20_000_000)
            if not client.service_is_ready():
                return
            fut = client.call_async(GetParameters.Request(names=[DECLARED]))
            while not fut.done() and time.monotonic() < end + 1.0:
                self.loop.spin_once(timeout_ns=20_000_000)
            values = fut.result().values if fut.done() else []
            if values and values[0].type == ParameterType.PARAMETER_STRING:
                self.external_info[DECLARED] = values[0].string_value
        finally:
            self.node.destroy_client(client)

    # -- one iteration ------------------------------------------------------------------
    def run_iteration(self, k: int) -> Any:
        n_s = self.reference.n_samples
        self._check_path(k)
        self.check_graph()
        run_id = f"{self.session}-{k}"
        self._set("plant", iteration=k, run_id=run_id)
        if not self.external:
            self._set("controller", run_id=run_id)
            armed = self._trigger("ctrl_reset")
        self._trigger("traj_reset")
        reset = self._call("plant_reset").run
        # the values the nodes took are the coordinator's: nothing set them meanwhile
        got = {"plant": {"iteration": reset.iteration, "run_id": reset.run_id}}
        want: dict[str, Any] = {"plant": {"iteration": k, "run_id": run_id}}
        if not self.external:
            got["controller"] = {"run_id": run_id if f"run '{run_id}'" in armed else armed}
            want["controller"] = {"run_id": run_id}
        if got != want:
            raise CellError(f"iteration {k}: the nodes took {got}, not the coordinator's "
                            f"{want}: a live parameter was changed from outside "
                            "(ros2 param set?)")
        self.live.append({"iteration": k, **want})
        run = RunRecord(run_id, int(reset.start_ns), int(reset.dt_ns), n_s)
        self.run = run
        last, checked = time.monotonic(), 0.0
        seen = 0
        try:
            self._trigger("plant_start")  # its wait already takes the run's first messages
            while not run.complete():
                # batched wake-ups during the run, every message near its end (no idle tail);
                # a shared loop batches by itself (LeanLoop observers) and must not sleep
                left = n_s - len(run.messages["/joint_states"])
                if not self.shared:
                    self.loop.batch_period = (BATCH_PERIOD if left * self.reference.dt >
                                              2 * BATCH_PERIOD else 0.0)
                self.loop.spin_once(timeout_ns=50_000_000)
                self._check_path(k)
                self._check_cancel()
                now = time.monotonic()
                total = sum(len(m) for m in run.messages.values())
                if total > seen:
                    last, seen = now, total
                elif now - last > 0.5 and now - checked > 0.5:
                    checked = now  # quiet: did the plant or the controller stop the run?
                    self._check_stopped(k)
                if now - last > self.run_timeout:
                    missing = self._missing_nodes()
                    hint = ""
                    if self.external and not run.messages["/joint_torque_cmd"]:
                        pubs = publisher_names(self.node, "joint_torque_cmd")
                        hint = ("; the external controller (" + (", ".join(pubs) or "gone")
                                + ") answered no sample (docs/protocol.md)")
                    raise CellError(
                        f"iteration {k}: run stalled for {self.run_timeout:g} s "
                        f"({run.counts()})" + (f"; node gone: {', '.join(missing)}"
                                               if missing else "") + hint)
        except ForeignMessageError as exc:
            self.health.refused(str(exc))
            pubs = {t: publisher_names(self.node, t[1:]) for t in STREAMS}
            raise CellError(f"iteration {k}: refused {exc}; publishers: " + "; ".join(
                f"{t} {', '.join(p) or 'none'}" for t, p in pubs.items())) from exc
        finally:
            self.run = None
        self._check_stopped(k)  # the reports of the finished run, kept for its timing
        self._check_path(k)
        if not self.external:
            self._trigger("ctrl_learn")
        truth = self._reports[0].pop("truth", None)
        self.timing.append({"plant": self._reports[0], "controller": {} if self.external
                            else timing_dict(self._call("ctrl_timing").timing)})
        states = [joint_state_arrays(b) for _, b in run.messages["/joint_states"]]
        q = np.array([m[0] for m in states])
        dq = np.array([m[1] for m in states])
        e, de = tracking_errors(self.reference.q, self.reference.dq, q, dq)
        e_true, e_cont = self._true_errors(k, truth)
        errs = iteration_errors(k, e, de, e_true, e_cont, self.dense_points)
        msg = errors_msg(errs, run_id, run.messages["/joint_states"][-1][0])
        self.pub_err.publish(msg)
        if self.record:
            self._write_bag(k, run, serialize_message(msg), q)
        return errs, (e, de, e_true, e_cont)

    def _true_errors(self, k: int, truth: Any) -> tuple[np.ndarray, np.ndarray]:
        """The true motion's errors at the samples and on the dense grid, from the plant's
        report of the finished run (metrics.py)."""
        try:
            x, x_dense = truth
            return true_errors(self.reference.q, self.dense_q_d, x, x_dense)
        except (TypeError, ValueError) as exc:
            raise CellError(f"iteration {k}: the plant's report has no usable true states "
                            f"({exc})") from exc

    def _check_stopped(self, k: int) -> None:
        plant = self._plant_report(k)
        ctrl = {} if self.external else timing_dict(self._call("ctrl_timing").timing)
        for who, rep in (("plant", plant), ("controller", ctrl)):
            if rep.get("path_refused"):
                raise CellError(f"iteration {k}: the {who} refused "
                                f"{rep['path_refused'][0]}: the path is fixed during an "
                                "experiment")
        if plant.get("aborted"):
            raise CellError(f"iteration {k}: the plant aborted the run: {plant['aborted']}")
        if ctrl.get("diverged"):
            raise CellError(f"iteration {k}: the controller stopped the run: "
                            f"{ctrl['diverged']}")
        self._reports = (plant, ctrl)

    def _write_bag(self, k: int, run: RunRecord, err_cdr: bytes, q: np.ndarray) -> None:
        m = run.messages
        first, last_ns = m["/joint_states"][0][0], m["/joint_states"][-1][0]
        items: list[tuple[int, int, str, bytes]] = []
        for i, topic in enumerate(LATCHED):
            items.append((first, i, topic, self.latched[topic]))
        for order, topic in enumerate(("/clock", "/joint_states", "/reference",
                                       "/joint_torque_cmd"), start=2):
            items += [(ts, order, topic, b) for ts, b in m[topic]]
        items.append((last_ns, 6, ERRORS_TOPIC[0], err_cdr))
        # the viewer's markers of this run: the planned path once, then every k-th sample
        planned, path_cdr = self._planned_markers()
        items.append((first, 7, MARKERS_TOPIC[0], path_cdr))
        items += [(ts, 7, MARKERS_TOPIC[0], cdr) for ts, cdr in run_markers(
            self.kin, self.marker_config, run.run_id, run.start_ns, run.dt_ns, q, planned,
            cdr=True)]
        items.sort(key=lambda x: (x[0], x[1]))
        with BagWriter(self.out / "bags" / f"iteration_{k:02d}",
                       {"iteration": str(k), "run_id": run.run_id}) as bag:  # replay.py checks
            for topic, (_, typ) in LATCHED.items():
                bag.add_topic(topic, typ, _qos_info(LATCHED_QOS))
            for topic, (_, typ, _) in STREAMS.items():
                bag.add_topic(topic, typ, _qos_info(STREAM_QOS))
            bag.add_topic(ERRORS_TOPIC[0], ERRORS_TOPIC[1], _qos_info(EVENT_QOS))
            bag.add_topic(MARKERS_TOPIC[0], MARKERS_TOPIC[1], _qos_info(MARKER_QOS))
            for ts, _, topic, data in items:
                bag.write(topic, ts, data)

    def _planned_markers(self) -> tuple[np.ndarray, bytes]:
        """The planned path's poses and its marker (CDR), built once per latched path."""
        raw = self.latched["/planned_path_cartesian"]
        if self._path_markers is None or self._path_markers[0] is not raw:
            cart = deserialize_message(raw, PathMsg)
            planned = path_poses(cart)
            stamp = stamp_ns(cart.header.stamp)
            self._path_markers = (raw, planned,
                                  marker_array_cdr([path_spec(planned[:, :3])], stamp))
        return self._path_markers[1], self._path_markers[2]

    # -- results ------------------------------------------------------------------------
    def write_results(self, status: str, reason: str = "") -> None:
        """summary.json and errors.csv of the iterations done so far (atomic writes)."""
        wall = time.monotonic() - self.t_up
        done = len(self.errors)
        sim = done * (self.reference.n_samples - 1) * self.reference.dt if done else 0.0
        extra: dict[str, Any] = {
            "complete": status == "complete", "status": status,
            "iterations_planned": self.iterations, "mode": self.mode,
            "wall_seconds": wall, "sim_seconds": sim,
            "sim_to_wall": sim / wall if wall > 0 and done else None,
            "seconds_per_iteration": wall / done if done else None, "timing": self.timing,
            "learning_events": [e for t in self.timing
                                for e in t["controller"].get("learning_events", [])],
            "stability": None if self.stability is None else self.stability.as_dict(),
            "session": self.session, "live_parameters": self.live}
        if self.external:  # stability None: the law is not known here
            extra["external_controller"] = self.external_info
        if status in ("interrupted", "failed", "rejected"):
            extra[status] = reason
        if self.server is not None:  # a goal: its content, what it applied, and the goals
            extra.update(self.goal_info)  # refused while it ran (rclpy names no sender)
            extra["goals_refused_meanwhile"] = self.server.log[self._log_from:]
        name = EXTERNAL if self.external else self.experiment.controller.name
        write_summary(self.out, name, "ros", self.reference.dt,
                      self.reference.n_samples, scenario_dict(self.experiment), self.errors,
                      extra)
        if self.first is not None:
            chosen = [self.first] if self.first is self.last else [self.first, self.last]
            write_errors(self.out, self.reference.t, [error_rows(*c, self.dense_points)
                                                      for c in chosen])

    def run_all(self) -> int:
        self.out.mkdir(parents=True, exist_ok=True)
        t_start = time.monotonic()
        self.node.trigger_activate()
        self.wait_for_cell()
        self.t_up = time.monotonic()
        print(f"[coordinator] cell up in {self.t_up - t_start:.2f} s on ROS_DOMAIN_ID="
              f"{self._domain()}; {self.iterations} iterations of "
              f"{self.reference.n_samples} samples -> {self.out}", flush=True)
        self._iterate()
        try:
            self.release_cell()
        except CellError as exc:  # the results are complete: said, not failed
            print(f"[coordinator] warning: {exc}", file=sys.stderr, flush=True)
        self.node.trigger_deactivate()
        return 0

    def _iterate(self) -> None:
        """The experiment's iterations, with summary.json after each, and its table."""
        print(f"[coordinator] {mismatch_line(self.experiment)}", flush=True)
        self.write_results("running")
        for k in range(1, self.iterations + 1):
            self.k = k
            t0 = time.monotonic()
            errs, arrays = self.run_iteration(k)
            self.errors.append(errs)
            self.first = self.first or (k, *arrays)
            self.last = (k, *arrays)
            self.write_results("complete" if k == self.iterations else "running")
            self.health.steps([(time.monotonic() - t0) * 1e6])
            self.health.state = "done" if k == self.iterations else "between iterations"
            self.diagnostics.publish()
            print(f"iteration {k:2d}/{self.iterations}  E_max [deg] "
                  + " ".join(f"{v:9.3e}" for v in errs.e_max_deg) + "  E_rms [deg] "
                  + " ".join(f"{v:9.3e}" for v in errs.e_rms_deg)
                  + "  continuous E_max [deg] "
                  + " ".join(f"{v:9.3e}" for v in errs.e_cont_max_deg or ())
                  + f"  wall {time.monotonic() - t0:.3f} s" + self._timing_note(), flush=True)
            if self.server is not None and self.server.goal is not None:
                self.server.feedback(errs, time.monotonic() - t0)
        wall = time.monotonic() - self.t_up
        sim = self.iterations * (self.reference.n_samples - 1) * self.reference.dt
        print(format_table(self.errors))
        print(f"sim/wall {sim / wall:.2f} over {self.iterations} iterations; "
              f"run folder: {self.out}", flush=True)

    # -- a cell that serves goals (serve:=true) -------------------------------------------
    def serve(self) -> int:
        """Bring the cell up once, then run goals of ~/run_experiment until stopped."""
        from scara_cell.experiment_server import ExperimentServer

        t_start = time.monotonic()
        self.wait_for_cell()
        self.bring_cell("inactive", time.monotonic() + self.service_timeout)  # ready
        self.server = ExperimentServer(self)
        self.node.trigger_activate()
        self.t_served = t_start
        print(f"[coordinator] serving {self.node.get_namespace().rstrip('/')}/coordinator/"
              f"run_experiment (cell up in {time.monotonic() - t_start:.2f} s on "
              f"ROS_DOMAIN_ID={self._domain()})", flush=True)
        while True:
            if not self.server.poll():
                self.loop.spin_once(timeout_ns=50_000_000)

    def _check_cancel(self) -> None:
        if self.server is not None:
            self.server.check_cancel()

    def run_goal(self, goal: Any, server: Any) -> tuple[str, str]:
        """One goal's experiment: (status, reason) as summary.json says them."""
        from scara_cell.experiment_server import (GoalCancelled, GoalRefused, goal_params,
                                                  goal_record, goal_sets)

        self.goals += 1
        t_goal = time.monotonic()
        self.iterations = goal.iterations or self.cfg.iterations
        self.experiment = dataclasses.replace(self.experiment, iterations=self.iterations)
        self.out = Path(goal.out_dir).expanduser().absolute() if goal.out_dir else \
            Path.cwd() / "runs" / time.strftime(f"ros_%Y%m%d_%H%M%S_{os.getpid()}_"
                                                f"{self.goals}")
        self.errors, self.timing, self.live = [], [], []
        self.first = self.last = None
        self.k = 0
        self.session = self.cfg.session or secrets.token_hex(4)
        self.t_up = time.monotonic()
        status, reason = "complete", ""
        log = server.log  # this goal is the last one accepted; those after it were refused
        mine = max((i for i, e in enumerate(log) if e["accepted"]), default=len(log) - 1)
        self.goal_info = {"goal": log[mine]["goal"] if log else goal_record(goal),
                          "params_dir": str(self.params_dir), "goal_overrides": {}}
        self._log_from = mine + 1
        folder = None
        try:
            self.out.mkdir(parents=True, exist_ok=True)
            try:  # the goal's law and overrides: its own params folder, checked first
                sets = goal_sets(goal, self.cell_law)
                if sets:
                    folder = goal_params(self.params_dir, self.out, sets, self.iterations,
                                         self.mode, self.external)
            except ValueError as exc:
                raise GoalRefused(str(exc)) from None
            if folder is not None:
                self.reconfigure(folder)
                self.goal_info.update(params_dir=str(folder), goal_overrides=sets)
            elif self.loaded is not None:  # after a goal with overrides: the cell's again
                self._load(self._cell_folder())
                self.loaded = None
            self.bring_cell("active", time.monotonic() + self.service_timeout)
            self._warm_up(time.monotonic() + self.service_timeout)
            # a single run's first line (the first goal: since the coordinator started)
            t_ref = self.t_served if self.goals == 1 else t_goal
            self.t_up = time.monotonic()
            print(f"[coordinator] cell up in {self.t_up - t_ref:.2f} s on ROS_DOMAIN_ID="
                  f"{self._domain()}; {self.iterations} iterations of "
                  f"{self.reference.n_samples} samples -> {self.out}", flush=True)
            self._iterate()
        except GoalCancelled as exc:
            status, reason = "interrupted", str(exc)
            self.save_partial(status, reason)
        except GoalRefused as exc:
            status, reason = "rejected", str(exc)
            print(f"[coordinator] goal refused: {reason}", file=sys.stderr, flush=True)
            self.save_partial(status, reason)
            return status, reason  # nothing changed on the cell
        except (CellError, ForeignMessageError, OSError) as exc:
            status, reason = "failed", str(exc)
            self.finish_failed(reason)
        server.goal = None  # no feedback or cancel from here on
        if status == "failed" and self._missing_nodes():
            return status, reason  # a node is gone: nothing to release
        try:  # released, and configured afresh for the next goal (a new law and model);
            # after a goal with overrides: left unconfigured, params_dir back to '' (the next
            # goal configures them, from its own folder or the cell's command line)
            self.release_cell()
            if folder is not None:
                for name in self.set_params:
                    self._set(name, params_dir="")
            else:
                self.bring_cell("inactive", time.monotonic() + self.service_timeout)
        except CellError as exc:
            print(f"[coordinator] warning: {exc}", file=sys.stderr, flush=True)
        return status, reason

    def reconfigure(self, folder: Path) -> None:
        """Plant and controller unconfigured with `params_dir` = `folder` (a goal's params),
        and the coordinator's experiment of it."""
        self.release_cell()
        for name in self.set_params:
            self._set(name, params_dir=str(folder))
        self._load(folder)
        self.loaded = folder

    def _timing_note(self) -> str:
        t = self.timing[-1]
        c = t["controller"]
        note = "  external controller" if self.external else (
            f"  law p50 {c['compute_us']['p50']:.0f} us, period p50/p99/max "
            f"{c['period_us']['p50']:.0f}/{c['period_us']['p99']:.0f}/"
            f"{c['period_us']['max']:.0f} us")
        if t["plant"].get("mode") == "realtime":
            note += f", late steps {t['plant']['late_steps']}"
        return note

    def finish_failed(self, reason: str) -> int:
        self.health.state = "failed"
        self.health.fault(reason)
        self.diagnostics.publish()
        print(f"[coordinator] error: {reason}", file=sys.stderr, flush=True)
        self.save_partial("failed", reason)
        return 1

    def save_partial(self, status: str, reason: str) -> None:
        if self.reference is None:
            return  # nothing ran
        try:
            self.write_results(status, reason)
            print(f"[coordinator] {len(self.errors)} of {self.iterations} iterations kept in "
                  f"{self.out} (summary.json: {status})", file=sys.stderr, flush=True)
        except OSError as exc:
            print(f"[coordinator] could not write summary.json: {exc}", file=sys.stderr,
                  flush=True)


def spin(coord: Coordinator) -> int:
    """Run every iteration; a failure ends in summary.json (status failed)."""
    try:
        return coord.serve() if coord.cfg.serve else coord.run_all()
    except CellError as exc:
        return coord.finish_failed(str(exc))
    except ForeignMessageError as exc:  # taken by a wait outside the run loop
        return coord.finish_failed(f"iteration {coord.k}: refused {exc}")
    except OSError as exc:
        if exc.errno in (errno.ENOSPC, errno.EDQUOT, errno.EFBIG):
            return coord.finish_failed(f"disk full while writing iteration {coord.k}: "
                                       f"{exc.strerror} ({exc.filename or coord.out})")
        return coord.finish_failed(f"cannot write the run folder: {exc}")


def _idle_server(coord: Coordinator) -> bool:
    """A serving cell between goals: there is no experiment to save."""
    return coord.server is not None and coord.server.goal is None


def interrupted(coord: Coordinator, signum: int) -> int:
    """SIGINT/SIGTERM: save the partial run, exit 128 + signum; a serving cell between goals
    has nothing to save and stops cleanly (exit 0: how stop_cell.sh and run_experiment.sh
    end it after its goal, so ros2run reports no failure)."""
    if _idle_server(coord):
        return 0
    name = signal.Signals(signum).name
    where = f" during iteration {coord.k}" if coord.k else " before the first iteration"
    print(f"[coordinator] {name}{where}: stopping", file=sys.stderr, flush=True)
    coord.save_partial("interrupted", f"{name}{where}")
    return 128 + signum


def orphaned(coord: Coordinator, why: str) -> int:
    """The launcher died: summary.json says so (status failed), exit 1."""
    if _idle_server(coord):
        return 1
    where = f" during iteration {coord.k}" if coord.k else " before the first iteration"
    return coord.finish_failed(f"{why}{where}")


def main(args: list[str] | None = None) -> int:
    return run_node("coordinator", args, Coordinator, spin, on_interrupt=interrupted,
                    on_orphaned=orphaned)
