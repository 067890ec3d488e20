"""ROS-free checks of what keeps a run trustworthy: the stream record, the CDR header
reader, the launcher's options and run folders, and process-group stops (issue 8)."""

from __future__ import annotations

import errno
import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from scara_cell.recording import ForeignMessageError, RunRecord

START, DT, N = 5_000_000_000, 1_000_000, 4


def _full_run(rec: RunRecord) -> None:
    for n in range(N):
        t = START + n * DT
        rec.add("/joint_states", t, "s-1", b"js")
        rec.add("/clock", t, "", b"c")
        rec.add("/reference", t, "", b"r")
        if n < N - 1:
            rec.add("/joint_torque_cmd", t, "s-1", b"u")


def test_run_record_accepts_exactly_one_run():
    rec = RunRecord("s-1", START, DT, N)
    rec.add("/joint_states", START - DT, "", b"idle")  # held state between runs: ignored
    assert not rec.complete()
    _full_run(rec)
    assert rec.complete() and rec.ignored == 1
    assert [t for t, _ in rec.messages["/clock"]] == [START + n * DT for n in range(N)]
    assert rec.counts() == ("/joint_states 4/4, /clock 4/4, /reference 4/4, "
                            "/joint_torque_cmd 3/3")


@pytest.mark.parametrize("topic,stamp,frame,message", [
    ("/joint_states", START, "s-0", "/joint_states: a message of run 's-0' during run 's-1'"),
    ("/joint_torque_cmd", START, "", "/joint_torque_cmd: a message of run '' during run"),
    ("/joint_states", START + DT, "s-1", "sample 0 stamped 5001000000 ns, expected "
     "5000000000 ns: a duplicate, a gap or another publisher"),
    ("/reference", START - DT, "", "/reference: sample 0 stamped 4999000000 ns"),
])
def test_run_record_refuses_foreign_messages(topic, stamp, frame, message):
    rec = RunRecord("s-1", START, DT, N)
    with pytest.raises(ForeignMessageError, match=message.replace("(", r"\(")):
        rec.add(topic, stamp, frame, b"x")


def test_run_record_refuses_a_message_after_the_end():
    rec = RunRecord("s-1", START, DT, N)
    _full_run(rec)
    with pytest.raises(ForeignMessageError, match=r"/joint_torque_cmd: message 4 of a "
                       r"4-sample run \(stamp 5003000000 ns\): a duplicate"):
        rec.add("/joint_torque_cmd", START + 3 * DT, "s-1", b"u")


def test_run_record_needs_a_real_run():
    with pytest.raises(ValueError, match="at least 2 samples and dt > 0, got 1 samples"):
        RunRecord("s-1", START, DT, 1)


# -- launcher options -----------------------------------------------------------------
def _cell(argv, env=None, capsys=None):
    from scara_cell import cell

    old = dict(os.environ)
    try:
        os.environ.update(env or {})
        return cell.main(argv)
    finally:
        os.environ.clear()
        os.environ.update(old)
        signal.signal(signal.SIGINT, signal.default_int_handler)
        signal.signal(signal.SIGTERM, signal.SIG_DFL)


@pytest.mark.parametrize("text", ["abc", "-1", "233", "1.5"])
def test_domain_id_refused_with_its_value(text):
    from scara_cell.domains import domain_id
    from scara_cell.processes import CellLaunchError

    with pytest.raises(CellLaunchError, match=f"ROS_DOMAIN_ID='{text}' is not a number "
                       "from 0 to 232"):
        domain_id({"ROS_DOMAIN_ID": text})
    assert domain_id({}) == 0 and domain_id({"ROS_DOMAIN_ID": "232"}) == 232


@pytest.mark.parametrize("argv,message", [
    (["run", "--set", "friction.viscous"], "--set expects NAME=VALUE, got 'friction.viscous'"),
    (["run", "--set", "path.duration=[1, "], "--set path.duration: '\\[1, ' is not a YAML"),
    (["run", "--set", "frobnicate.x=1"], "unknown parameter 'frobnicate.x' \\(no node of the "
     "cell has 'frobnicate' parameters\\)"),
    (["run", "--controller", "bogus"], "controller"),
    (["run", "--iterations", "0"], "--iterations must be at least 1, got 0"),
    (["run", "--single-process", "--realtime"], "--single-process runs lockstep only"),
    (["replay", "/nonexistent/bag", "--rate", "0"], "--rate must be positive, got 0.0"),
])
def test_bad_options_exit_2_before_anything_starts(argv, message, capsys, tmp_path):
    rc = _cell(argv + (["--out", str(tmp_path / "o")] if argv[0] == "run" else []),
               {"ROS_DOMAIN_ID": "3"})
    err = capsys.readouterr().err
    assert rc == 2, err
    assert re.search(message, err), err
    assert not (tmp_path / "o").exists()  # refused before the run folder was made


def test_option_without_value_is_a_usage_error(capsys):
    with pytest.raises(SystemExit) as exc:
        _cell(["run", "--iterations"])
    assert exc.value.code == 2
    assert "argument --iterations: expected one argument" in capsys.readouterr().err


def test_bad_domain_refused_by_the_launcher(capsys, tmp_path):
    assert _cell(["run", "--out", str(tmp_path / "o")], {"ROS_DOMAIN_ID": "abc"}) == 2
    assert "ROS_DOMAIN_ID='abc' is not a number from 0 to 232" in capsys.readouterr().err


def test_run_folder_reuse_refused_unless_forced(tmp_path):
    from scara_cell.processes import CellLaunchError
    from scara_cell.run_folder import prepare_run_dir

    run = tmp_path / "a run"
    (run / "bags").mkdir(parents=True)
    (run / "summary.json").write_text("{}")
    with pytest.raises(CellLaunchError, match="exists and is not empty: choose another "
                       "folder, or --force to replace that run"):
        prepare_run_dir(str(run), force=False)
    assert prepare_run_dir(str(run), force=True) == run and not any(run.iterdir())
    other = tmp_path / "home"
    (other / "thesis.tex").parent.mkdir()
    (other / "thesis.tex").write_text("precious")
    with pytest.raises(CellLaunchError, match="does not look like a run folder"):
        prepare_run_dir(str(other), force=True)
    assert (other / "thesis.tex").read_text() == "precious"
    a, b = prepare_run_dir(None, False), prepare_run_dir(None, False)
    try:
        assert a != b and a.is_dir() and b.is_dir()  # unique default names
    finally:
        a.rmdir()
        b.rmdir()


def test_truncated_bag_refused_by_replay(tmp_path, capsys):
    from scara_cell.bag import BagWriter

    bag = tmp_path / "bags" / "iteration_01"
    with BagWriter(bag) as w:
        w.add_topic("/clock", "rosgraph_msgs/msg/Clock")
        for k in range(50):
            w.write("/clock", k * 1_000_000, b"\x00\x01\x00\x00" + bytes(8))
    mcap = bag / "iteration_01.mcap"
    mcap.write_bytes(mcap.read_bytes()[: mcap.stat().st_size // 2])
    assert _cell(["replay", str(bag)], {"ROS_DOMAIN_ID": "3"}) == 2
    assert "is unreadable (truncated or damaged?)" in capsys.readouterr().err


# -- process groups ---------------------------------------------------------------------
WRAPPER = r"""
import signal, subprocess, sys
# ros2run's way: Popen the node, swallow KeyboardInterrupt, wait; forward nothing
child = subprocess.Popen([sys.executable, "-c", sys.argv[1]])
while child.returncode is None:
    try:
        child.communicate()
    except KeyboardInterrupt:
        pass
sys.exit(child.returncode)
"""
NODE = r"""
import signal, sys, time
signal.signal(signal.SIGINT, lambda s, f: sys.exit(130))
print("up", flush=True)
time.sleep(60)
"""


def test_stop_groups_reaches_the_node_behind_a_wrapper():
    """SIGINT to the group reaches a node behind a ros2run-like wrapper: no escalation,
    no orphan."""
    from scara_cell.processes import group_alive, stop_groups

    p = subprocess.Popen([sys.executable, "-c", WRAPPER, NODE], start_new_session=True,
                         stdout=subprocess.PIPE, text=True)
    assert p.stdout.readline().strip() == "up"
    info = stop_groups([p.pid], reap=p.poll)
    assert p.wait(5) == 130 and info["escalated"] == [] and not group_alive(p.pid)


def test_stop_groups_escalates_for_a_node_that_ignores_sigint():
    from scara_cell.processes import group_alive, stop_groups

    stubborn = "import signal,time; signal.signal(signal.SIGINT, signal.SIG_IGN); " \
               "print('up', flush=True); time.sleep(60)"
    p = subprocess.Popen([sys.executable, "-c", stubborn], start_new_session=True,
                         stdout=subprocess.PIPE, text=True)
    assert p.stdout.readline().strip() == "up"
    t0 = time.monotonic()
    info = stop_groups([p.pid], grace=0.3, reap=p.poll)
    assert info["escalated"] == ["SIGTERM"] and p.wait(5) == -signal.SIGTERM
    assert time.monotonic() - t0 < 0.3 + 2.0 and not group_alive(p.pid)


# -- results that survive -------------------------------------------------------------
def test_disk_full_names_the_iteration(monkeypatch, capsys, tmp_path):
    from scara_cell import coordinator_node

    class Full:
        k, out, reference = 4, tmp_path, None
        cfg = type("Cfg", (), {"serve": False})  # a one-shot coordinator
        saved: list = []

        def run_all(self):
            raise OSError(errno.ENOSPC, "No space left on device", str(tmp_path / "x.mcap"))

        def finish_failed(self, reason):
            self.saved.append(reason)
            return 1

    coord = Full()
    assert coordinator_node.spin(coord) == 1
    assert coord.saved == [f"disk full while writing iteration 4: No space left on device "
                           f"({tmp_path / 'x.mcap'})"]


def test_atomic_write_keeps_the_old_file_on_failure(tmp_path, monkeypatch):
    from scara_common import files

    target = tmp_path / "summary.json"
    files.atomic_write_text(target, json.dumps({"iterations": [1, 2, 3]}))

    def full(fd):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(files.os, "fsync", full)
    with pytest.raises(OSError, match="No space left"):
        files.atomic_write_text(target, json.dumps({"iterations": [1, 2, 3, 4]}))
    assert json.loads(target.read_text()) == {"iterations": [1, 2, 3]}
    assert [p.name for p in tmp_path.iterdir()] == ["summary.json"]  # no temporary left


def test_interrupted_coordinator_keeps_what_it_has(tmp_path, capsys):
    from scara_cell import coordinator_node

    class Coord:
        k, saved, server = 3, [], None  # not a serving cell

        def save_partial(self, status, reason):
            self.saved.append((status, reason))

    c = Coord()
    assert coordinator_node.interrupted(c, signal.SIGINT) == 130
    assert c.saved == [("interrupted", "SIGINT during iteration 3")]


SWALLOWED = r"""
import os, signal, sys, time
from scara_common.ros_io import Interrupted, check_interrupted, install_stop_handlers

install_stop_handlers()


class Obj:
    def __del__(self):  # where a raising handler's exception would be lost
        os.kill(os.getpid(), signal.SIGINT)
        time.sleep(0.05)


o = Obj()
del o
print("went on after the signal", flush=True)
try:
    check_interrupted()
except Interrupted as exc:
    sys.exit(128 + exc.signum)
"""


def test_a_stop_signal_is_never_lost():
    """The nodes' handler only records the signal (one raised from a handler is lost in a
    __del__, or becomes a SystemError inside rclpy's C++ callbacks: both seen); the loops'
    check_interrupted raises it where it is safe."""
    res = subprocess.run([sys.executable, "-c", SWALLOWED], capture_output=True, text=True,
                         timeout=30)
    assert "went on after the signal" in res.stdout, res.stderr
    assert res.returncode == 130 and "Traceback" not in res.stderr and \
        "Exception ignored" not in res.stderr, res.stderr


def test_a_group_of_only_zombies_is_not_alive():
    """A node that exited but was not reaped yet (its parent gone, a container's init slow to
    reap) must not hold up a stop until SIGTERM/SIGKILL."""
    from scara_cell.processes import group_alive

    p = subprocess.Popen(["true"], start_new_session=True)
    end = time.monotonic() + 5
    while time.monotonic() < end:  # wait for it to exit, without reaping it
        state = Path(f"/proc/{p.pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
        if state == "Z":
            break
        time.sleep(0.01)
    assert state == "Z" and not group_alive(p.pid)
    p.wait()
    assert not group_alive(p.pid)


def test_a_flood_on_a_hot_topic_does_not_starve_the_rest():
    """LeanLoop serves hot subscriptions first; a foreign publisher flooding one (another
    process, as fast as it can for 2 s) must not keep timers and other subscriptions
    waiting (a plant once waited 54 s for its planned path behind 100 Hz of commands)."""
    import rclpy
    from rclpy.signals import SignalHandlerOptions
    from std_msgs.msg import Empty

    from ros_helpers import new_domain, ros_env
    from scara_common.ros_io import STREAM_QOS, LeanLoop

    domain = new_domain()
    flood = subprocess.Popen([sys.executable, "-c", FLOOD], env=ros_env(domain),
                             stdout=subprocess.PIPE, text=True)
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=domain, signal_handler_options=SignalHandlerOptions.NO)
    try:
        node = rclpy.create_node("lean", context=ctx)
        loop = LeanLoop(node)
        hot, ticks = [], []
        loop.add_hot(Empty, "flood", hot.append, STREAM_QOS)
        node.create_timer(0.05, lambda: ticks.append(time.monotonic()))
        end = time.monotonic() + 20
        while not hot and time.monotonic() < end:
            loop.spin_once()
        ticks.clear()
        t0 = time.monotonic()
        while time.monotonic() - t0 < 1.0:
            loop.spin_once()
        assert len(hot) > 1000, len(hot)  # the flood was served, and was a flood
        assert len(ticks) >= 14, len(ticks)  # ~20 ticks of a 20 Hz timer in 1 s
        node.destroy_node()
    finally:
        ctx.try_shutdown()
        flood.kill()
        flood.wait()


FLOOD = r"""
import time, rclpy
from std_msgs.msg import Empty
from scara_common.ros_io import STREAM_QOS
rclpy.init()
node = rclpy.create_node("flood")
pub = node.create_publisher(Empty, "flood", STREAM_QOS)
end = time.monotonic() + 30
while time.monotonic() < end:
    for _ in range(50):
        pub.publish(Empty())
    time.sleep(0.001)
"""


def test_a_stale_claim_is_taken_over_and_a_live_one_refused(tmp_path, monkeypatch):
    """A record left by a crash (its processes gone) never blocks a domain; one whose
    processes live does, naming them; release removes only our own record."""
    from scara_cell import domains
    from scara_cell.domains import DomainClaim
    from scara_cell.processes import CellLaunchError

    monkeypatch.setattr(domains, "registry_dir", lambda: tmp_path)
    monkeypatch.setattr(domains, "cell_nodes_on", lambda domain, wait, namespace="": [])
    dead = subprocess.Popen(["true"])
    dead.wait()
    stale = DomainClaim(7)
    stale.path.write_text(json.dumps({"kind": "start_cell", "where": "old", "launcher": 0,
                                      "pgids": [dead.pid]}))
    claim = DomainClaim(7).claim("start_cell", "here")
    assert claim.read()["launcher"] == os.getpid()
    live = subprocess.Popen(["sleep", "30"], start_new_session=True)
    try:
        claim.add(live.pid)
        claim.detach()  # as start_cell.sh leaves it
        with pytest.raises(CellLaunchError, match=r"ROS_DOMAIN_ID=7 is in use by a cell "
                           r"started here \(start_cell: here\): scripts/stop_cell.sh"):
            DomainClaim(7).claim("start_cell", "there")
    finally:
        live.kill()
        live.wait()
    DomainClaim(7).claim("start_cell", "there").release()
    assert not claim.path.exists()


def test_a_cell_on_the_graph_is_refused(tmp_path, monkeypatch):
    from scara_cell import domains
    from scara_cell.domains import DomainClaim
    from scara_cell.processes import CellLaunchError

    monkeypatch.setattr(domains, "registry_dir", lambda: tmp_path)
    monkeypatch.setattr(domains, "cell_nodes_on", lambda domain, wait, namespace="": ["/plant"])
    checked = []
    with pytest.raises(CellLaunchError, match=r"ROS_DOMAIN_ID=8 already has a cell "
                       r"\(/plant\): stop it, or use another ROS_DOMAIN_ID"):
        DomainClaim(8).claim("run_experiment", "here", meanwhile=lambda: checked.append(1))
    assert checked == [1] and not DomainClaim(8).path.exists()


def test_nodes_get_the_cell_dds_profile_unless_the_user_has_one(tmp_path):
    import xml.etree.ElementTree as ET

    from scara_cell.processes import node_env

    env = node_env({"PATH": "/bin"})
    profile = Path(env["FASTRTPS_DEFAULT_PROFILES_FILE"])
    ns = {"f": "http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles"}
    lease = ET.parse(profile).getroot().find(".//f:leaseAnnouncement", ns)
    assert int(lease.find("f:sec", ns).text) == 0
    assert int(lease.find("f:nanosec", ns).text) == 250_000_000
    mine = {"PATH": "/bin", "FASTDDS_DEFAULT_PROFILES_FILE": str(tmp_path / "mine.xml")}
    assert node_env(mine) == mine
    other = {"PATH": "/bin", "RMW_IMPLEMENTATION": "rmw_cyclonedds_cpp"}
    assert node_env(other) == other


def test_a_claim_naming_a_reused_pid_is_stale(tmp_path, monkeypatch):
    """The record's launcher pid now belongs to another program: not a cell, not in use."""
    from scara_cell import domains
    from scara_cell.domains import DomainClaim

    monkeypatch.setattr(domains, "registry_dir", lambda: tmp_path)
    monkeypatch.setattr(domains, "cell_nodes_on", lambda domain, wait, namespace="": [])
    other = subprocess.Popen(["sleep", "30"])
    try:
        DomainClaim(9).path.write_text(json.dumps({"kind": "run_experiment", "where": "x",
                                                   "launcher": other.pid, "pgids": []}))
        DomainClaim(9).claim("run_experiment", "here").release()
    finally:
        other.kill()
        other.wait()


def test_a_runs_params_folder_reproduces_its_overrides(tmp_path):
    """--params <run>/params: the copy keeps that run's --set values, new ones win, and the
    nodes' layered parameters are the first run's (independently: the flat overrides)."""
    from scara_control.overrides import node_params, read_overrides, write_run_params

    src = Path(__file__).resolve().parents[1] / "params"
    first = tmp_path / "first"
    write_run_params(src, first, {"friction.viscous": 0.06, "path.duration": 0.3})
    again = tmp_path / "again"
    write_run_params(first, again, {"path.duration": 0.4})
    assert read_overrides(again) == {"friction.viscous": 0.06, "path.duration": 0.4}
    assert node_params(again, "plant")["friction.viscous"] == 0.06
    assert node_params(again, "trajectory")["path.duration"] == 0.4


def test_run_record_ignores_the_plants_idle_clock_only():
    """The plant's idle /clock is its held time: before the run's start, or the last
    sample's stamp again once the run is in; a repeated tick during the run is refused."""
    rec = RunRecord("s-1", START, DT, N)
    rec.add("/clock", START - DT, "", b"idle")
    _full_run(rec)
    rec.add("/clock", START + (N - 1) * DT, "", b"idle")
    assert rec.complete() and rec.ignored == 2
    with pytest.raises(ForeignMessageError, match=r"/clock: message 5 of a 4-sample run"):
        rec.add("/clock", START + N * DT, "", b"x")
    rec = RunRecord("s-1", START, DT, N)
    rec.add("/clock", START, "", b"c")
    with pytest.raises(ForeignMessageError, match=r"/clock: sample 1 stamped 5000000000 ns, "
                       r"expected 5001000000 ns"):
        rec.add("/clock", START, "", b"c")
