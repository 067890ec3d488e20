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

Exit codes: 0 done; 1 the cell failed (the reason in summary.json's `failed`); 2 a
parameter error; 128 + signal number when stopped by SIGINT / SIGTERM (`interrupted`).
"""

from __future__ import annotations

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
from rcl_interfaces.srv import SetParameters
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory

from scara_common.arrays import unpack
from scara_common.cdr import cdr_header, cdr_time, joint_state_arrays
from scara_common.diagnostics import Diagnostics
from scara_common.flat_params import ParameterSource
from scara_common.health import Health
from scara_common.ros_io import (EVENT_QOS, LATCHED_QOS, MARKER_QOS, STREAM_QOS, LeanLoop,
                                 check_interrupted, node_loop, publisher_names, run_node)
from scara_common.ros_params import make_node
from scara_cell.bag import BagWriter, QosInfo
from scara_cell.bag import prepare as prepare_types
from scara_cell.bag_markers import MARKERS_TOPIC, bag_markers
from scara_control.config import CoordinatorConfig, load_experiment
from scara_control.engine import format_table, scenario_dict
from scara_control.metrics import (error_rows, iteration_errors, tracking_errors,
                                   true_errors, write_errors, write_summary)
from scara_control.engine import stability_report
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
ERRORS_TOPIC = ("/iteration_errors", "std_msgs/msg/Float64MultiArray")
NODES = ("plant", "trajectory", "controller")
OPTIONAL = ("viewer",)  # at most one; the bags get /robot_markers with or without it
BATCH_PERIOD = 0.02  # [s] the recorder's wake-up period during a run
UNKNOWN = "_NODE_NAME_UNKNOWN_"  # rmw's name of a publisher whose node is not known yet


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


def declare(p: ParameterSource) -> CoordinatorConfig:
    """The coordinator's parameters (a live node's, or the launcher's ROS-free check)."""
    cfg = p.declare_config(CoordinatorConfig)
    p.check_unknown()
    return cfg


class Coordinator:
    def __init__(self, context: Any, args: list[str] | None = None,
                 loop: LeanLoop | None = None) -> None:
        """`args`: the node's own --ros-args; `loop`: a single-process cell's shared loop
        (then the coordinator's waits serve the whole cell, and it never sleeps)."""
        node, p = make_node("coordinator", context, args)
        self.node = node
        cfg = declare(p)
        self.iterations = cfg.iterations
        self.out = Path(cfg.out_dir) if cfg.out_dir else Path.cwd() / "runs" / time.strftime(
            f"ros_%Y%m%d_%H%M%S_{os.getpid()}")
        self.params_dir = Path(cfg.params_dir)
        self.startup_timeout = cfg.startup_timeout
        self.service_timeout = cfg.service_timeout
        self.run_timeout = cfg.run_timeout
        self.record = cfg.record
        self.mode = cfg.mode
        folder = None if str(self.params_dir) in ("", ".") else self.params_dir
        self.experiment = load_experiment(None, self.iterations, params_dir=folder)
        # the batch engine's stability check (UnstableLoopError: exit 2, as the engine's)
        setup, self.stability, warning = stability_report(self.experiment)
        if warning:
            print(f"[coordinator] warning: {warning}", file=sys.stderr, flush=True)
        self.expected_q = setup.reference.q  # the path of the run's params
        # the path between the samples, for the continuous error (the engine's own grid)
        self.dense_points = setup.simulator.dense_points
        self.dense_q_d = setup.dense_q_d
        self.kin, self.marker_config = bag_markers(folder)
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
        self.pub_err = node.create_publisher(Float64MultiArray, ERRORS_TOPIC[0][1:], EVENT_QOS)
        srv = {"plant_reset": "plant/reset", "plant_start": "plant/start",
               "traj_reset": "trajectory/reset", "ctrl_reset": "controller/reset_iteration",
               "ctrl_learn": "controller/learn", "plant_report": "plant/run_report",
               "ctrl_timing": "controller/timing"}
        self.clients = {k: node.create_client(Trigger, v) for k, v in srv.items()}
        self.set_params = {n: node.create_client(SetParameters, f"{n}/set_parameters")
                           for n in ("plant", "controller")}
        self.errors: list[Any] = []
        self.first: Any = None
        self.last: Any = None
        self.timing: list[dict[str, Any]] = []
        self.k = 0
        self.t_up = time.monotonic()
        self.session = cfg.session or secrets.token_hex(4)
        self.reference: Any = None
        self._reports: tuple[dict[str, Any], dict[str, Any]] = ({}, {})
        self._path_markers: tuple[bytes, np.ndarray, bytes] | None = None
        self.health = Health("coordinator: experiment", self.run_timeout)
        self.health.extra["step"] = "one iteration, wall time [us]"
        self.health.state = "waiting for the cell"
        self._health_seen = -1
        # 1 Hz, and once after every iteration and on failure (a short run may end first)
        self.diagnostics = Diagnostics(node, self.health, self._refresh_health)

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
        return [n for n in NODES if self._fq(n) not in names]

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
        finally:
            self.loop.batch_period = batch
        if not fut.done():
            missing = self._missing_nodes()
            raise CellError(f"{what}: no answer in {self.service_timeout:g} s"
                            + (f" (node gone: {', '.join(missing)})" if missing else ""))
        return fut.result()

    def _trigger(self, key: str) -> str:
        client = self.clients[key]
        res = self._wait_future(client.call_async(Trigger.Request()), client.srv_name)
        if not res.success:
            raise CellError(f"{client.srv_name} refused: {res.message}")
        return res.message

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
        clients = list(self.clients.values()) + list(self.set_params.values())
        while time.monotonic() < end:
            ready = all(c.service_is_ready() for c in clients) and len(self.latched) == 2
            matched = all(sub.get_publisher_count() > 0 for sub in self.stream_subs)
            if ready and matched:
                break
            self.loop.spin_once(timeout_ns=20_000_000)
        else:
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
        # first calls carry the services' discovery delay: make them here, not in a run;
        # plant and controller answer once they too have the planned path
        self._set("plant", iteration=1)
        for key in ("ctrl_reset", "traj_reset", "plant_reset", "plant_report", "ctrl_timing"):
            while True:
                try:
                    self._trigger(key)
                    break
                except CellError:
                    if time.monotonic() > end:
                        raise
                    self.loop.spin_once(timeout_ns=50_000_000)

    # -- one iteration ------------------------------------------------------------------
    def run_iteration(self, k: int) -> Any:
        n_s = self.reference.n_samples
        self._check_path(k)
        self.check_graph()
        run_id = f"{self.session}-{k}"
        self._set("plant", iteration=k, run_id=run_id)
        self._set("controller", run_id=run_id)
        armed = self._trigger("ctrl_reset")
        self._trigger("traj_reset")
        reset = json.loads(self._trigger("plant_reset"))
        # the values the nodes took are the coordinator's: nothing set them meanwhile
        got = {"plant": {"iteration": reset.get("iteration"), "run_id": reset.get("run_id")},
               "controller": {"run_id": run_id if f"run '{run_id}'" in armed else armed}}
        want = {"plant": {"iteration": k, "run_id": run_id}, "controller": {"run_id": run_id}}
        if got != want:
            raise CellError(f"iteration {k}: the nodes took {got}, not the coordinator's "
                            f"{want}: a live parameter was changed from outside "
                            "(ros2 param set?)")
        self.live.append({"iteration": k, **want})
        run = RunRecord(run_id, int(reset["start_ns"]), int(reset["dt_ns"]), n_s)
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
                now = time.monotonic()
                total = sum(len(m) for m in run.messages.values())
                if total > seen:
                    last, seen = now, total
                elif now - last > 0.5 and now - checked > 0.5:
                    checked = now  # quiet: did the plant or the controller stop the run?
                    self._check_stopped(k)
                if now - last > self.run_timeout:
                    missing = self._missing_nodes()
                    raise CellError(
                        f"iteration {k}: run stalled for {self.run_timeout:g} s "
                        f"({run.counts()})" + (f"; node gone: {', '.join(missing)}"
                                               if missing else ""))
        except ForeignMessageError as exc:
            self.health.refused(str(exc))
            pubs = {t: publisher_names(self.node, t[1:]) for t in STREAMS}
            raise CellError(f"iteration {k}: refused {exc}; publishers: " + "; ".join(
                f"{t} {', '.join(p) or 'none'}" for t, p in pubs.items())) from exc
        finally:
            self.run = None
        self._check_stopped(k)  # the reports of the finished run, kept for its timing
        self._check_path(k)
        self._trigger("ctrl_learn")
        truth = self._reports[0].pop("truth", None)
        self.timing.append({"plant": self._reports[0],
                            "controller": json.loads(self._trigger("ctrl_timing"))})
        states = [joint_state_arrays(b) for _, b in run.messages["/joint_states"]]
        q = np.array([m[0] for m in states])
        dq = np.array([m[1] for m in states])
        e, de = tracking_errors(self.reference.q, self.reference.dq, q, dq)
        e_true, e_cont = self._true_errors(k, truth)
        errs = iteration_errors(k, e, de, e_true, e_cont, self.dense_points)
        msg = Float64MultiArray(data=[float(k), *errs.e_max_deg, *errs.e_rms_deg])
        self.pub_err.publish(msg)
        if self.record:
            self._write_bag(k, run, serialize_message(msg), q)
        return errs, (e, de, e_true, e_cont)

    def _true_errors(self, k: int, truth: Any) -> tuple[np.ndarray, np.ndarray]:
        """The true motion's errors at the samples and on the dense grid, from the plant's
        report of the finished run (metrics.py)."""
        try:
            return true_errors(self.reference.q, self.dense_q_d, unpack(truth["x"]),
                               unpack(truth["x_dense"]))
        except (TypeError, KeyError, ValueError) as exc:
            raise CellError(f"iteration {k}: the plant's report has no usable true states "
                            f"({exc})") from exc

    def _check_stopped(self, k: int) -> None:
        plant = json.loads(self._trigger("plant_report"))
        ctrl = json.loads(self._trigger("ctrl_timing"))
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
            stamp = cart.header.stamp.sec * 1_000_000_000 + cart.header.stamp.nanosec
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
            "stability": self.stability.as_dict(),  # the batch engine's report
            "session": self.session, "live_parameters": self.live}
        if status in ("interrupted", "failed"):
            extra[status] = reason
        write_summary(self.out, self.experiment.controller.name, "ros", self.reference.dt,
                      self.reference.n_samples, scenario_dict(self.experiment), self.errors,
                      extra)
        if self.first is not None:
            chosen = [self.first] if self.first is self.last else [self.first, self.last]
            write_errors(self.out, self.reference.t, [error_rows(*c, self.dense_points)
                                                      for c in chosen])

    def run_all(self) -> int:
        self.out.mkdir(parents=True, exist_ok=True)
        t_start = time.monotonic()
        self.wait_for_cell()
        self.t_up = time.monotonic()
        print(f"[coordinator] cell up in {self.t_up - t_start:.2f} s on ROS_DOMAIN_ID="
              f"{self._domain()}; {self.iterations} iterations of "
              f"{self.reference.n_samples} samples -> {self.out}", flush=True)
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
        wall = time.monotonic() - self.t_up
        sim = self.iterations * (self.reference.n_samples - 1) * self.reference.dt
        print(format_table(self.errors))
        print(f"sim/wall {sim / wall:.2f} over {self.iterations} iterations; "
              f"run folder: {self.out}", flush=True)
        return 0

    def _timing_note(self) -> str:
        t = self.timing[-1]
        c = t["controller"]
        note = (f"  law p50 {c['compute_us']['p50']:.0f} us, period p50/p99/max "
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


def _spin(coord: Coordinator) -> int:
    try:
        return coord.run_all()
    except CellError as exc:
        return coord.finish_failed(str(exc))
    except ForeignMessageError as exc:  # taken by a wait outside the run loop
        return coord.finish_failed(f"iteration {coord.k}: refused {exc}")
    except OSError as exc:
        if exc.errno in (errno.ENOSPC, errno.EDQUOT, errno.EFBIG):
            return coord.finish_failed(f"disk full while writing iteration {coord.k}: "
                                       f"{exc.strerror} ({exc.filename or coord.out})")
        return coord.finish_failed(f"cannot write the run folder: {exc}")


def _interrupted(coord: Coordinator, signum: int) -> int:
    name = signal.Signals(signum).name
    where = f" during iteration {coord.k}" if coord.k else " before the first iteration"
    print(f"[coordinator] {name}{where}: stopping", file=sys.stderr, flush=True)
    coord.save_partial("interrupted", f"{name}{where}")
    return 128 + signum


def _orphaned(coord: Coordinator, why: str) -> int:
    """The launcher died: summary.json says so (status failed), exit 1."""
    where = f" during iteration {coord.k}" if coord.k else " before the first iteration"
    return coord.finish_failed(f"{why}{where}")


def main(args: list[str] | None = None) -> int:
    return run_node("coordinator", args, Coordinator, _spin, on_interrupt=_interrupted,
                    on_orphaned=_orphaned)
