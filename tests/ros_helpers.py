"""Helpers of the launch-free ROS tests: domains, node processes, a private probe node."""

from __future__ import annotations

import functools
import os
import signal
import subprocess
import time
from pathlib import Path
from typing import Any, Callable

REPO = Path(__file__).resolve().parents[1]
INSTALL = REPO / "ros_ws" / "install"
PARAMS = REPO / "params"
FAKE_ROS2_BIN = Path(__file__).resolve().parent / "bin"  # tests/bin/ros2: ros2run's double
_held: dict[int, Any] = {}  # domain -> its DomainLease


def new_domain() -> int:
    """A ROS_DOMAIN_ID of SCARA_TEST_DOMAINS (default 40-99; scara_cell.domain_leases)
    that no other test, suite, fault drill or benchmark holds and that has no participant
    on this machine; freed after the test (conftest's release_domains), or at exit for a
    module fixture's."""
    from scara_cell.domain_leases import lease_domain

    lease = lease_domain(avoid=tuple(_held))
    _held[lease.domain] = lease
    return lease.domain


def release_domains(keep: set[int]) -> None:
    """Free every domain this process leased, except those in `keep`."""
    for d in [d for d in _held if d not in keep]:
        _held.pop(d).release()


def held_domains() -> set[int]:
    return set(_held)


def domain_pids(domain: int) -> dict[int, str]:
    """Live processes (zombies aside) whose environment sets ROS_DOMAIN_ID=`domain`: a
    test's launcher, `ros2 run` wrappers and nodes, whoever their parent is now."""
    key = f"ROS_DOMAIN_ID={domain}".encode()
    out = {}
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit() or int(entry.name) == os.getpid():
            continue
        try:
            stat = (entry / "stat").read_text()
            if stat[stat.rfind(")") + 2] == "Z" or key not in (
                    entry / "environ").read_bytes().split(b"\0"):
                continue
            out[int(entry.name)] = (entry / "cmdline").read_bytes().replace(
                b"\0", b" ").decode(errors="replace").strip()
        except OSError:
            continue
    return out


def udp_sockets(pids) -> list[tuple[int, str]]:
    """(pid, 'address:port') of every UDP socket the processes `pids` hold."""
    from scara_cell.domain_leases import udp_table

    table = {inode: f"{ip}:{port}" for inode, (ip, port) in udp_table().items()}
    out = []
    for pid in pids:
        try:
            fds = list(Path(f"/proc/{pid}/fd").iterdir())
        except OSError:
            continue
        for fd in fds:
            try:
                link = os.readlink(fd)
            except OSError:
                continue
            if link.startswith("socket:[") and int(link[8:-1]) in table:
                out.append((pid, table[int(link[8:-1])]))
    return sorted(out)


def shm_files(pids) -> set[str]:
    """The /dev/shm files the processes `pids` have mapped or open."""
    out = set()
    for pid in pids:
        try:
            maps = Path(f"/proc/{pid}/maps").read_text()
            links = [os.readlink(fd) for fd in Path(f"/proc/{pid}/fd").iterdir()]
        except OSError:
            continue
        for ln in [*maps.splitlines(), *links]:
            i = ln.find("/dev/shm/")
            if i >= 0:
                out.add(ln[i + 9:].split()[0])
    return out


class ShmWatch:
    """The Fast DDS /dev/shm files of one domain's processes, sampled every 50 ms while
    they run, so that a leak check counts only the test's own files: `leaked()` gives those
    that still exist once the processes are gone, that no live process uses and that were
    not there before. Port files
    (fastrtps_port<N>...) count only for a port N of the domain's RTPS range: others (the
    7000 + participant-index ones) are shared by every domain on the machine."""

    def __init__(self, domain: int) -> None:
        import threading

        self.domain, self.seen, self._stop = domain, set(), threading.Event()
        # what is there before: an earlier run's files of a reused domain (a kill -9 test
        # leaves its port files; this test's processes then map them again) are not ours
        self.before = {f.name for f in Path("/dev/shm").iterdir() if self._ours(f.name)}
        self._thread = threading.Thread(target=self._sample, daemon=True)
        self._thread.start()

    def _ours(self, name: str) -> bool:
        import re

        port = re.match(r"(?:sem\.)?fastrtps_port(\d+)", name)
        from scara_cell.domain_leases import rtps_ports

        return name.startswith(("fastrtps_", "sem.fastrtps_")) and (
            port is None or int(port.group(1)) in rtps_ports(self.domain))

    def _sample(self) -> None:
        while not self._stop.wait(0.05):
            self.seen |= {f for f in shm_files(domain_pids(self.domain)) if self._ours(f)}

    def leaked(self, timeout: float = 10.0) -> set[str]:
        self._stop.set()
        self._thread.join()
        wait_for(lambda: not domain_pids(self.domain), timeout, what="the domain's processes")
        left = {f for f in self.seen - self.before if (Path("/dev/shm") / f).exists()}
        if not left:
            return set()
        return left - shm_files(int(p.name) for p in Path("/proc").iterdir()
                                if p.name.isdigit())


@functools.cache
def _sourced_env() -> tuple[tuple[str, str], ...]:
    """The environment after sourcing ros_ws/install/local_setup.bash (the ament index)."""
    out = subprocess.run(["bash", "-c", f"source '{INSTALL}/local_setup.bash' && env -0"],
                         capture_output=True, check=True).stdout.decode()
    pairs = (kv.split("=", 1) for kv in out.split("\0") if "=" in kv)
    return tuple((k, v) for k, v in pairs)


def ros_env(domain: int, ros2: bool = False) -> dict[str, str]:
    """A user's shell on `domain`: workspace sourced, localhost discovery; with `ros2`,
    tests/bin (the ros2run double) first on PATH, so the scripts go through `ros2 run`."""
    env = dict(_sourced_env())
    env.update(ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
               PYTHONUNBUFFERED="1", MPLBACKEND="Agg")
    path = [p for p in env.get("PATH", "").split(os.pathsep) if p != str(FAKE_ROS2_BIN)]
    env["PATH"] = os.pathsep.join(([str(FAKE_ROS2_BIN)] if ros2 else []) + path)
    from scara_cell.processes import node_env

    return node_env(env)  # the cell's DDS profile, as the launcher gives its nodes


def exe(pkg: str, name: str) -> str:
    path = INSTALL / pkg / "lib" / pkg / name
    if not path.is_file():
        raise FileNotFoundError(f"{path} missing: run scripts/build_ws.sh")
    return str(path)


def node_args(node: str, params: Path = PARAMS) -> list[str]:
    from scara_control.overrides import ros_args

    out = ros_args(params, node)
    if node == "coordinator":
        out += ["-p", f"params_dir:={params}"]
    return out


class Proc:
    """One node process with its output in a log file."""

    def __init__(self, cmd: list[str], env: dict[str, str], log: Path) -> None:
        self.log = log
        self._fh = open(log, "w")
        self.p = subprocess.Popen(cmd, env=env, stdout=self._fh, stderr=subprocess.STDOUT,
                                  start_new_session=True)

    def text(self) -> str:
        if not self._fh.closed:
            self._fh.flush()
        return self.log.read_text()

    def stop(self, sig: int = signal.SIGINT, timeout: float = 5.0) -> int | None:
        if self.p.poll() is None:
            self.p.send_signal(sig)
            try:
                self.p.wait(timeout)
            except subprocess.TimeoutExpired:
                self.p.kill()
                self.p.wait(5)
        self._fh.close()
        return self.p.returncode


class Cell:
    """plant, trajectory and controller processes on one domain (and the viewer with
    `viewer`)."""

    def __init__(self, domain: int, logdir: Path, params: Path = PARAMS,
                 extra: dict[str, list[str]] | None = None, viewer: bool = False) -> None:
        self.domain, self.env = domain, ros_env(domain)
        logdir.mkdir(parents=True, exist_ok=True)
        pkgs = {"plant": "scara_sim", "trajectory": "scara_traj", "controller": "scara_cell"}
        if viewer:
            pkgs["viewer"] = "scara_sim"
        self.procs = {
            n: Proc([exe(pkg, n), *node_args(n, params), *(extra or {}).get(n, [])],
                    self.env, logdir / f"{n}.log")
            for n, pkg in pkgs.items()}

    def stop(self) -> None:
        for p in self.procs.values():
            p.stop()


def coordinator_cmd(out: Path, iterations: int, params: Path = PARAMS,
                    extra: list[str] | None = None) -> list[str]:
    return [exe("scara_cell", "coordinator"), *node_args("coordinator", params),
            "-p", f"iterations:={iterations}", "-p", f"out_dir:={out}", *(extra or [])]


def wait_for(pred: Callable[[], bool], timeout: float, spin: Callable[[], Any] | None = None,
             what: str = "condition") -> None:
    """Spin/poll until pred() is true; TimeoutError naming `what` after `timeout` s."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if pred():
            return
        if spin is not None:
            spin()
        else:
            time.sleep(0.01)
    raise TimeoutError(f"timed out after {timeout} s waiting for {what}")


class Probe:
    """A node of the test process in its own Context (so tests never share rclpy state)."""

    def __init__(self, domain: int, name: str = "probe") -> None:
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.signals import SignalHandlerOptions

        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain,
                   signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node(name, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)

    def spin(self, timeout: float = 0.01) -> None:
        self.executor.spin_once(timeout_sec=timeout)

    def wait_for(self, pred: Callable[[], bool], timeout: float, what: str = "condition"
                 ) -> None:
        wait_for(pred, timeout, self.spin, what)

    def call(self, srv_type: Any, name: str, request: Any = None, timeout: float = 10.0
             ) -> Any:
        client = self.node.create_client(srv_type, name)
        try:
            self.wait_for(client.service_is_ready, timeout, f"service {name}")
            fut = client.call_async(request if request is not None else srv_type.Request())
            self.executor.spin_until_future_complete(fut, timeout_sec=timeout)
            if not fut.done():
                raise TimeoutError(f"no answer from {name} in {timeout} s")
            return fut.result()
        finally:
            self.node.destroy_client(client)

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        self.context.try_shutdown()


def lifecycle_state(probe: Probe, node: str) -> str:
    from lifecycle_msgs.srv import GetState

    return probe.call(GetState, f"/{node}/get_state").current_state.label


def change_state(probe: Probe, node: str, label: str) -> bool:
    """`ros2 lifecycle set /node label` through rclpy: whether the transition succeeded."""
    from lifecycle_msgs.msg import Transition
    from lifecycle_msgs.srv import ChangeState

    ids = {"configure": Transition.TRANSITION_CONFIGURE,
           "activate": Transition.TRANSITION_ACTIVATE,
           "deactivate": Transition.TRANSITION_DEACTIVATE,
           "cleanup": Transition.TRANSITION_CLEANUP}
    req = ChangeState.Request(transition=Transition(id=ids[label], label=label))
    return probe.call(ChangeState, f"/{node}/change_state", req).success


def activate(probe: Probe, node: str, timeout: float = 30.0) -> None:
    """What the coordinator does before a run: configure (retried until the node has the
    planned path), then activate."""
    end = time.monotonic() + timeout
    while (state := lifecycle_state(probe, node)) == "unconfigured":
        if change_state(probe, node, "configure"):
            break
        if time.monotonic() > end:
            raise TimeoutError(f"/{node} not configured in {timeout} s")
        time.sleep(0.1)
    if lifecycle_state(probe, node) != "active":
        assert change_state(probe, node, "activate"), node
