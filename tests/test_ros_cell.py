"""Launch-free integration tests of the ROS cell: installed executables as processes.

One module-scoped 3-iteration experiment (plant, trajectory, controller, coordinator and a
probe node of the test) is inspected by several tests; the fault tests start their own
cells, each on its own ROS_DOMAIN_ID with localhost-only discovery.
"""

from __future__ import annotations

import json
import signal
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest

from ros_helpers import (PARAMS, REPO, Cell, Probe, Proc, activate, coordinator_cmd, exe,
                         new_domain, node_args, ros_env)

pytestmark = pytest.mark.timeout(240)
ITER = 3
N = 251
STREAM_TYPES = {
    "/joint_states": "sensor_msgs/msg/JointState", "/clock": "rosgraph_msgs/msg/Clock",
    "/joint_torque_cmd": "sensor_msgs/msg/JointState",
    "/reference": "trajectory_msgs/msg/JointTrajectory",
    "/planned_path": "trajectory_msgs/msg/JointTrajectory",
    "/planned_path_cartesian": "nav_msgs/msg/Path",
    "/iteration_errors": "scara_interfaces/msg/IterationErrors"}
BAG_TYPES = {**STREAM_TYPES, "/robot_markers": "visualization_msgs/msg/MarkerArray"}
EVERY = 10  # params/viewer.yaml markers.every
SESSION = "5e55a0e1"  # the module experiment's run ids: '5e55a0e1-<k>'


def _deep_qos():
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    return QoSProfile(depth=10000, reliability=ReliabilityPolicy.RELIABLE)


DEEP_QOS = _deep_qos()


def batch_errors(iterations: int):
    from scara_control.config import load_experiment
    from scara_control.engine import build_setup, run

    setup = build_setup(load_experiment(iterations=iterations))
    return run(setup).errors


@pytest.fixture(scope="module")
def batch():
    return batch_errors(ITER)


@pytest.fixture(scope="module")
def experiment(tmp_path_factory):
    from scara_interfaces.msg import IterationErrors
    from sensor_msgs.msg import JointState

    from scara_common.ros_io import EVENT_QOS

    tmp = tmp_path_factory.mktemp("experiment")
    domain = new_domain()
    cell = Cell(domain, tmp / "logs", viewer=True)
    probe = Probe(domain)
    states, errors, graph, markers = [], [], {}, []
    sub = probe.node.create_subscription(JointState, "/joint_states",
                                         lambda m: m.header.frame_id and states.append(m),
                                         DEEP_QOS)
    probe.node.create_subscription(IterationErrors, "/iteration_errors", errors.append,
                                   EVENT_QOS)
    from visualization_msgs.msg import MarkerArray

    probe.wait_for(lambda: sub.get_publisher_count() > 0, 60, "the plant's /joint_states")

    def viewer_reads(topic: str) -> bool:
        return "viewer" in {i.node_name for i in
                            probe.node.get_subscriptions_info_by_topic(topic)}
    # unwatched, the viewer reads the plan but not the 1 kHz stream (its endpoints are
    # announced together, so once its plan reader shows, a stream reader would too)
    probe.wait_for(lambda: viewer_reads("/planned_path_cartesian"), 30, "the viewer")
    probe.spin(0.5)
    unwatched_reads = viewer_reads("/joint_states")
    probe.node.create_subscription(MarkerArray, "/robot_markers", markers.append, DEEP_QOS)
    # a watched viewer reads /joint_states (an unwatched one does not): wait for its reader
    probe.wait_for(lambda: viewer_reads("/joint_states"), 30,
                   "the watched viewer's /joint_states reader")
    out = tmp / "run"
    coord = subprocess.Popen(coordinator_cmd(out, ITER, extra=["-p", f"session:={SESSION}"]),
                             env=ros_env(domain),
                             stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        end = time.monotonic() + 180
        next_look = 0.0
        while coord.poll() is None and time.monotonic() < end:
            probe.spin(0.005)
            if time.monotonic() > next_look:  # the graph seen over the run (discovery lags)
                next_look = time.monotonic() + 0.1
                graph.update({n: t for n, t in probe.node.get_topic_names_and_types()})
        if coord.poll() is None:
            coord.kill()
        text = coord.communicate(timeout=10)[0]
        try:
            probe.wait_for(lambda: len(errors) >= ITER and len(states) >= ITER * N, 5.0,
                           "the probe's last messages")
        except TimeoutError as exc:
            raise TimeoutError(f"{exc}: {len(states)} states, {len(errors)} errors; "
                               f"coordinator exit {coord.returncode}:\n{text}") from exc
        answers = _typed_answers(probe)
    finally:
        probe.close()
        cell.stop()
    yield {"out": out, "rc": coord.returncode, "stdout": text, "states": states,
           "errors": errors, "graph": graph, "cell": cell, "markers": markers,
           "answers": answers,
           "unwatched_viewer_reads_stream": unwatched_reads}


def _typed_answers(probe) -> dict:
    """The plant's and the controller's typed answers after the experiment (released:
    unconfigured, the last run's reports kept)."""
    from scara_interfaces.srv import GetRunReport, GetTiming, ResetRun

    try:
        return {"report": probe.call(GetRunReport, "/plant/run_report"),
                "timing": probe.call(GetTiming, "/controller/timing"),
                "reset": probe.call(ResetRun, "/plant/reset")}
    except TimeoutError as exc:
        return {"error": str(exc)}


def test_services_answer_typed_reports(experiment, batch):
    """~/run_report (GetRunReport), ~/timing (GetTiming) and ~/reset (ResetRun): the last
    run's reports equal summary.json's timing; its true states give the batch engine's
    true errors; a reset of the released plant is refused with the reason."""
    from scara_control.config import load_experiment
    from scara_control.engine import build_setup

    a = experiment["answers"]
    assert "error" not in a, a.get("error")
    doc = json.loads((experiment["out"] / "summary.json").read_text())
    plant, ctrl = doc["timing"][-1]["plant"], doc["timing"][-1]["controller"]
    assert a["report"].success
    r = a["report"].report
    assert (r.mode, r.run_id, r.refused, r.stray, r.wall_s) == tuple(
        plant[k] for k in ("mode", "run_id", "refused", "stray", "wall_s"))
    assert r.run_id == f"{SESSION}-{ITER}" and r.finished and r.aborted == ""
    assert (r.samples, r.dense_points, len(r.x), len(r.x_dense)) == (N, 8, N * 8,
                                                                     (N - 1) * 7 * 8)
    q_d = build_setup(load_experiment(iterations=ITER)).reference.q
    x = np.frombuffer(r.x, dtype=float).reshape(N, 8)
    e_true = np.degrees(np.max(np.abs(q_d - x[:, :4]), axis=0))
    assert np.max(np.abs(e_true - batch[-1].e_true_max_deg)) < 1e-9
    assert a["timing"].success
    t = a["timing"].timing
    assert t.learnt and t.run_id == f"{SESSION}-{ITER}" and t.diverged == ""
    for name in ("period_us", "jitter_us", "compute_us"):
        got = getattr(t, name)
        assert [got.p50, got.p99, got.max] == [ctrl[name][k] for k in ("p50", "p99", "max")]
    assert t.period_us.mean == ctrl["period_us"]["mean"] and np.isnan(t.jitter_us.mean)
    assert t.late_periods == ctrl["late_periods"] and len(t.learning_events) == 0
    assert not a["reset"].success
    assert a["reset"].message.startswith("/plant is unconfigured: ~/reset needs it active")


def bag_typestore(bag: Path):
    """rosbags' Jazzy typestore plus the types the bag defines itself (its schemas: the
    cell's scara_interfaces), as a reader without this repository's code would build it."""
    from rosbags.highlevel import AnyReader

    with AnyReader([bag]) as r:
        return r.typestore


def test_coordinator_finishes_with_progress_lines(experiment):
    assert experiment["rc"] == 0, experiment["stdout"]
    lines = [ln for ln in experiment["stdout"].splitlines() if ln.startswith("iteration ")]
    assert len(lines) == ITER
    assert all("E_max" in ln and "E_rms" in ln and "wall" in ln for ln in lines)


def test_graph_topics_and_types(experiment):
    graph = experiment["graph"]
    for topic, typ in STREAM_TYPES.items():
        if topic == "/iteration_errors":
            continue
        assert graph.get(topic) == [typ], (topic, graph.get(topic))


def test_one_joint_state_per_step_exact_counts(experiment):
    states = experiment["states"]
    assert len(states) == ITER * N
    ns = np.array([s.header.stamp.sec * 10**9 + s.header.stamp.nanosec for s in states])
    assert np.all(np.diff(ns) == 1_000_000)  # one sample per 1 ms step, none lost or doubled
    assert all(len(s.position) == 4 and len(s.effort) == 4 for s in states)


def test_iteration_errors_topic(experiment, batch):
    msgs = experiment["errors"]
    assert [m.iteration for m in msgs] == list(range(1, ITER + 1))
    for m, b in zip(msgs, batch):
        assert np.allclose(m.e_max_deg, b.e_max_deg, rtol=0, atol=1e-9)


def _index_fields(it: dict) -> dict:
    """summary.json's error indices of one iteration, as IterationErrors names them."""
    return {k: it[k] for k in ("iteration", "e_max_deg", "e_ave_deg", "e_rms_deg",
                               "ev_max_deg_s", "e_true_max_deg", "e_true_rms_deg",
                               "e_cont_max_deg", "e_cont_rms_deg", "dense_points")}


def _msg_fields(m) -> dict:
    return {k: (v.tolist() if hasattr(v, "tolist") else v) for k, v in (
        (k, getattr(m, k)) for k in ("iteration", "e_max_deg", "e_ave_deg", "e_rms_deg",
                                     "ev_max_deg_s", "e_true_max_deg", "e_true_rms_deg",
                                     "e_cont_max_deg", "e_cont_rms_deg", "dense_points"))}


def test_iteration_errors_are_typed_and_equal_the_summary(experiment):
    """/iteration_errors is scara_interfaces/msg/IterationErrors: every index equals
    summary.json's bit for bit; header: the run id and the stamp of the run's last sample."""
    assert experiment["graph"].get("/iteration_errors") == [STREAM_TYPES["/iteration_errors"]]
    doc = json.loads((experiment["out"] / "summary.json").read_text())
    msgs, states = experiment["errors"], experiment["states"]
    assert [_msg_fields(m) for m in msgs] == [_index_fields(it) for it in doc["iterations"]]
    for k, m in enumerate(msgs, start=1):
        last = states[k * N - 1].header
        assert last.frame_id == m.header.frame_id == f"{SESSION}-{k}"
        assert (m.header.stamp.sec, m.header.stamp.nanosec) == (last.stamp.sec,
                                                                last.stamp.nanosec)
        assert m.true_motion


def test_bags_iteration_errors_decode_to_the_summary(experiment):
    """Each bag's /iteration_errors, decoded by mcap_ros2 with the schema the file carries
    (no typestore of ours), holds summary.json's indices of its iteration."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    doc = json.loads((experiment["out"] / "summary.json").read_text())
    for it in doc["iterations"]:
        name = f"iteration_{it['iteration']:02d}"
        with open(experiment["out"] / "bags" / name / f"{name}.mcap", "rb") as fh:
            reader = make_reader(fh, decoder_factories=[DecoderFactory()])
            got = [(s.name, m) for s, _, _, m in reader.iter_decoded_messages(
                topics=["/iteration_errors"])]
        assert [n for n, _ in got] == ["scara_interfaces/msg/IterationErrors"]
        m = got[0][1]
        assert {k: (list(v) if isinstance(v, (list, tuple)) else v) for k, v in
                ((k, getattr(m, k)) for k in _index_fields(it))} == _index_fields(it)
        assert m.header.frame_id == f"{SESSION}-{it['iteration']}"


def test_ros_errors_equal_batch(experiment, batch):
    doc = json.loads((experiment["out"] / "summary.json").read_text())
    assert doc["engine"] == "ros" and doc["samples"] == N
    assert len(doc["iterations"]) == ITER
    for it, b in zip(doc["iterations"], batch):
        for key in ("e_max_deg", "e_rms_deg", "e_ave_deg", "e_true_max_deg", "e_cont_max_deg",
                    "e_cont_rms_deg"):
            assert np.max(np.abs(np.array(it[key]) - getattr(b, key))) < 1e-9, key
        assert it["dense_points"] == b.dense_points == 8
        # the true motion between samples strays further than at them
        assert min(np.array(it["e_cont_max_deg"]) / it["e_true_max_deg"]) >= 1.0


def test_bags_read_back_by_rosbags(experiment):
    from rosbags.rosbag2 import Reader

    ts = bag_typestore(experiment["out"] / "bags" / "iteration_01")
    marked = [n for n in range(N) if n % EVERY == 0 or n == N - 1]  # 0, 10, ..., 250
    want = {"/joint_states": N, "/clock": N, "/reference": N, "/joint_torque_cmd": N - 1,
            "/planned_path": 1, "/planned_path_cartesian": 1, "/iteration_errors": 1,
            "/robot_markers": 1 + len(marked)}  # the planned path once, then the robot
    bags = sorted((experiment["out"] / "bags").iterdir())
    assert [b.name for b in bags] == [f"iteration_{k:02d}" for k in range(1, ITER + 1)]
    prev_end = -1
    for bag in bags:
        assert (bag / "metadata.yaml").is_file() and (bag / f"{bag.name}.mcap").is_file()
        with Reader(bag) as r:
            assert {c.topic: c.msgcount for c in r.connections} == want
            assert {c.topic: c.msgtype for c in r.connections} == BAG_TYPES
            assert all(c.ext.offered_qos_profiles for c in r.connections)
            stamps, clock, markers = [], [], []
            for conn, t, raw in r.messages():
                msg = ts.deserialize_cdr(raw, conn.msgtype)
                if conn.topic == "/joint_states":
                    assert t == msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
                    stamps.append(t)
                elif conn.topic == "/clock":
                    clock.append(msg.clock.sec * 10**9 + msg.clock.nanosec)
                elif conn.topic == "/robot_markers":
                    markers.append((t, msg))
            assert stamps == clock
            path, robot = markers[0][1], markers[1:]
            assert [m.ns for m in path.markers] == ["planned_path"]
            assert len(path.markers[0].points) == N
            assert [t for t, _ in robot] == [stamps[n] for n in marked]  # monotone, every k
            for t, arr in robot:
                assert {m.header.frame_id for m in arr.markers} == {"base"}
                assert {m.header.stamp.sec * 10**9 + m.header.stamp.nanosec
                        for m in arr.markers} == {t}
            trail = [m for m in robot[-1][1].markers if m.ns == "trail"][0]
            assert len(trail.points) == len(marked)
            assert np.all(np.diff(stamps) == 1_000_000) and stamps[0] > prev_end
            prev_end = stamps[-1]


def test_live_viewer_published_the_bags_markers(experiment):
    """The viewer node (live, from /joint_states) and the coordinator (from the recorded
    samples) build the same MarkerArray for every marked sample of every run. Before anyone
    watched /robot_markers the viewer was no reader of /joint_states."""
    assert experiment["unwatched_viewer_reads_stream"] is False
    from rclpy.serialization import deserialize_message
    from rosbags.rosbag2 import Reader
    from visualization_msgs.msg import MarkerArray

    live = {}
    for arr in experiment["markers"]:
        label = [m.text for m in arr.markers if m.ns == "label"]
        if label and label[0] != "held state":
            live[(label[0].split()[0], arr.markers[0].header.stamp.sec,
                  arr.markers[0].header.stamp.nanosec)] = arr
    compared = 0
    for bag in sorted((experiment["out"] / "bags").iterdir()):
        with Reader(bag) as r:
            conns = [c for c in r.connections if c.topic == "/robot_markers"]
            for _, _, raw in r.messages(connections=conns):
                arr = deserialize_message(raw, MarkerArray)
                label = [m.text for m in arr.markers if m.ns == "label"]
                if not label:
                    continue  # the planned path
                key = (label[0].split()[0], arr.markers[0].header.stamp.sec,
                       arr.markers[0].header.stamp.nanosec)
                assert live.get(key) == arr, key
                compared += 1
    assert compared == ITER * 26


def test_replay_reproduces_bag(experiment, tmp_path):
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState

    from scara_cell.replay import read_bag

    bag = experiment["out"] / "bags" / "iteration_02"
    content = read_bag(bag)
    domain = new_domain()
    probe = Probe(domain)
    qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.VOLATILE)
    got: dict[str, list[bytes]] = {"/joint_states": [], "/clock": [], "/joint_torque_cmd": []}
    for topic, typ in (("/joint_states", JointState), ("/clock", Clock),
                       ("/joint_torque_cmd", JointState)):
        probe.node.create_subscription(typ, topic, got[topic].append, qos, raw=True)
    rep = Proc([exe("scara_cell", "replay"), "--ros-args", "-p", f"bag:={bag}",
                "-p", "rate:=2.0", "-p", "wait_subscribers:=3"], ros_env(domain),
               tmp_path / "replay.log")
    try:
        t0 = time.monotonic()
        probe.wait_for(lambda: len(got["/joint_states"]) >= N and
                       len(got["/joint_torque_cmd"]) >= N - 1, 60, "replayed messages")
        elapsed = time.monotonic() - t0
        probe.wait_for(lambda: rep.p.poll() is not None, 20, "replay exit")
    finally:
        rep.stop()
        probe.close()
    assert rep.p.returncode == 0, rep.text()
    for topic, data in got.items():
        assert data == [d for t, _, d in content.messages if t == topic], topic
    # recorded timing at rate 2: the 250 ms iteration takes >= 125 ms
    assert elapsed >= content.duration_ns / 1e9 / 2 * 0.9


def _drain(probe, states: list, quiet: float = 0.3) -> None:
    """Spin until no run sample arrived for `quiet` seconds (held-state samples still come)."""
    last, n = time.monotonic(), len(states)
    while time.monotonic() - last < quiet:
        probe.spin(0.02)
        if len(states) != n:
            last, n = time.monotonic(), len(states)


def _set(probe, node: str, **values) -> None:
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import SetParameters

    params = []
    for name, v in values.items():
        pv = (ParameterValue(type=ParameterType.PARAMETER_INTEGER, integer_value=v)
              if isinstance(v, int) else
              ParameterValue(type=ParameterType.PARAMETER_STRING, string_value=v))
        params.append(Parameter(name=name, value=pv))
    res = probe.call(SetParameters, f"/{node}/set_parameters",
                     SetParameters.Request(parameters=params)).results
    assert all(r.successful for r in res), (node, values, res)


def _drive_iteration(probe, states, k: int, run_id: str) -> None:
    """What the coordinator does for iteration k: run id, resets, start."""
    from scara_interfaces.srv import ResetRun
    from std_srvs.srv import Trigger

    # an aborted run's controller is still in it (it refuses a new run id then): its own
    # reset ends it (the coordinator stops the experiment at an abort instead); before the
    # path arrives the call fails, and there is no run to end
    for node in ("plant", "controller"):  # managed nodes: active (the coordinator's step)
        activate(probe, node)
    probe.call(Trigger, "/controller/reset_iteration")
    _set(probe, "plant", iteration=k, run_id=run_id)
    _set(probe, "controller", run_id=run_id)
    for srv in ("/controller/reset_iteration", "/trajectory/reset", "/plant/reset"):
        end = time.monotonic() + 30  # plant and controller answer once they have the path
        typ = ResetRun if srv == "/plant/reset" else Trigger  # the plant's typed answer
        while not (res := probe.call(typ, srv)).success and time.monotonic() < end:
            time.sleep(0.1)
        assert res.success, (srv, res.message)
        if typ is ResetRun:  # the run it armed: the coordinator's values
            assert (res.run.iteration, res.run.run_id) == (k, run_id)
    states.clear()
    assert probe.call(Trigger, "/plant/start").success


def test_reset_mid_iteration_and_invalid_commands(tmp_path, batch):
    """A reset mid-run stops the run; the next run is the batch engine's first iteration;
    a command that is not the run's (wrong stamp, run id, size, NaN) aborts the run, and the
    plant says why and who published it."""
    from scara_interfaces.srv import ResetRun
    from sensor_msgs.msg import JointState

    from scara_common.ros_io import STREAM_QOS
    from scara_traj.path import load_path_config, make_reference
    from scara_sim.kinematics import Kinematics
    from scara_sim.params import load_robot_params

    ref = make_reference(load_path_config(), Kinematics(load_robot_params()))
    domain = new_domain()
    cell = Cell(domain, tmp_path)
    probe = Probe(domain, "intruder")
    states: list = []
    sub = probe.node.create_subscription(
        JointState, "/joint_states", lambda m: m.header.frame_id and states.append(m),
        STREAM_QOS)
    idle: list = []
    probe.node.create_subscription(
        JointState, "/joint_states", lambda m: m.header.frame_id or idle.append(m), STREAM_QOS)
    bad = probe.node.create_publisher(JointState, "/joint_torque_cmd", STREAM_QOS)
    try:
        probe.wait_for(lambda: probe.node.count_publishers("/planned_path") > 0 and
                       sub.get_publisher_count() > 0, 60, "the trajectory and plant nodes")
        activate(probe, "plant")  # a configured plant holds its state (no model before)
        probe.wait_for(lambda: len(idle) > 0, 10, "the held state")
        t_end = time.monotonic() + 0.3
        while time.monotonic() < t_end:  # drain what is queued
            probe.spin(0.01)
        idle.clear()
        t_end = time.monotonic() + 2.0
        while time.monotonic() < t_end:
            probe.spin(0.01)
        # ~10 Hz of wall time (measured 9.65 Hz with ros2 topic hz), the held start pose,
        # one sim time (the clock stands still)
        assert 16 <= len(idle) <= 22, len(idle)
        assert len({(m.header.stamp.sec, m.header.stamp.nanosec) for m in idle}) == 1
        np.testing.assert_array_equal(np.array([m.position for m in idle]),
                                      np.tile(ref.q[0], (len(idle), 1)))
        # configuration is read-only: `ros2 param set` is refused, not accepted and ignored
        from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
        from rcl_interfaces.srv import SetParameters

        for node, name in (("plant", "friction.viscous"), ("controller", "controller.kp0")):
            value = ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=0.06)
            res = probe.call(SetParameters, f"/{node}/set_parameters", SetParameters.Request(
                parameters=[Parameter(name=name, value=value)])).results[0]
            assert not res.successful and "read-only" in res.reason, (node, res)
        _drive_iteration(probe, states, 1, "t-1")
        # early in the run: the probe reads the samples behind the cell (a reset after 100
        # read ones once came after the run's last sample, on a loaded machine)
        probe.wait_for(lambda: len(states) >= 20, 30, "20 samples")
        assert probe.call(ResetRun, "/plant/reset").success  # mid-iteration
        _drain(probe, states)
        n_aborted = len(states)
        time.sleep(0.5)
        _drain(probe, states)
        assert len(states) == n_aborted < N  # the run stopped at the reset
        _drive_iteration(probe, states, 1, "t-2")
        probe.wait_for(lambda: len(states) >= N, 30, "a full iteration")
        time.sleep(0.3)
        _drain(probe, states)
        assert len(states) == N and {s.header.frame_id for s in states} == {"t-2"}
        q = np.array([s.position for s in states])
        e_max_deg = np.degrees(np.max(np.abs(ref.q - q), axis=0))
        assert np.allclose(e_max_deg, batch[0].e_max_deg, rtol=0, atol=1e-9)
        for k, msg in enumerate((JointState(effort=[0.0] * 4),  # stamp 0, run ''
                                 JointState(effort=[1.0, 2.0, 3.0]),
                                 JointState(effort=[0.0, float("nan"), 0.0, 0.0]))):
            msg.header.frame_id = "t-3" if k else ""
            _drive_iteration(probe, states, 1, "t-3")
            probe.wait_for(lambda: len(states) >= 20, 30, "20 samples")
            if k:  # answer the current sample, with a bad torque vector
                msg.header.stamp = states[-1].header.stamp
            bad.publish(msg)
            time.sleep(0.5)
            _drain(probe, states)
            assert len(states) < N, k  # the run was aborted
    finally:
        probe.close()
        cell.stop()
    log = cell.procs["plant"].text()
    assert "reset during a run" in log
    assert "refused a command of run '' (this run is 't-3')" in log
    assert "without 4 finite torques: [1.0, 2.0, 3.0]" in log
    assert "without 4 finite torques: [0.0, nan, 0.0, 0.0]" in log
    assert "publishers of /joint_torque_cmd: /controller, /intruder" in log


def _bad_params(tmp_path: Path, fname: str, old: str, new: str) -> Path:
    d = tmp_path / "params"
    d.mkdir(exist_ok=True)
    for f in PARAMS.glob("*.yaml"):
        (d / f.name).write_text(f.read_text())
    text = (d / fname).read_text()
    assert old in text
    (d / fname).write_text(text.replace(old, new))
    return d


@pytest.mark.parametrize("node,fname,old,new,name", [
    ("plant", "plant.yaml", "viscous: 0.0", "viscous: -1.0", "friction.viscous"),
    ("plant", "plant.yaml", "viscous: 0.0", "visc0us: 0.0", "friction.visc0us"),
    ("controller", "controller.yaml", "name: fuzzy_adaptive_ilc", "name: bogus",
     "controller.name"),
    ("trajectory", "trajectory.yaml", "duration: 0.25", "duration: fast", "path.duration"),
])
def test_bad_parameter_stops_node(tmp_path, node, fname, old, new, name):
    params = _bad_params(tmp_path, fname, old, new)
    pkg = {"plant": "scara_sim", "trajectory": "scara_traj", "controller": "scara_cell"}
    res = subprocess.run([exe(pkg[node], node), *node_args(node, params)], timeout=60,
                         env=ros_env(new_domain()), capture_output=True, text=True)
    assert res.returncode == 2, res.stderr
    assert f"[{node}] parameter error: " in res.stderr and name in res.stderr, res.stderr


def test_missing_parameter_file_stops_node(tmp_path):
    res = subprocess.run([exe("scara_sim", "plant"), "--ros-args", "--params-file",
                          str(tmp_path / "nope.yaml")], timeout=60,
                         env=ros_env(new_domain()), capture_output=True, text=True)
    assert res.returncode == 2, res.stderr
    assert "[plant] parameter error: failed to initialize rcl: Couldn't parse params file: " \
           f"'--params-file {tmp_path / 'nope.yaml'}'" in res.stderr, res.stderr
    assert "Traceback" not in res.stderr


def test_killing_controller_stops_coordinator(tmp_path):
    from rosbags.rosbag2 import Reader

    domain = new_domain()
    cell = Cell(domain, tmp_path / "logs")
    out = tmp_path / "run"
    coord = subprocess.Popen(coordinator_cmd(out, 20, extra=["-p", "run_timeout:=2.0",
                                                             "-p", "service_timeout:=2.0"]),
                             env=ros_env(domain), stdout=subprocess.PIPE,
                             stderr=subprocess.STDOUT, text=True)
    lines = []
    try:
        for line in coord.stdout:
            lines.append(line)
            if line.startswith("iteration  2/"):
                time.sleep(0.15)  # into iteration 3's run (~0.3-0.5 s here)
                cell.procs["controller"].p.send_signal(signal.SIGKILL)
                t_kill = time.monotonic()
                break
        rest = coord.communicate(timeout=30)[0]
        t_exit = time.monotonic()
    finally:
        if coord.poll() is None:
            coord.kill()
        cell.stop()
    assert coord.returncode == 1, "".join(lines) + rest
    assert "controller" in rest and "[coordinator] error" in rest, rest
    assert t_exit - t_kill < 2.0 + 8.0
    bags = sorted((out / "bags").iterdir())
    assert len(bags) >= 2
    for bag in bags:
        with Reader(bag) as r:
            assert {c.topic: c.msgcount for c in r.connections}["/joint_states"] == N


def _bag_messages(bag: Path) -> list[tuple[str, int, bytes]]:
    """(topic, log time, message) of a bag in file order, each message re-serialized by
    rosbags (canonical CDR: rclpy leaves padding and trailing bytes unzeroed)."""
    from rosbags.rosbag2 import Reader

    ts = bag_typestore(bag)
    with Reader(bag) as r:
        return [(c.topic, t, bytes(ts.serialize_cdr(ts.deserialize_cdr(raw, c.msgtype),
                                                   c.msgtype)))
                for c, t, raw in r.messages()]


def test_single_process_cell_equals_the_four_process_cell(experiment, tmp_path):
    """run_experiment.sh --single-process (through `ros2 run`): one process, one thread,
    the same errors bit for bit and the same bags, message for message with the same
    stamps, as the module's four-process run of the same session id."""
    out = tmp_path / "single"
    res = subprocess.run([str(REPO / "scripts" / "run_experiment.sh"), "--single-process",
                          "--iterations", str(ITER), "--out", str(out),
                          "--set", f"session={SESSION}"],
                         env=ros_env(new_domain(), ros2=True), capture_output=True, text=True,
                         timeout=120)
    assert res.returncode == 0, res.stdout + res.stderr
    assert "(single process)" in res.stderr
    assert (out / "logs" / "cell.log").is_file()
    assert not (out / "logs" / "plant.log").exists()
    four = json.loads((experiment["out"] / "summary.json").read_text())
    one = json.loads((out / "summary.json").read_text())
    assert one["iterations"] == four["iterations"]
    assert one["status"] == "complete" and one["mode"] == "lockstep"
    for k in range(1, ITER + 1):
        name = f"iteration_{k:02d}"
        a, b = out / "bags" / name, experiment["out"] / "bags" / name
        assert (a / "metadata.yaml").read_text() == (b / "metadata.yaml").read_text()
        msgs = _bag_messages(a)
        marked = [n for n in range(N) if n % EVERY == 0 or n == N - 1]
        assert len(msgs) == (4 * N - 1) + 3 + (1 + len(marked))  # streams, latched, markers
        assert msgs == _bag_messages(b)


def test_summary_reports_timing(experiment):
    doc = json.loads((experiment["out"] / "summary.json").read_text())
    assert doc["mode"] == "lockstep" and doc["sim_to_wall"] > 0
    assert len(doc["timing"]) == ITER
    for t in doc["timing"]:
        c = t["controller"]
        assert 0 < c["period_us"]["p50"] <= c["period_us"]["p99"] <= c["period_us"]["max"]
        assert c["compute_us"]["p50"] > 0
        assert t["plant"]["mode"] == "lockstep" and t["plant"]["refused"] == 0


def test_realtime_mode_equals_lockstep_unless_a_step_is_late(tmp_path):
    """Free-running at 1/dt of wall time (5 ms steps, soft PD gains, no learning, so an
    iteration depends on its own late steps only): an iteration without a late step is the
    lockstep run bit for bit; one with a late step (a command that missed its tick) has
    other errors, and its late steps are counted. Which condition holds depends on this
    machine's jitter; each has one outcome. The gains keep the sampled loop stable with up
    to 2 steps of delay (spectral radius <= 0.993 down to 0.15 kg m^2): at Kp 2000, Kd 40
    a loaded machine's late steps once made it diverge."""
    from scara_control.config import load_experiment
    from scara_control.engine import build_setup, run

    sets = {"controller.name": "feedforward_pd", "path.dt": 0.005,
            "controller.kp0": [500.0] * 4, "controller.kd0": [10.0] * 4}
    out = tmp_path / "run"
    args = ["--realtime", "--iterations", "2", "--out", str(out)]
    for k, v in sets.items():
        args += ["--set", f"{k}={v}"]
    res = subprocess.run([str(REPO / "scripts" / "run_experiment.sh"), *args],
                         env=ros_env(new_domain()), capture_output=True, text=True,
                         timeout=120)
    assert res.returncode == 0, res.stdout + res.stderr
    doc = json.loads((out / "summary.json").read_text())
    batch = run(build_setup(load_experiment(iterations=2, params_dir=PARAMS,
                                            overrides=sets))).errors
    for it, t, b in zip(doc["iterations"], doc["timing"], batch):
        plant = t["plant"]
        assert plant["mode"] == "realtime" and plant["steps"] == 50
        assert "p99" in plant["tick_lateness_us"]
        ros = [it[k] for k in ("e_max_deg", "e_rms_deg", "e_ave_deg")]
        lock = [list(getattr(b, k)) for k in ("e_max_deg", "e_rms_deg", "e_ave_deg")]
        if plant["late_steps"] == 0:
            assert ros == lock, (it, t)
        else:  # a late step changes at least one sample (E_max may stay: it is a max)
            assert ros != lock, (it, t)
    assert res.stdout.count("late steps") == 2


def test_restarted_cell_resumes_learning(tmp_path, batch):
    """2 iterations, stop everything, restart with the saved memory: the next iteration is
    the batch engine's third."""
    memory = tmp_path / "memory.npz"
    extra = {"controller": ["-p", f"memory.file:={memory}"]}
    for part, iterations in ((1, 2), (2, 1)):
        domain = new_domain()
        cell = Cell(domain, tmp_path / f"logs{part}", extra=extra)
        out = tmp_path / f"run{part}"
        try:
            res = subprocess.run(coordinator_cmd(out, iterations), env=ros_env(domain),
                                 capture_output=True, text=True, timeout=120)
        finally:
            cell.stop()
        assert res.returncode == 0, res.stderr
        assert memory.is_file()
    assert "resumed ILC memory" in cell.procs["controller"].text()
    it = json.loads((tmp_path / "run2" / "summary.json").read_text())["iterations"][0]
    assert np.max(np.abs(np.array(it["e_max_deg"]) - batch[2].e_max_deg)) < 1e-9
    assert np.max(np.abs(np.array(it["e_max_deg"]) - batch[0].e_max_deg)) > 1e-6


def test_namespace_and_remap_move_the_topics(tmp_path):
    """Relative names: a namespace and a remap given on the command line move the node's
    topics and services (two cells can share a domain in namespaces of their own)."""
    domain = new_domain()
    probe = Probe(domain)
    node = Proc([exe("scara_traj", "trajectory"), *node_args("trajectory"),
                 "-r", "__ns:=/cell_a", "-r", "planned_path_cartesian:=path_xyz"],
                ros_env(domain), tmp_path / "trajectory.log")
    try:
        want = {"/cell_a/planned_path", "/cell_a/path_xyz", "/cell_a/reference"}
        probe.wait_for(lambda: want <= set(dict(probe.node.get_topic_names_and_types())),
                       60, f"{sorted(want)}")
        probe.wait_for(lambda: "/cell_a/trajectory/reset" in dict(
            probe.node.get_service_names_and_types()), 30, "/cell_a/trajectory/reset")
        topics = dict(probe.node.get_topic_names_and_types())
    finally:
        node.stop()
        probe.close()
    assert "/cell_a/path_xyz" in topics and "/cell_a/reference" in topics
    assert not {"/planned_path", "/reference", "/cell_a/planned_path_cartesian"} & set(topics)
