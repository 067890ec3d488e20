"""The cell's life cycle and its neighbours (issue 19): a cell that dies with its launcher
(kill -9, SIGHUP), claims that cannot be hijacked, sockets on loopback only, and test
domains from one setting (SCARA_TEST_DOMAINS).

The cell runs through the user's scripts and `ros2 run` (tests/bin/ros2, ros2run's
double: it passes its stdin on and forwards no signal).
"""

from __future__ import annotations

import ipaddress
import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from ros_helpers import (REPO, ShmWatch, domain_pids, new_domain, ros_env, shm_files,
                         udp_sockets, wait_for)

pytestmark = pytest.mark.timeout(240)
SCRIPTS = REPO / "scripts"


def _start(out: Path, domain: int, iterations: int, env: dict[str, str] | None = None
           ) -> subprocess.Popen:
    """run_experiment.sh as from a terminal: a process group of its own."""
    return subprocess.Popen([str(SCRIPTS / "run_experiment.sh"), "--iterations",
                             str(iterations), "--out", str(out)],
                            env=env or ros_env(domain, ros2=True), stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, start_new_session=True)


def _until_line(p: subprocess.Popen, prefix: str) -> list[str]:
    lines = []
    for line in p.stdout:
        lines.append(line)
        if line.startswith(prefix):
            return lines
    pytest.fail(f"no line {prefix!r}:\n" + "".join(lines))


def _launcher_pid(p: subprocess.Popen) -> int:
    """The `python -m scara_cell.cell` process (run_experiment.sh execs into it)."""
    cmd = Path(f"/proc/{p.pid}/cmdline").read_bytes()
    assert b"scara_cell.cell" in cmd, cmd
    return p.pid


# -- item 4: the cell dies with its launcher -----------------------------------------------
@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGHUP], ids=["kill-9", "SIGHUP"])
def test_the_cell_dies_with_its_launcher_and_says_so(tmp_path, sig):
    """The launcher killed after iteration 1 of 4: every node and `ros2 run` wrapper stops
    (measured 0.7-1.5 s after the kill), the coordinator finalises summary.json as failed
    naming the launcher, and the next run on the domain starts."""
    domain = new_domain()
    out = tmp_path / "run"
    p = _start(out, domain, 4)
    _until_line(p, "iteration  1/")
    launcher = _launcher_pid(p)
    cell = domain_pids(domain)
    assert len(cell) == 11, cell  # launcher, 5 wrappers, 5 nodes
    os.kill(launcher, sig)
    t0 = time.monotonic()
    p.wait(10)
    wait_for(lambda: not domain_pids(domain), 20, what="the cell's processes")
    print(f"cell gone {time.monotonic() - t0:.2f} s after {sig.name}")
    doc = json.loads((out / "summary.json").read_text())
    assert doc["status"] == "failed" and doc["complete"] is False, doc.get("status")
    assert doc["failed"].startswith(f"the launcher (pid {launcher}) is gone during "
                                    "iteration "), doc["failed"]
    assert 1 <= len(doc["iterations"]) < 4
    log = (out / "logs" / "coordinator.log").read_text()
    assert f"[coordinator] error: the launcher (pid {launcher}) is gone" in log, log
    assert "Traceback" not in log
    # the domain is free again: its claim names a dead launcher, cleaned and said so
    res = subprocess.run([str(SCRIPTS / "stop_cell.sh")], env=ros_env(domain, ros2=True),
                         capture_output=True, text=True, timeout=60)
    assert res.returncode == 0, res.stderr
    assert (f"ROS_DOMAIN_ID={domain}: cleaned up after a dead launcher (pid {launcher}, "
            f"run_experiment: {out}): removed its claim") in res.stdout, res.stdout


def test_stop_cell_and_the_next_run_clean_up_after_a_dead_launcher(tmp_path, monkeypatch):
    """What an old launcher left (its nodes alive, summary running): stop_cell.sh stops the
    nodes' groups and marks the summary failed; a claim by the next run does the same."""
    from scara_cell import domains
    from scara_cell.domains import DomainClaim

    monkeypatch.setenv("XDG_RUNTIME_DIR", str(tmp_path))
    monkeypatch.setattr(domains, "cell_nodes_on", lambda domain, wait, namespace="": [])
    dead = subprocess.Popen(["true"])
    dead.wait()
    for how in ("stop_cell", "run_experiment"):
        out = tmp_path / how
        out.mkdir()
        (out / "summary.json").write_text(json.dumps({"status": "running", "iterations": []}))
        nodes = [subprocess.Popen(["sleep", "60"], start_new_session=True) for _ in range(2)]
        claim = DomainClaim(5)
        claim.doc = {"kind": "run_experiment", "where": str(out), "launcher": dead.pid,
                     "pgids": []}
        for n in nodes:
            claim.add(n.pid)
        if how == "stop_cell":
            env = {**ros_env(5), "XDG_RUNTIME_DIR": str(tmp_path)}
            res = subprocess.run([sys.executable, "-m", "scara_cell.cell", "stop"],
                                 env=env, capture_output=True, text=True, timeout=60)
            said = res.stdout
            assert res.returncode == 0, res.stderr
        else:
            import contextlib
            import io

            err = io.StringIO()
            with contextlib.redirect_stderr(err):
                DomainClaim(5).claim("run_experiment", "new").release()
            said = err.getvalue()
        assert (f"ROS_DOMAIN_ID=5: cleaned up after a dead launcher (pid {dead.pid}, "
                f"run_experiment: {out}): stopped 2 node process group(s) in ") in said, said
        assert f"marked {out / 'summary.json'} failed; removed its claim" in said, said
        assert [n.wait(5) for n in nodes] == [-signal.SIGINT] * 2
        doc = json.loads((out / "summary.json").read_text())
        assert doc["status"] == "failed"
        assert doc["failed"] == f"the launcher (pid {dead.pid}) died; cleaned up by {how}"


def test_a_live_launchers_run_is_still_refused(tmp_path, monkeypatch):
    """Recovery never touches a run whose launcher lives: the next run and stop_cell.sh
    refuse it, and its node is left alone."""
    from scara_cell import domains
    from scara_cell.domains import DomainClaim
    from scara_cell.processes import CellLaunchError

    monkeypatch.setenv("XDG_RUNTIME_DIR", str(tmp_path))
    monkeypatch.setattr(domains, "cell_nodes_on", lambda domain, wait, namespace="": [])
    launcher = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)",
                                 "scara_cell.cell"])
    node = subprocess.Popen(["sleep", "60"], start_new_session=True)
    try:
        held = DomainClaim(6)
        held.doc = {"kind": "run_experiment", "where": "mine", "launcher": launcher.pid,
                    "pgids": []}
        held.add(node.pid)
        with pytest.raises(CellLaunchError, match=r"^ROS_DOMAIN_ID=6 is in use by a cell "
                           r"started here \(run_experiment: mine\): wait for it or stop it"):
            DomainClaim(6).claim("run_experiment", "other")
        env = {**ros_env(6), "XDG_RUNTIME_DIR": str(tmp_path)}
        res = subprocess.run([sys.executable, "-m", "scara_cell.cell", "stop"], env=env,
                             capture_output=True, text=True, timeout=60)
        assert res.returncode == 2
        assert ("[stop_cell] error: ROS_DOMAIN_ID=6 runs a run_experiment (mine), not a "
                "started cell: stop that instead") in res.stderr, res.stderr
        assert node.poll() is None and held.read()["launcher"] == launcher.pid
    finally:
        for p in (launcher, node):
            p.kill()
            p.wait()


# -- item 5: claims that cannot be hijacked -------------------------------------------------
def test_claim_directory_is_private_and_checked(tmp_path, monkeypatch):
    from scara_cell.domains import DomainClaim, registry_dir
    from scara_cell.processes import CellLaunchError

    monkeypatch.delenv("XDG_RUNTIME_DIR", raising=False)
    monkeypatch.setenv("TMPDIR", str(tmp_path))
    import tempfile

    monkeypatch.setattr(tempfile, "tempdir", None)
    assert registry_dir() == tmp_path / f"scara-claims-{os.getuid()}"
    monkeypatch.setenv("XDG_RUNTIME_DIR", str(tmp_path / "run"))
    (tmp_path / "run").mkdir(mode=0o700)
    folder = tmp_path / "run" / "scara-claims"
    assert registry_dir() == folder
    claim = DomainClaim(3)
    with claim.locked():
        pass
    assert (folder.stat().st_mode & 0o777) == 0o700
    folder.chmod(0o755)  # made by someone, or an old launcher
    with pytest.raises(CellLaunchError, match=r"^claim directory .*scara-claims has mode "
                       r"0755, open to other users: refused \(chmod 700 it, or remove it"):
        claim.claim("run_experiment", "x")
    folder.chmod(0o700)
    if os.getuid() == 0:  # only root can give a folder away
        os.chown(folder, 4242, -1)  # another user made it first
        with pytest.raises(CellLaunchError, match=r"^claim directory .*scara-claims is "
                           rf"owned by uid 4242, not by you \(uid 0\): refused"):
            claim.claim("run_experiment", "x")
        os.chown(folder, 0, -1)
    os.rename(folder, tmp_path / "elsewhere")
    folder.symlink_to(tmp_path / "elsewhere")
    with pytest.raises(CellLaunchError, match=r"^claim directory .*scara-claims is a "
                       r"symlink: refused"):
        claim.claim("run_experiment", "x")


def test_a_planted_lock_symlink_is_refused_and_its_target_untouched(tmp_path, monkeypatch):
    from scara_cell import domains
    from scara_cell.domains import DomainClaim
    from scara_cell.processes import CellLaunchError

    monkeypatch.setenv("XDG_RUNTIME_DIR", str(tmp_path))
    monkeypatch.setattr(domains, "cell_nodes_on", lambda domain, wait, namespace="": [])
    victim = tmp_path / "victim.txt"
    victim.write_text("precious\n")
    claim = DomainClaim(57)
    domains.private_dir(claim.path.parent)
    claim.path.with_suffix(".lock").symlink_to(victim)
    with pytest.raises(CellLaunchError, match=r"domain_57.lock is a symlink: refused"):
        claim.claim("run_experiment", "x")
    claim.path.with_suffix(".lock").unlink()
    claim.path.symlink_to(victim)  # a forged claim file
    assert claim.read() == {}
    claim.claim("run_experiment", "x").release()
    assert victim.read_text() == "precious\n"


RACER = textwrap.dedent("""
    import json, os, sys, time
    from scara_cell import domains
    from scara_cell.domains import DomainClaim
    domain, go = int(sys.argv[1]), float(sys.argv[2])
    time.sleep(max(0.0, go - time.time()))
    try:
        DomainClaim(domain).claim("run_experiment", str(os.getpid()), graph_wait=1.0)
    except ValueError as exc:
        print(json.dumps({"won": False, "why": str(exc)}), flush=True)
        sys.exit(0)
    print(json.dumps({"won": True}), flush=True)
    time.sleep(4)  # a launcher running its cell
""")


def test_two_racing_launchers_one_wins(tmp_path):
    """Two launchers claim one domain at the same instant: the flock lets exactly one
    through, the other is refused naming the winner (without it both win: each reads the
    empty record during its graph look)."""
    domain = new_domain()
    env = {**ros_env(domain), "XDG_RUNTIME_DIR": str(tmp_path)}
    go = time.time() + 3.0
    racers = [subprocess.Popen([sys.executable, "-c", RACER, str(domain), str(go),
                                "scara_cell.cell"],
                               env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                               text=True) for _ in range(2)]
    said = [json.loads(r.communicate(timeout=60)[0] or "{}") for r in racers]
    assert sorted(s.get("won") for s in said) == [False, True], said
    winner = racers[[s["won"] for s in said].index(True)].pid
    loser = next(s for s in said if not s["won"])
    assert loser["why"] == (f"ROS_DOMAIN_ID={domain} is in use by a cell started here "
                            f"(run_experiment: {winner}): wait for it or stop it, or use "
                            "another ROS_DOMAIN_ID"), loser


# -- item 6: loopback means loopback --------------------------------------------------------
def test_every_socket_of_a_running_cell_is_on_loopback(tmp_path):
    """With the default settings (ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST, no profile of the
    user's) each UDP socket of the cell's own processes is bound to 127.0.0.1, sampled
    while the run goes on; no Fast DDS shared-memory file of theirs is left after it."""
    domain = new_domain()
    env = ros_env(domain, ros2=True)
    assert Path(env["FASTRTPS_DEFAULT_PROFILES_FILE"]).name == "fastdds_cell.xml"
    shm = ShmWatch(domain)
    p = _start(tmp_path / "run", domain, 3, env)
    _until_line(p, "iteration  1/")
    socks: set[tuple[int, str]] = set()
    end = time.monotonic() + 1.0
    while time.monotonic() < end:
        socks |= set(udp_sockets(domain_pids(domain)))
        time.sleep(0.1)
    rest = p.communicate(timeout=120)[0]
    assert p.returncode == 0, rest
    nodes = {pid for pid, _ in socks}
    assert len(nodes) >= 5 and len(socks) >= 20, socks  # 5 participants, 5-6 sockets each
    outside = sorted(s for s in socks if not ipaddress.ip_address(
        s[1].rsplit(":", 1)[0].strip("[]")).is_loopback)
    assert outside == [], outside
    assert shm.leaked() == set()


def test_subnet_range_gives_the_network_profile():
    """The one option for a cell reachable from other machines."""
    from scara_cell.processes import node_env

    env = node_env({"PATH": "/bin", "ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET"})
    assert Path(env["FASTRTPS_DEFAULT_PROFILES_FILE"]).name == "fastdds_cell_network.xml"
    assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "SUBNET"
    env = node_env({"PATH": "/bin", "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"})
    assert Path(env["FASTRTPS_DEFAULT_PROFILES_FILE"]).name == "fastdds_cell.xml"
    assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "SYSTEM_DEFAULT"


# -- item 10: test domains from one setting -------------------------------------------------
def test_test_domains_come_from_one_setting(monkeypatch):
    from scara_cell.domain_leases import lease_domain, test_domains
    from scara_cell.processes import CellLaunchError

    monkeypatch.setenv("SCARA_TEST_DOMAINS", "120-121")
    assert test_domains() == range(120, 122)
    a = lease_domain()
    b = lease_domain()
    assert {a.domain, b.domain} == {120, 121}
    with pytest.raises(CellLaunchError, match=r"^no free ROS domain in SCARA_TEST_DOMAINS="
                       r"120-121: each is held by another test or has participants"):
        lease_domain()
    a.release()
    assert lease_domain().domain == a.domain  # freed, so taken again
    for bad in ("abc", "99-40", "200-240"):
        monkeypatch.setenv("SCARA_TEST_DOMAINS", bad)
        with pytest.raises(CellLaunchError, match=rf"^SCARA_TEST_DOMAINS='{bad}' is not a "
                           r"range FIRST-LAST of ROS domains within 0-232"):
            test_domains()


def test_a_domain_with_a_participant_is_never_leased(monkeypatch):
    """A participant of someone else (here: a plain rclpy context, default transports)
    on a domain of the range keeps that domain out of every lease."""
    from scara_cell.domain_leases import domain_ports_bound, lease_domain

    # two domains outside the suite's range whose RTPS ports (7400 + 250 d ...) lie below the
    # kernel's ephemeral ports (32768-60999 here): 123-124 sat inside them, and any process's
    # send socket bound there looked like a participant (seen in full runs, never alone)
    monkeypatch.setenv("SCARA_TEST_DOMAINS", "36-37")
    other = subprocess.Popen([sys.executable, "-c", textwrap.dedent("""
        import sys, time, rclpy
        rclpy.init(domain_id=36)
        node = rclpy.create_node("someone_else")
        print("up", flush=True)
        time.sleep(30)
    """)], env={k: v for k, v in os.environ.items() if "PROFILES_FILE" not in k},
        stdout=subprocess.PIPE, text=True)
    try:
        assert other.stdout.readline() == "up\n"
        assert domain_ports_bound(36) != []
        lease = lease_domain()
        assert lease.domain == 37
        lease.release()
    finally:
        other.kill()
        other.wait()


def test_the_leak_check_counts_only_its_own_domains_files(tmp_path):
    """ShmWatch (the suite's /dev/shm leak check): a node of the watched domain killed by
    SIGKILL leaves its Fast DDS files and they are reported; a node of other work on
    another domain, running on, is not counted."""
    from ros_helpers import exe, node_args

    mine, other = new_domain(), new_domain()
    watch = ShmWatch(mine)
    procs = {d: subprocess.Popen([exe("scara_sim", "plant"), *node_args("plant")],
                                 env=ros_env(d), stdout=subprocess.DEVNULL,
                                 stderr=subprocess.STDOUT) for d in (mine, other)}
    try:
        wait_for(lambda: len(watch.seen) >= 4 and len(shm_files([procs[other].pid])) >= 4,
                 60, what="both participants")
        theirs = {f for f in shm_files([procs[other].pid]) if f.startswith("fastrtps_")}
        assert not theirs & watch.seen
        procs[mine].kill()
        procs[mine].wait()
        leaked = watch.leaked()
        assert leaked and leaked <= watch.seen, leaked
        assert not leaked & theirs
        assert any(not f.startswith(("fastrtps_port", "sem.")) for f in leaked), leaked
    finally:
        for p in procs.values():
            if p.poll() is None:
                p.send_signal(signal.SIGINT)
                p.wait(10)
