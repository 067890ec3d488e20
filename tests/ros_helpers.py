"""Helpers of the launch-free ROS tests: domains, node processes, a private probe node."""

from __future__ import annotations

import itertools
import os
import signal
import subprocess
import time
from pathlib import Path
from typing import Any, Callable

REPO = Path(__file__).resolve().parents[1]
INSTALL = REPO / "ros_ws" / "install"
PARAMS = REPO / "params"
_domains = itertools.count(40 + (os.getpid() % 6) * 10)  # 40..99, one per test


def new_domain() -> int:
    d = next(_domains)
    return 40 + (d - 40) % 60


def ros_env(domain: int) -> dict[str, str]:
    env = dict(os.environ)
    env.update(ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
               PYTHONUNBUFFERED="1")
    return env


def exe(pkg: str, name: str) -> str:
    path = INSTALL / pkg / "lib" / pkg / name
    if not path.is_file():
        raise FileNotFoundError(f"{path} missing: run scripts/build_ws.sh")
    return str(path)


def node_args(node: str, params: Path = PARAMS) -> list[str]:
    files = {"plant": ["robot", "plant", "scenario"], "trajectory": ["robot", "trajectory"],
             "controller": ["controller"], "coordinator": ["coordinator"]}[node]
    out = ["--ros-args"]
    for f in files:
        out += ["--params-file", str(params / f"{f}.yaml")]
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
    """plant, trajectory and controller processes on one domain."""

    def __init__(self, domain: int, logdir: Path, params: Path = PARAMS,
                 extra: dict[str, list[str]] | None = None) -> None:
        self.domain, self.env = domain, ros_env(domain)
        logdir.mkdir(parents=True, exist_ok=True)
        pkgs = {"plant": "scara_sim", "trajectory": "scara_traj", "controller": "scara_control"}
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
