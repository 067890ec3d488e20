"""The cell as a user with ROS 2 installed runs it (issue 8): the scripts start every node
through `ros2 run` (tests/bin/ros2, a double with ros2run's signal behaviour), and each
test checks a fault the cell must survive: Ctrl-C, a second or leftover cell, a foreign
publisher, a node that inherits SIGINT ignored, bad parameters, back-to-back runs.

Every test owns a fresh ROS_DOMAIN_ID (ros_helpers.new_domain) with localhost discovery.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import time
from pathlib import Path

import pytest

from ros_helpers import PARAMS, REPO, Probe, ShmWatch, exe, new_domain, node_args, ros_env

pytestmark = pytest.mark.timeout(240)
SCRIPTS = REPO / "scripts"


def _procs_with(text: str) -> list[str]:
    """Command lines of live processes mentioning `text` (a run folder, a domain's state)."""
    ps = subprocess.run(["ps", "-eo", "stat=,args="], capture_output=True, text=True).stdout
    return [ln for ln in ps.splitlines() if text in ln and not ln.lstrip().startswith("Z")
            and "ps -eo" not in ln]


def _script(name: str, *args: str, domain: int, timeout: float = 180
            ) -> subprocess.CompletedProcess:
    return subprocess.run([str(SCRIPTS / name), *args], env=ros_env(domain, ros2=True),
                          capture_output=True, text=True, timeout=timeout)


def _e_max(out: Path) -> list[list[float]]:
    return [it["e_max_deg"] for it in json.loads((out / "summary.json").read_text())
            ["iterations"]]


def test_back_to_back_runs_through_ros2_run_are_identical_and_leave_nothing(tmp_path):
    """Two runs on one domain, each `ros2 run`-started node stopped by SIGINT to its group:
    identical errors, exit 0, no process and no Fast DDS shared-memory file left over."""
    domain = new_domain()
    shm = ShmWatch(domain)  # the Fast DDS files of this domain's processes only
    outs = [tmp_path / "with space" / f"run {k}" for k in (1, 2)]
    for out in outs:
        res = _script("run_experiment.sh", "--iterations", "1", "--out", str(out),
                      domain=domain)
        assert res.returncode == 0, res.stderr
        assert "nodes needed" not in res.stderr  # SIGINT was enough: no SIGTERM/SIGKILL
        assert _procs_with(str(out)) == []
        for log in (out / "logs").glob("*.log"):
            assert "Traceback" not in log.read_text(), log
        doc = json.loads((out / "summary.json").read_text())
        assert doc["status"] == "complete" and doc["complete"] is True
    assert _e_max(outs[0]) == _e_max(outs[1])  # bit for bit: no state carried over
    assert shm.seen and shm.leaked() == set()


def _start_run(out: Path, domain: int, iterations: int, background: bool,
               extra: tuple[str, ...] = ()) -> subprocess.Popen:
    """run_experiment.sh as from a terminal (its own process group, like a foreground job)
    or as `cmd &` from a non-interactive bash (SIGINT inherited as ignored)."""
    cmd = [str(SCRIPTS / "run_experiment.sh"), "--iterations", str(iterations), "--out",
           str(out), *extra]
    if background:
        cmd = ["bash", "-c", '"$@" & wait $!', "bash", *cmd]
    return subprocess.Popen(cmd, env=ros_env(domain, ros2=True), stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, start_new_session=True)


@pytest.mark.parametrize("background,extra", [(False, ()), (True, ()),
                                              (False, ("--single-process",))],
                         ids=["terminal", "background", "single-process"])
def test_ctrl_c_mid_run_stops_every_node_and_keeps_finished_iterations(tmp_path, background,
                                                                       extra):
    domain = new_domain()
    out = tmp_path / "run"
    shm = ShmWatch(domain)
    p = _start_run(out, domain, 20 if not extra else 60, background, extra)
    lines = []
    for line in p.stdout:
        lines.append(line)
        if line.startswith("iteration  2/"):
            break
    else:
        pytest.fail("no second iteration:\n" + "".join(lines))
    t0 = time.monotonic()
    if background:  # `kill -INT` of the launcher itself (Ctrl-C cannot reach it)
        launcher = [int(x) for x in subprocess.run(
            ["pgrep", "-s", str(p.pid), "-f", "scara_cell.cell"],
            capture_output=True, text=True).stdout.split()]
        assert len(launcher) == 1
        os.kill(launcher[0], signal.SIGINT)
    else:  # Ctrl-C: SIGINT to the terminal's foreground process group
        os.killpg(p.pid, signal.SIGINT)
    rest = p.communicate(timeout=60)[0]
    elapsed = time.monotonic() - t0
    text = "".join(lines) + rest
    assert p.returncode == 130, text
    assert elapsed < 8.0, text  # SIGINT reaches every node: no 5 s SIGTERM escalation
    assert "nodes needed" not in text, text
    assert _procs_with(str(out)) == []
    doc = json.loads((out / "summary.json").read_text())
    assert doc["status"] == "interrupted" and doc["complete"] is False
    assert doc["interrupted"].startswith("SIGINT during iteration")
    done = len(doc["iterations"])
    assert done >= 2 and doc["iterations_planned"] == (20 if not extra else 60)
    bags = sorted(b.name for b in (out / "bags").iterdir() if not b.name.startswith("."))
    assert bags == [f"iteration_{k:02d}" for k in range(1, done + 1)]  # complete bags only
    assert not any((out / "bags" / ".partial").glob("*"))
    assert shm.seen and shm.leaked() == set()


def test_node_with_sigint_ignored_still_stops_cleanly_on_sigint(tmp_path):
    """A node started by a non-interactive shell's `cmd &` inherits SIGINT as ignored; it
    must still shut down cleanly (exit 130, no traceback) on SIGINT."""
    domain = new_domain()
    probe = Probe(domain)
    log = open(tmp_path / "plant.log", "w")
    p = subprocess.Popen([exe("scara_sim", "plant"), *node_args("plant")],
                         env=ros_env(domain), stdout=log, stderr=subprocess.STDOUT,
                         preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_IGN))
    try:
        probe.wait_for(lambda: "/plant/start" in dict(
            probe.node.get_service_names_and_types()), 60, "the plant's services")
        status = Path(f"/proc/{p.pid}/status").read_text()
        ign = int(next(ln for ln in status.splitlines() if ln.startswith("SigIgn")).split()[1],
                  16)
        assert not ign & (1 << (signal.SIGINT - 1))  # the node took SIGINT back
        t0 = time.monotonic()
        p.send_signal(signal.SIGINT)
        assert p.wait(10) == 130
        assert time.monotonic() - t0 < 3.0
    finally:
        if p.poll() is None:
            p.kill()
        probe.close()
        log.close()
    assert "Traceback" not in (tmp_path / "plant.log").read_text()


def test_second_cell_and_foreign_publisher_refused(tmp_path):
    """start_cell.sh through ros2 run; a second start and a run on the same domain are
    refused with the reason; a coordinator started by hand beside a foreign
    /joint_torque_cmd publisher refuses to run; stop_cell.sh leaves nothing."""
    from sensor_msgs.msg import JointState

    from ros_helpers import coordinator_cmd
    from scara_common.ros_io import STREAM_QOS
    from scara_cell.domains import DomainClaim

    domain = new_domain()
    state = REPO / "runs" / f"cell_{domain}"
    shm = ShmWatch(domain)
    res = _script("start_cell.sh", domain=domain, timeout=120)
    try:
        assert res.returncode == 0, res.stderr
        again = _script("start_cell.sh", domain=domain, timeout=60)
        assert again.returncode == 2
        in_use = (f"ROS_DOMAIN_ID={domain} is in use by a cell started here (start_cell: "
                  f"{state}): scripts/stop_cell.sh, or use another ROS_DOMAIN_ID")
        assert in_use in again.stderr
        run = _script("run_experiment.sh", "--iterations", "1", "--out",
                      str(tmp_path / "r"), domain=domain, timeout=120)
        assert run.returncode == 2, run.stderr
        assert in_use in run.stderr
        assert not (tmp_path / "r").exists()  # refused before anything was made
        # `ros2 topic pub /joint_torque_cmd ...`: an experiment goal to the cell is refused
        # by the coordinator's graph check when discovery has shown it the publisher, else
        # at its first message in a run, by the plant or the coordinator's record of the run
        # (whichever takes it first): the goal fails with the reason
        from rclpy.action import ActionClient
        from scara_interfaces.action import RunExperiment

        probe = Probe(domain, "intruder")
        pub = probe.node.create_publisher(JointState, "/joint_torque_cmd", STREAM_QOS)
        client = ActionClient(probe.node, RunExperiment, "/coordinator/run_experiment")
        result = None
        try:
            probe.wait_for(client.server_is_ready, 60, "the cell's experiment action")
            sent = client.send_goal_async(RunExperiment.Goal(iterations=3,
                                                             out_dir=str(tmp_path / "f")))
            end = time.monotonic() + 120
            while time.monotonic() < end and not (result is not None and result.done()):
                pub.publish(JointState(effort=[0.0] * 4))
                probe.spin(0.01)
                if result is None and sent.done():
                    result = sent.result().get_result_async()
        finally:
            client.destroy()  # before its context: else its participant's files stay
            probe.close()
        got = result.result().result
        said = got.reason
        assert got.status == "failed" and not got.success, said
        assert (f"ROS_DOMAIN_ID={domain} is not this cell's alone: /joint_torque_cmd "
                "published by /controller, /intruder" in said) or \
            ("the plant aborted the run: refused a command of run ''" in said and
             "publishers of /joint_torque_cmd: /controller, /intruder" in said) or \
            ("refused /joint_torque_cmd: a message of run '' during run" in said), said
    finally:
        stop = _script("stop_cell.sh", domain=domain, timeout=60)
    assert stop.returncode == 0 and "cell stopped (5 nodes" in stop.stdout, stop.stdout
    assert "needed" not in stop.stdout
    assert _procs_with(str(state)) == []
    assert not DomainClaim(domain).path.exists()
    assert shm.seen and shm.leaked() == set()
    assert _script("stop_cell.sh", domain=domain, timeout=60).stdout.startswith(
        "no cell running")
    shutil.rmtree(state)  # the cell's logs and params (runs/ is the user's)


@pytest.mark.parametrize("sets,node,name", [  # node: the one that would refuse it
    (["--set", "friction.viscous=-1.0"], "plant", "friction.viscous"),
    (["--set", "path.travel=2.0"], "trajectory", "path.travel"),
    (["--memory", "{tmp}/a file/memory.npz"], "controller", "memory.file"),
    (["--set", "run_timeout=-1.0"], "coordinator", "run_timeout"),
])
def test_bad_parameter_fails_fast_with_the_nodes_reason(tmp_path, sets, node, name):
    out = tmp_path / "run"
    (tmp_path / "a file").write_text("not a folder")
    sets = [s.format(tmp=tmp_path) for s in sets]
    t0 = time.monotonic()
    res = _script("run_experiment.sh", "--iterations", "1", "--out", str(out), *sets,
                  domain=new_domain(), timeout=120)
    elapsed = time.monotonic() - t0
    assert res.returncode == 2, res.stderr
    assert f"[run_experiment] error: parameter '{name}'" in res.stderr, res.stderr
    assert elapsed < 15, res.stderr  # checked by the launcher before any node starts
    assert not out.exists()  # refused before the run folder or any node


def test_start_cell_with_a_bad_parameter_starts_nothing():
    from scara_cell.domains import DomainClaim

    domain = new_domain()
    res = _script("start_cell.sh", "--set", "friction.viscous=-1.0", domain=domain,
                  timeout=60)
    assert res.returncode == 2, res.stderr
    assert "[start_cell] error: parameter 'friction.viscous' = -1.0 is below its minimum " \
           "0.0" in res.stderr, res.stderr
    assert not DomainClaim(domain).path.exists()
    assert _procs_with(f"cell_{domain}/") == []


def test_params_copy_of_the_run_is_what_the_nodes_read(tmp_path):
    """The user's entry point with overrides and --batch: the run's params/ are the source
    files unchanged plus overrides.yaml (read last), and the batch engine reading the same
    files gives the same errors."""
    out = tmp_path / "run"
    res = _script("run_experiment.sh", "--iterations", "1", "--out", str(out), "--set",
                  "friction.viscous=0.06", "--periodic", "--batch", domain=new_domain())
    assert res.returncode == 0, res.stderr
    assert res.stderr.strip().splitlines()[-1] == f"[run_experiment] run folder: {out}"
    assert "max |difference| of the errors 0.00e+00 deg" in res.stdout
    for f in PARAMS.glob("*.yaml"):
        assert (out / "params" / f.name).read_text() == f.read_text()
    import yaml

    over = yaml.safe_load((out / "params" / "overrides.yaml").read_text())
    assert over == {"plant": {"ros__parameters": {
        "friction": {"viscous": 0.06}, "disturbance": {"periodic": {"enabled": True}}}}}
    scen = json.loads((out / "summary.json").read_text())["scenario"]
    assert scen["overrides"] == {"friction.viscous": 0.06,
                                 "disturbance.periodic.enabled": True}
    # the coordinator's summary records every resolved parameter, the path included
    assert scen["path"]["duration"] == 0.25 and scen["plant"]["friction"]["viscous"] == 0.06
    assert scen["fuzzy"]["surface_resolution"] == 32
    # the nodes used them: the batch engine given the same overrides directly (not through
    # the run's files) gives the same errors, and the plain defaults do not
    from scara_control.config import load_experiment
    from scara_control.engine import build_setup, run

    def batch(overrides):
        exp = load_experiment(iterations=1, params_dir=PARAMS, overrides=overrides)
        return list(run(build_setup(exp)).errors[0].e_max_deg)

    assert _e_max(out)[0] == batch(scen["overrides"]) != batch({})


@pytest.mark.parametrize("node,exe_path", [("plant", "lib/scara_sim/plant "),
                                           ("coordinator", "lib/scara_cell/coordinator ")])
def test_kill_9_of_a_node_mid_run_is_named_at_once(tmp_path, node, exe_path):
    """kill -9 of a node behind `ros2 run`: the launcher names the node within about a
    second, stops the rest and marks the summary failed; finished iterations are kept."""
    domain = new_domain()
    out = tmp_path / "run"
    p = _start_run(out, domain, 20, background=False)
    lines = []
    for line in p.stdout:
        lines.append(line)
        if line.startswith("iteration  2/"):
            break
    pid = [int(x) for x in subprocess.run(["pgrep", "-f", exe_path],
                                         capture_output=True, text=True).stdout.split()
           if str(out) in Path(f"/proc/{x}/cmdline").read_text(errors="replace")]
    assert len(pid) == 1
    t0 = time.monotonic()
    os.kill(pid[0], signal.SIGKILL)
    rest = p.communicate(timeout=60)[0]
    elapsed = time.monotonic() - t0
    assert p.returncode == 1, rest
    assert f"[run_experiment] node /{node} killed by SIGKILL (exit 247 from ros2 run) " \
           "during the run" in rest, rest
    assert elapsed < 8.0, rest
    assert _procs_with(str(out)) == []
    doc = json.loads((out / "summary.json").read_text())
    assert doc["status"] == "failed" and f"node /{node} killed by SIGKILL" in doc["failed"]
    assert len(doc["iterations"]) >= 2
    assert not (out / "bags" / ".partial").exists()


def test_replay_script_through_ros2_run_leaves_nothing(tmp_path):
    from scara_cell.bag import BagWriter

    bag = tmp_path / "bags" / "iteration_01"
    with BagWriter(bag) as w:
        w.add_topic("/clock", "rosgraph_msgs/msg/Clock")
        for k in range(20):
            w.write("/clock", k * 1_000_000, b"\x00\x01\x00\x00" + k.to_bytes(4, "little")
                    + bytes(4))
    domain = new_domain()
    shm = ShmWatch(domain)
    res = _script("replay.sh", str(bag), "--rate", "10", domain=domain, timeout=60)
    assert res.returncode == 0, res.stderr
    assert _procs_with(str(bag)) == []
    assert shm.seen and shm.leaked() == set()


def test_single_process_cell_refuses_a_bad_start_with_the_nodes_name(tmp_path):
    """The single-process executable on its own (as `ros2 run` starts it): a node that
    cannot start is named, exit 2, before anything runs."""
    import shutil

    params = tmp_path / "params"
    shutil.copytree(PARAMS, params)
    text = (params / "controller.yaml").read_text()
    (params / "controller.yaml").write_text(text.replace("name: fuzzy_adaptive_ilc",
                                                         "name: fuzzy_adaptive_ilx"))
    res = subprocess.run([exe("scara_cell", "single_process_cell"), "--params", str(params), "--iterations", "1", "--out",
                          str(tmp_path / "run")], env=ros_env(new_domain()),
                         capture_output=True, text=True, timeout=60)
    assert res.returncode == 2, res.stdout + res.stderr
    assert "[single_process_cell] parameter error: node /controller: parameter " \
        "'controller.name'" in res.stderr, res.stderr
    assert not (tmp_path / "run" / "summary.json").exists()
