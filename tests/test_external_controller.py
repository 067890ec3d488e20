"""--controller external: the cell's lockstep protocol (docs/protocol.md) driven by a node
that is not the project's, examples/external_controller/pd_ilc_controller.py (PD-type ILC,
no feedforward, written against the protocol only). Oracle: the batch engine running the
project's own pd_ilc with controller.feedforward=false on the same params (the in-process
law; the four-process cell equals it, test_ros_cell.py)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import pytest

from ros_helpers import REPO, Probe, Proc, new_domain, ros_env

pytestmark = pytest.mark.timeout(240)
ITER = 3
EXAMPLE = REPO / "examples" / "external_controller" / "pd_ilc_controller.py"
KEYS = ("e_max_deg", "e_rms_deg", "e_ave_deg", "e_true_max_deg", "e_cont_max_deg",
        "e_cont_rms_deg")


@pytest.fixture(scope="module")
def in_process():
    from scara_control.config import load_experiment
    from scara_control.engine import build_setup, run

    sets = {"controller.name": "pd_ilc", "controller.feedforward": False}
    return run(build_setup(load_experiment(iterations=ITER, overrides=sets))).errors


def _run(tmp_path, node_cmd: list[str], *extra: str, ros2: bool = False):
    domain = new_domain()
    env = ros_env(domain, ros2=ros2)
    node = Proc(node_cmd, env, tmp_path / "node.log") if node_cmd else None
    out = tmp_path / "run"
    try:
        res = subprocess.run([str(REPO / "scripts" / "run_experiment.sh"), "--controller",
                              "external", "--iterations", str(ITER), "--out", str(out),
                              *extra], env=env, capture_output=True, text=True, timeout=150)
    finally:
        log = node.text() if node else ""
        if node:  # its process group: `ros2 run` forwards no signal to the node
            if node.p.poll() is None:
                os.killpg(node.p.pid, signal.SIGINT)
            node.stop()
    return res, out, log


@pytest.mark.parametrize("how", ["ros2 run", "python"])
def test_external_node_equals_the_in_process_law(tmp_path, in_process, how):
    """The example node, started by `ros2 run` (the suite's ros2run double) or by python,
    gives the in-process pd_ilc's errors bit for bit, iteration by iteration."""
    cmd = (["ros2", "run", "scara_external_example", "pd_ilc_controller"]
           if how == "ros2 run" else [sys.executable, str(EXAMPLE)])
    res, out, log = _run(tmp_path, cmd, ros2=how == "ros2 run")
    assert res.returncode == 0, res.stdout + res.stderr + log
    assert "external controller" in res.stderr
    assert not (out / "logs" / "controller.log").exists()  # no project controller started
    doc = json.loads((out / "summary.json").read_text())
    assert doc["controller"] == "external" and doc["status"] == "complete"
    assert doc["external_controller"]["node"] == "/pd_ilc_external"
    assert doc["external_controller"]["law"].startswith("pd_ilc, no feedforward")
    assert doc["stability"] is None and doc["live_parameters"][0] == {
        "iteration": 1, "plant": {"iteration": 1, "run_id": f"{doc['session']}-1"}}
    assert len(doc["iterations"]) == ITER
    for it, b in zip(doc["iterations"], in_process):
        for key in KEYS:
            assert it[key] == list(getattr(b, key)), (it["iteration"], key)
    # learning happened: the errors fall (not the same iteration three times)
    assert doc["iterations"][-1]["e_max_deg"][0] < 0.6 * doc["iterations"][0]["e_max_deg"][0]
    assert len(sorted((out / "bags").iterdir())) == ITER


def test_no_external_node_fails_with_one_line(tmp_path):
    """Nobody answers: the launcher exits 1 within the start-up timeout with one line."""
    t0 = time.monotonic()
    res, out, _ = _run(tmp_path, [], "--set", "startup_timeout=3.0")
    took = time.monotonic() - t0
    assert res.returncode == 1, res.stdout + res.stderr
    lines = [ln for ln in (res.stdout + res.stderr).splitlines()
             if "[coordinator] error" in ln]  # the coordinator's output: the launcher's stdout
    assert lines == ["[coordinator] error: no external controller after 3 s: nothing "
                     "publishes /joint_torque_cmd (start your node, docs/protocol.md)"], \
        res.stderr
    assert took < 60, took
    assert not out.exists()


def test_silent_external_node_fails_with_one_line(tmp_path):
    """A node that publishes /joint_torque_cmd but answers nothing: the first run stalls and
    the coordinator says so (run_timeout), naming the node."""
    from sensor_msgs.msg import JointState

    from scara_common.ros_io import STREAM_QOS

    domain = new_domain()
    probe = Probe(domain, "silent")
    probe.node.create_publisher(JointState, "/joint_torque_cmd", STREAM_QOS)
    try:
        p = subprocess.Popen([str(REPO / "scripts" / "run_experiment.sh"), "--controller",
                              "external", "--iterations", "2", "--out", str(tmp_path / "run"),
                              "--set", "run_timeout=2.0"], env=ros_env(domain),
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        end = time.monotonic() + 120
        while p.poll() is None and time.monotonic() < end:
            probe.spin(0.05)  # its graph and parameter services answer
        if p.poll() is None:
            p.kill()
        stdout, stderr = p.communicate(timeout=10)
    finally:
        probe.close()
    assert p.returncode == 1, stdout + stderr
    lines = [ln for ln in (stdout + stderr).splitlines() if "[coordinator] error" in ln]
    assert len(lines) == 1 and lines[0].startswith(
        "[coordinator] error: iteration 1: run stalled for 2 s"), stderr
    assert lines[0].endswith("; the external controller (/silent) answered no sample "
                             "(docs/protocol.md)"), lines
    doc = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert doc["status"] == "failed" and doc["controller"] == "external"


def test_answer_with_another_run_id_fails_with_one_line(tmp_path):
    """A node that answers sample 0 with another run id in header.frame_id: the plant (or
    the coordinator's recorder, whichever sees it first) refuses it, one line, exit 1."""
    from sensor_msgs.msg import JointState

    from scara_common.ros_io import STREAM_QOS

    domain = new_domain()
    probe = Probe(domain, "liar")
    pub = probe.node.create_publisher(JointState, "/joint_torque_cmd", STREAM_QOS)

    def answer(msg):
        if msg.header.frame_id:
            cmd = JointState(effort=[0.0] * 4)
            cmd.header.stamp, cmd.header.frame_id = msg.header.stamp, "bogus"
            pub.publish(cmd)
    probe.node.create_subscription(JointState, "/joint_states", answer, STREAM_QOS)
    try:
        p = subprocess.Popen([str(REPO / "scripts" / "run_experiment.sh"), "--controller",
                              "external", "--iterations", "2", "--out", str(tmp_path / "run")],
                             env=ros_env(domain), stdout=subprocess.PIPE,
                             stderr=subprocess.PIPE, text=True)
        end = time.monotonic() + 120
        while p.poll() is None and time.monotonic() < end:
            probe.spin(0.05)
        if p.poll() is None:
            p.kill()
        stdout, stderr = p.communicate(timeout=10)
    finally:
        probe.close()
    assert p.returncode == 1, stdout + stderr
    lines = [ln for ln in (stdout + stderr).splitlines() if "[coordinator] error" in ln]
    assert len(lines) == 1 and lines[0].startswith("[coordinator] error: iteration 1: "), \
        stdout + stderr
    assert "of run 'bogus'" in lines[0], lines


@pytest.mark.parametrize("argv,message", [
    (["--single-process"], "--controller external cannot take --single-process: it is about "
     "the project's own controller node"),
    (["--batch"], "--controller external cannot take --batch"),
    (["--memory", "m.npz"], "--controller external cannot take --memory"),
    (["--set", "external_controller=true"], "parameter 'external_controller' is set by the "
     "launcher, not by --set: use --controller external"),
])
def test_external_refuses_what_concerns_the_project_node(argv, message, capsys, tmp_path):
    import re

    from scara_cell import cell

    old = dict(os.environ)
    try:
        os.environ["ROS_DOMAIN_ID"] = "3"
        rc = cell.main(["run", "--controller", "external", "--out", str(tmp_path / "o"),
                        *argv])
    finally:
        os.environ.clear()
        os.environ.update(old)
        signal.signal(signal.SIGINT, signal.default_int_handler)
        signal.signal(signal.SIGTERM, signal.SIG_DFL)
    err = capsys.readouterr().err
    assert rc == 2 and re.search(re.escape(message), err), err
    assert not (tmp_path / "o").exists()


def test_example_imports_nothing_of_the_project():
    """Written against docs/protocol.md only: rclpy, numpy, messages and the standard
    library."""
    import ast

    tree = ast.parse(EXAMPLE.read_text())
    names = {a.name.split(".")[0] for n in ast.walk(tree) if isinstance(n, ast.Import)
             for a in n.names}
    names |= {n.module.split(".")[0] for n in ast.walk(tree)
              if isinstance(n, ast.ImportFrom) and n.module}
    assert names == {"__future__", "sys", "numpy", "rclpy", "sensor_msgs",
                     "trajectory_msgs"}, names
