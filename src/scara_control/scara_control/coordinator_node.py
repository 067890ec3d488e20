"""Iteration coordinator: runs N iterations of the cell, records them, writes summary.json.

Per iteration k: set the plant's `iteration`, reset controller, trajectory and plant, start
the run, wait for its N samples (lockstep), have the controller learn, compute the errors
from the recorded /joint_states (e = q_d - q, as the batch engine), publish them on
/iteration_errors, write the iteration's rosbag2 MCAP bag, print one progress line.
Exits 0 when done; 1 with a message naming the missing node when a run stalls.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
from nav_msgs.msg import Path as PathMsg
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.msg import ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from rclpy.node import Node
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory

from scara_control.bag import BagWriter, QosInfo
from scara_control.config import ParamFiles, load_experiment
from scara_control.engine import format_table, scenario_dict
from scara_control.metrics import iteration_errors, tracking_errors, write_errors, write_summary
from scara_sim.config import ParameterError
from scara_sim.ros_io import EVENT_QOS, LATCHED_QOS, STREAM_QOS, LeanLoop, run_node
from scara_sim.ros_params import check_unknown, declare_value
from scara_traj.ros_convert import reference_from_msg, time_to_ns

REPO = Path(__file__).resolve().parents[3]
STREAMS = {"/clock": (Clock, "rosgraph_msgs/msg/Clock"),
           "/joint_states": (JointState, "sensor_msgs/msg/JointState"),
           "/reference": (JointTrajectory, "trajectory_msgs/msg/JointTrajectory"),
           "/joint_torque_cmd": (Float64MultiArray, "std_msgs/msg/Float64MultiArray")}
LATCHED = {"/planned_path": (JointTrajectory, "trajectory_msgs/msg/JointTrajectory"),
           "/planned_path_cartesian": (PathMsg, "nav_msgs/msg/Path")}
ERRORS_TOPIC = ("/iteration_errors", "std_msgs/msg/Float64MultiArray")
NODES = ("plant", "trajectory", "controller")


def _qos_info(q: Any) -> QosInfo:
    return QosInfo(history="keep_last", depth=q.depth, reliability=q.reliability.name.lower(),
                   durability=q.durability.name.lower())


class CellError(RuntimeError):
    """The cell did not answer in time (a node missing, a run stalled)."""


BATCH_PERIOD = 0.02  # [s] the recorder's wake-up period during a run

class Coordinator:
    def __init__(self, context: Any) -> None:
        self.node = node = Node("coordinator", context=context)
        self.iterations = declare_value(node, "iterations", 15, "iterations to run", 1,
                                        100_000)
        out = declare_value(node, "out_dir", "", "run folder ('' = runs/ros_<time>)")
        self.out = Path(out) if out else REPO / "runs" / time.strftime("ros_%Y%m%d_%H%M%S")
        self.params_dir = Path(declare_value(
            node, "params_dir", str(REPO / "params"), "folder of the experiment's params "
            "files (for summary.json's scenario block)"))
        self.startup_timeout = declare_value(node, "startup_timeout", 60.0, "wait for the "
                                             "other nodes at start [s]", 0.1, 3600.0)
        self.service_timeout = declare_value(node, "service_timeout", 10.0, "wait for one "
                                             "service answer [s]", 0.1, 3600.0)
        self.run_timeout = declare_value(node, "run_timeout", 10.0, "wait for the next sample "
                                         "of a run before giving up [s]", 0.1, 3600.0)
        self.record = declare_value(node, "record", True, "write one bag per iteration")
        self.mode = declare_value(node, "mode", "lockstep", "the plant's mode (lockstep or "
                                  "realtime), for the report")
        if self.mode not in ("lockstep", "realtime"):
            raise ParameterError(f"parameter 'mode' = {self.mode!r} is not one of: "
                                 "lockstep, realtime")
        check_unknown(node, ("",))
        files = ParamFiles(*(self.params_dir / f"{n}.yaml" for n in
                             ("controller", "scenario", "plant", "robot", "trajectory")))
        self.experiment = load_experiment(files, self.iterations)
        self.loop = LeanLoop(node, batch_period=BATCH_PERIOD)
        self.buf: dict[str, list[bytes]] = {t: [] for t in STREAMS}
        for topic, (typ, _) in STREAMS.items():
            self.loop.add_hot(typ, topic, self.buf[topic].append, raw=True)
        self.latched: dict[str, bytes] = {}
        for topic, (typ, _) in LATCHED.items():
            node.create_subscription(typ, topic, lambda b, t=topic: self.latched.__setitem__(
                t, b), LATCHED_QOS, raw=True)
        self.pub_err = node.create_publisher(Float64MultiArray, ERRORS_TOPIC[0], EVENT_QOS)
        srv = {"plant_reset": "/plant/reset", "plant_start": "/plant/start",
               "traj_reset": "/trajectory/reset", "ctrl_reset": "/controller/reset_iteration",
               "ctrl_learn": "/controller/learn", "plant_report": "/plant/run_report",
               "ctrl_timing": "/controller/timing"}
        self.clients = {k: node.create_client(Trigger, v) for k, v in srv.items()}
        self.set_params = node.create_client(SetParameters, "/plant/set_parameters")

    # -- plumbing -----------------------------------------------------------------------
    def _missing_nodes(self) -> list[str]:
        names = set(self.node.get_node_names())
        return [n for n in NODES if n not in names]

    def _wait_future(self, fut: Any, what: str) -> Any:
        self.loop.executor.spin_until_future_complete(fut, timeout_sec=self.service_timeout)
        if not fut.done():
            missing = self._missing_nodes()
            raise CellError(f"{what}: no answer in {self.service_timeout:g} s"
                            + (f" (node gone: {', '.join(missing)})" if missing else ""))
        return fut.result()

    def _trigger(self, key: str) -> str:
        res = self._wait_future(self.clients[key].call_async(Trigger.Request()),
                                self.clients[key].srv_name)
        if not res.success:
            raise CellError(f"{self.clients[key].srv_name} refused: {res.message}")
        return res.message

    def _set_iteration(self, k: int) -> None:
        p = ParameterMsg(name="iteration", value=ParameterValue(
            type=ParameterType.PARAMETER_INTEGER, integer_value=k))
        res = self._wait_future(self.set_params.call_async(SetParameters.Request(
            parameters=[p])), "/plant/set_parameters")
        if not res.results[0].successful:
            raise CellError(f"plant refused iteration = {k}: {res.results[0].reason}")

    def wait_for_cell(self) -> None:
        end = time.monotonic() + self.startup_timeout
        clients = list(self.clients.values()) + [self.set_params]
        while time.monotonic() < end:
            ready = all(c.service_is_ready() for c in clients) and len(self.latched) == 2
            matched = all(sub.get_publisher_count() > 0 for sub, _ in self.loop.hot)
            if ready and matched:
                break
            self.loop.spin_once(timeout_ns=20_000_000)
        else:
            raise CellError(f"cell not up after {self.startup_timeout:g} s (missing nodes: "
                            f"{', '.join(self._missing_nodes()) or 'none'}; planned path "
                            f"{'received' if self.latched else 'not received'})")
        self.reference = reference_from_msg(
            deserialize_message(self.latched["/planned_path"], JointTrajectory))
        # first calls carry the services' discovery delay: make them here, not in a run;
        # plant and controller answer once they too have the planned path
        self._set_iteration(1)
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
        self._set_iteration(k)
        self._trigger("ctrl_reset")
        self._trigger("traj_reset")
        self._trigger("plant_reset")
        for b in self.buf.values():
            b.clear()
        self._trigger("plant_start")
        want = {"/joint_states": n_s, "/clock": n_s, "/reference": n_s,
                "/joint_torque_cmd": n_s - 1}
        last, seen, checked = time.monotonic(), 0, 0.0
        while any(len(self.buf[t]) < c for t, c in want.items()):
            # batched wake-ups during the run, every message near its end (no idle tail)
            left = n_s - len(self.buf["/joint_states"])
            self.loop.batch_period = (BATCH_PERIOD if left * self.reference.dt > 2 * BATCH_PERIOD
                                      else 0.0)
            got = self.loop.spin_once(timeout_ns=50_000_000)
            now = time.monotonic()
            if got:
                last, seen = now, seen + got
            elif now - last > 0.5 and now - checked > 0.5:
                checked = now  # quiet: did the plant abort the run?
                report = json.loads(self._trigger("plant_report"))
                if report.get("aborted"):
                    raise CellError(f"iteration {k}: the plant aborted the run: "
                                    f"{report['aborted']}")
                report = json.loads(self._trigger("ctrl_timing"))
                if report.get("diverged"):
                    raise CellError(f"iteration {k}: the controller stopped the run: "
                                    f"{report['diverged']}")
            if not got and now - last > self.run_timeout:
                missing = self._missing_nodes()
                counts = ", ".join(f"{t} {len(self.buf[t])}/{c}" for t, c in want.items())
                raise CellError(
                    f"iteration {k}: run stalled for {self.run_timeout:g} s ({counts})"
                    + (f"; node gone: {', '.join(missing)}" if missing else ""))
        self._trigger("ctrl_learn")
        self.timing.append({"plant": json.loads(self._trigger("plant_report")),
                            "controller": json.loads(self._trigger("ctrl_timing"))})
        states = [deserialize_message(b, JointState) for b in self.buf["/joint_states"]]
        q = np.array([m.position for m in states])
        dq = np.array([m.velocity for m in states])
        e, de = tracking_errors(self.reference.q, self.reference.dq, q, dq)
        errs = iteration_errors(k, e, de)
        msg = Float64MultiArray(data=[float(k), *errs.e_max_deg, *errs.e_rms_deg])
        self.pub_err.publish(msg)
        stamps = [time_to_ns(m.header.stamp) for m in states]
        if self.record:
            self._write_bag(k, stamps, serialize_message(msg))
        return errs, e, de

    def _write_bag(self, k: int, stamps: list[int], err_cdr: bytes) -> None:
        clocks = [time_to_ns(deserialize_message(b, Clock).clock) for b in self.buf["/clock"]]
        refs = [time_to_ns(deserialize_message(b, JointTrajectory).header.stamp)
                for b in self.buf["/reference"]]
        items: list[tuple[int, int, str, bytes]] = []
        for i, topic in enumerate(LATCHED):
            items.append((stamps[0], i, topic, self.latched[topic]))
        for ts, b in zip(clocks, self.buf["/clock"]):
            items.append((ts, 2, "/clock", b))
        for ts, b in zip(stamps, self.buf["/joint_states"]):
            items.append((ts, 3, "/joint_states", b))
        for ts, b in zip(refs, self.buf["/reference"]):
            items.append((ts, 4, "/reference", b))
        for ts, b in zip(stamps, self.buf["/joint_torque_cmd"]):  # command n <- sample n
            items.append((ts, 5, "/joint_torque_cmd", b))
        items.append((stamps[-1], 6, ERRORS_TOPIC[0], err_cdr))
        items.sort(key=lambda x: (x[0], x[1]))
        with BagWriter(self.out / "bags" / f"iteration_{k:02d}") as bag:
            for topic, (_, typ) in LATCHED.items():
                bag.add_topic(topic, typ, _qos_info(LATCHED_QOS))
            for topic, (_, typ) in STREAMS.items():
                bag.add_topic(topic, typ, _qos_info(STREAM_QOS))
            bag.add_topic(ERRORS_TOPIC[0], ERRORS_TOPIC[1], _qos_info(EVENT_QOS))
            for ts, _, topic, data in items:
                bag.write(topic, ts, data)

    def _timing_note(self) -> str:
        t = self.timing[-1]
        c = t["controller"]
        note = (f"  law p50 {c['compute_us']['p50']:.0f} us, period p50/p99/max "
                f"{c['period_us']['p50']:.0f}/{c['period_us']['p99']:.0f}/"
                f"{c['period_us']['max']:.0f} us")
        if t["plant"].get("mode") == "realtime":
            note += f", late steps {t['plant']['late_steps']}"
        return note

    def run(self) -> int:
        self.out.mkdir(parents=True, exist_ok=True)
        t_start = time.monotonic()
        self.wait_for_cell()
        t_up = time.monotonic()
        print(f"[coordinator] cell up in {t_up - t_start:.2f} s; {self.iterations} "
              f"iterations of {self.reference.n_samples} samples -> {self.out}", flush=True)
        errors, first, last = [], None, None
        self.timing: list[dict[str, Any]] = []
        for k in range(1, self.iterations + 1):
            t0 = time.monotonic()
            errs, e, de = self.run_iteration(k)
            errors.append(errs)
            first = first or (k, e, de)
            last = (k, e, de)
            f = " ".join
            print(f"iteration {k:2d}/{self.iterations}  E_max [deg] "
                  + f(f"{v:9.3e}" for v in errs.e_max_deg) + "  E_rms [deg] "
                  + f(f"{v:9.3e}" for v in errs.e_rms_deg)
                  + f"  wall {time.monotonic() - t0:.3f} s" + self._timing_note(), flush=True)
        wall = time.monotonic() - t_up
        sim = self.iterations * (self.reference.n_samples - 1) * self.reference.dt
        extra = {"mode": self.mode, "wall_seconds": wall, "sim_seconds": sim,
                 "sim_to_wall": sim / wall if wall > 0 else None,
                 "seconds_per_iteration": wall / self.iterations, "timing": self.timing}
        cfg = self.experiment
        write_summary(self.out, cfg.controller.name, "ros", self.reference.dt,
                      self.reference.n_samples, scenario_dict(cfg), errors, extra)
        chosen = [first] if first is last else [first, last]
        write_errors(self.out, self.reference.t, [c for c in chosen if c is not None])
        print(format_table(errors))
        print(f"sim/wall {sim / wall:.2f} over {self.iterations} iterations; "
              f"run folder: {self.out}", flush=True)
        return 0


def _run(coord: Coordinator) -> int:
    try:
        return coord.run()
    except CellError as exc:
        print(f"[coordinator] error: {exc}", file=sys.stderr, flush=True)
        return 1


def main(args: list[str] | None = None) -> int:
    return run_node("coordinator", args, Coordinator, _run, interrupted_rc=130)
