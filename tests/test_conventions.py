"""ROS 2 conventions of the cell (issue 21, item 7), with rclpy clients and the `ros2 run`
double: --help of every executable, use_sim_time refused with its reason, /clock while
idle, one durability on /robot_markers (the planned path sent again to a new subscriber),
and two cells in two namespaces of one domain."""

from __future__ import annotations

import json
import subprocess
import time
from pathlib import Path

import pytest

from ros_helpers import REPO, Cell, Probe, exe, new_domain, node_args, ros_env

pytestmark = pytest.mark.timeout(240)
EXECUTABLES = [("scara_sim", "plant"), ("scara_traj", "trajectory"),
               ("scara_cell", "controller"), ("scara_cell", "coordinator"),
               ("scara_cell", "replay"), ("scara_sim", "viewer"),
               ("scara_cell", "single_process_cell")]


def _doc_qos() -> dict[str, str]:
    """docs/ros.md's topic table: topic -> its QoS column."""
    out = {}
    for ln in (REPO / "docs" / "ros.md").read_text().splitlines():
        cells = [c.strip() for c in ln.strip().strip("|").split("|")]
        if ln.startswith("| `/") and len(cells) == 4:
            out[cells[0].strip("`")] = cells[3]
    return out


def _qos_words(q) -> str:
    return (f"{q.reliability.name.lower()}, {q.durability.name.lower().replace('_', ' ')}, "
            f"depth {q.depth}")


def test_the_docs_topic_table_states_each_topics_qos_from_the_code():
    """The QoS column of docs/ros.md's topic table, for the profiles the code names (the
    publishers' offered QoS is checked on a live cell in test_idle_cell_...)."""
    from scara_common.diagnostics import DIAGNOSTICS_QOS
    from scara_common.ros_io import EVENT_QOS, LATCHED_QOS, MARKER_QOS, STREAM_QOS

    doc = _doc_qos()
    want = {"/joint_states": STREAM_QOS, "/clock": STREAM_QOS, "/joint_torque_cmd": STREAM_QOS,
            "/reference": STREAM_QOS, "/planned_path": LATCHED_QOS,
            "/planned_path_cartesian": LATCHED_QOS, "/iteration_errors": EVENT_QOS,
            "/robot_markers": MARKER_QOS, "/diagnostics": DIAGNOSTICS_QOS}
    assert {t: doc.get(t) for t in want} == {t: _qos_words(q) for t, q in want.items()}


@pytest.mark.parametrize("pkg,name", EXECUTABLES)
def test_ros2_run_help_prints_help_and_starts_nothing(pkg, name):
    domain = new_domain()
    res = subprocess.run(["ros2", "run", pkg, name, "--help"], env=ros_env(domain, ros2=True),
                         capture_output=True, text=True, timeout=60)
    assert res.returncode == 0, res.stderr
    out = res.stdout
    assert out.startswith("usage: ") and "--ros-args" in out and "__ns:=" in out, out
    assert "[INFO]" not in res.stdout + res.stderr  # no node came up
    if name == "single_process_cell":
        assert "--params DIR" in out
    else:
        assert out.startswith(f"usage: ros2 run {pkg} {name} [-h | --help]")
        assert "--params-file FILE" in out and "use_sim_time:=true is refused" in out
    if name == "plant":  # its files, in the launcher's order
        files = [ln.strip().rsplit("/", 1)[-1] for ln in out.splitlines()
                 if ln.strip().endswith(".yaml")]
        assert files == ["robot.yaml", "plant.yaml", "scenario.yaml"]


def test_use_sim_time_true_is_refused_at_start():
    domain = new_domain()
    res = subprocess.run([exe("scara_sim", "plant"), *node_args("plant"), "-p",
                          "use_sim_time:=true"], env=ros_env(domain), capture_output=True,
                         text=True, timeout=60)
    assert res.returncode == 2
    assert ("[plant] parameter error: parameter 'use_sim_time' = true is refused: the cell's "
            "nodes run on wall time (their timers and timeouts); the sim time is in their "
            "messages' stamps and on /clock") in res.stderr


def test_idle_cell_clock_markers_and_sim_time(tmp_path):
    """An idle cell: /clock at the plant's idle rate (10 Hz) at the held time 0; one
    /robot_markers publisher (volatile) whose planned path reaches a late subscriber;
    `ros2 param set use_sim_time true` refused with the reason."""
    from rcl_interfaces.msg import Parameter as ParameterMsg
    from rcl_interfaces.msg import ParameterType, ParameterValue
    from rcl_interfaces.srv import SetParameters
    from rclpy.qos import DurabilityPolicy
    from rosgraph_msgs.msg import Clock
    from visualization_msgs.msg import MarkerArray

    from scara_common.ros_io import MARKER_QOS, STREAM_QOS
    from scara_common.stamps import stamp_ns

    domain = new_domain()
    cell = Cell(domain, tmp_path / "logs", viewer=True)
    probe = Probe(domain)
    try:
        ticks: list = []
        probe.node.create_subscription(Clock, "/clock", lambda m: ticks.append(
            (time.monotonic(), stamp_ns(m.clock))), STREAM_QOS)
        probe.wait_for(lambda: len(ticks) >= 3, 60, "idle /clock ticks")
        t0 = time.monotonic()
        probe.wait_for(lambda: time.monotonic() - t0 > 2.0, 5)
        recent = [s for t, s in ticks if t >= t0]
        assert 14 <= len(recent) <= 26, len(recent)  # 10 Hz over 2 s
        assert set(s for _, s in ticks) == {0}  # the held time before the first run
        # /robot_markers: one publisher, one durability; a late subscriber gets the path
        probe.wait_for(lambda: probe.node.get_publishers_info_by_topic("/robot_markers"), 30,
                       "the viewer's publisher")
        pubs = probe.node.get_publishers_info_by_topic("/robot_markers")
        assert [(p.node_name, p.qos_profile.durability) for p in pubs] == [
            ("viewer", DurabilityPolicy.VOLATILE)]
        # what every publisher of the idle cell offers is what docs/ros.md states (the
        # graph carries reliability and durability, not the history depth)
        doc = {t: q.rsplit(", depth", 1)[0] for t, q in _doc_qos().items()}
        offered = {(t, _qos_words(i.qos_profile).rsplit(", depth", 1)[0]) for t, _ in
                   probe.node.get_topic_names_and_types() if t in doc
                   for i in probe.node.get_publishers_info_by_topic(t)}
        assert {t for t, _ in offered} >= {"/joint_states", "/clock", "/planned_path",
                                          "/planned_path_cartesian", "/robot_markers",
                                          "/diagnostics", "/reference"}
        assert offered == {(t, doc[t]) for t, _ in offered}
        got: list = []
        probe.node.create_subscription(MarkerArray, "/robot_markers", got.append, MARKER_QOS)
        probe.wait_for(lambda: any(m.ns == "planned_path" for a in got for m in a.markers),
                       10, "the planned path for a late subscriber")
        res = probe.call(SetParameters, "/plant/set_parameters", SetParameters.Request(
            parameters=[ParameterMsg(name="use_sim_time", value=ParameterValue(
                type=ParameterType.PARAMETER_BOOL, bool_value=True))]))
        assert not res.results[0].successful
        assert res.results[0].reason.startswith("use_sim_time = true is refused: the cell's "
                                                "nodes run on wall time")
    finally:
        probe.close()
        cell.stop()


def test_namespace_option_and_namespaced_params_files(tmp_path):
    from scara_control.overrides import NamespaceError, check_namespace, ros_args

    assert [check_namespace(t) for t in ("", "/", "cell_a", "/cell_a/", "a/b")] == [
        "", "", "/cell_a", "/cell_a", "/a/b"]
    with pytest.raises(NamespaceError, match=r"^--namespace '1x' is not a ROS namespace"):
        check_namespace("1x")
    args = ros_args(REPO / "params", "plant", "/cell_a", tmp_path)
    assert args[-2:] == ["-r", "__ns:=/cell_a"]
    files = [Path(a) for a in args if a.endswith(".yaml")]
    assert [f.name for f in files] == ["robot.yaml", "plant.yaml", "scenario.yaml"]
    assert all(f.parent == tmp_path for f in files)
    head = [ln for ln in (tmp_path / "plant.yaml").read_text().splitlines()
            if ln and not ln.startswith((" ", "#"))]
    assert head == ["/cell_a/plant:"]  # rcl matches 'plant:' to /plant only
    assert (tmp_path / "robot.yaml").read_text() == (REPO / "params" / "robot.yaml").read_text()


def test_two_cells_in_two_namespaces_on_one_domain(tmp_path):
    """scripts/run_experiment.sh --namespace: two cells at once on one ROS_DOMAIN_ID, 2
    iterations each; both finish, each saw only its own nodes, with the same errors."""
    domain = new_domain()
    env = ros_env(domain, ros2=True)
    probe = Probe(domain)
    procs = {ns: subprocess.Popen([str(REPO / "scripts" / "run_experiment.sh"), "--iterations",
                                   "2", "--namespace", ns, "--out", str(tmp_path / ns)],
                                  env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                  text=True) for ns in ("cell_a", "cell_b")}
    together: set = set()
    try:
        end = time.monotonic() + 180
        while any(p.poll() is None for p in procs.values()) and time.monotonic() < end:
            probe.spin(0.1)
            nodes = {f"{ns.rstrip('/')}/{n}" for n, ns in
                     probe.node.get_node_names_and_namespaces()}
            if {"/cell_a/plant", "/cell_b/plant"} <= nodes:
                together |= nodes
        out = {ns: p.communicate(timeout=30)[0] for ns, p in procs.items()}
    finally:
        for p in procs.values():
            if p.poll() is None:
                p.kill()
        probe.close()
    for ns, p in procs.items():
        assert p.returncode == 0, out[ns]
        assert f"ROS_DOMAIN_ID={domain} namespace /{ns}, 2 iterations" in out[ns]
    # both cells were on the graph at the same time, each node in its namespace
    assert {f"/{ns}/{n}" for ns in procs for n in ("plant", "controller", "trajectory",
                                                   "viewer")} <= together
    assert not {"/plant", "/controller", "/coordinator"} & together
    e_max = {ns: [it["e_max_deg"] for it in json.loads(
        (tmp_path / ns / "summary.json").read_text())["iterations"]] for ns in procs}
    assert len(e_max["cell_a"]) == 2 and e_max["cell_a"] == e_max["cell_b"]
