"""Helpers of the launch-free ROS tests: domains, node processes, a private probe node."""

from __future__ import annotations

import fcntl
import functools
import os
import random
import signal
import subprocess
import tempfile
import time
from pathlib import Path
from typing import IO, Any, Callable

REPO = Path(__file__).resolve().parents[1]
INSTALL = REPO / "ros_ws" / "install"
PARAMS = REPO / "params"
FAKE_ROS2_BIN = Path(__file__).resolve().parent / "bin"  # tests/bin/ros2: ros2run's double
DOMAINS = range(40, 100)
_LOCKS = Path(tempfile.gettempdir()) / "scara-test-domains"
_held: dict[int, IO[str]] = {}


def new_domain() -> int:
    """A ROS_DOMAIN_ID no other test (of this or a concurrent suite) holds: each domain is
    an flock'ed file under /tmp, held until this process ends; a domain is never handed out
    twice in one process."""
    _LOCKS.mkdir(exist_ok=True)
    start = random.randrange(len(DOMAINS))
    for i in range(len(DOMAINS)):
        d = DOMAINS[(start + i) % len(DOMAINS)]
        if d in _held:
            continue
        fh = open(_LOCKS / f"{d}.lock", "w")
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            fh.close()
            continue
        _held[d] = fh
        return d
    raise RuntimeError(f"every test domain {DOMAINS.start}..{DOMAINS.stop - 1} is in use")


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
    from scara_control.processes import node_env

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
        pkgs = {"plant": "scara_sim", "trajectory": "scara_traj", "controller": "scara_control"}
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
    return [exe("scara_control", "coordinator"), *node_args("coordinator", params),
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
