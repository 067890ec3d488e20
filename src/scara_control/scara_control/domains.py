"""One cell per ROS domain: the domain id, what is on its graph, and this machine's claims."""

from __future__ import annotations

import fcntl
import json
import os
import tempfile
import threading
import time
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

from scara_control.processes import CELL_NODES, CellLaunchError, group_alive

READY_SERVICE = {"plant": "start", "trajectory": "reset", "controller": "learn",
                 "viewer": "clear_trail"}


def domain_id(env: Mapping[str, str] | None = None) -> int:
    """ROS_DOMAIN_ID as an int (0 when unset); CellLaunchError when it is not one."""
    text = (env if env is not None else os.environ).get("ROS_DOMAIN_ID", "") or "0"
    try:
        value = int(text)
    except ValueError:
        value = -1
    if not 0 <= value <= 232:
        raise CellLaunchError(f"ROS_DOMAIN_ID={text!r} is not a number from 0 to 232")
    return value


def graph_nodes(domain: int, wait: float = 1.5) -> list[str]:
    """Fully qualified names of the nodes discovered on `domain` within `wait` seconds."""
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=domain, signal_handler_options=SignalHandlerOptions.NO)
    try:
        node = rclpy.create_node("_scara_graph_probe", context=ctx,
                                 enable_rosout=False, start_parameter_services=False)
        names: set[str] = set()
        end = time.monotonic() + wait
        while time.monotonic() < end:  # discovery takes 0.2-4 s here: keep what was seen
            names |= {f"{ns.rstrip('/')}/{n}" for n, ns in
                      node.get_node_names_and_namespaces() if n != "_scara_graph_probe"}
            time.sleep(0.05)
        node.destroy_node()
        return sorted(names)
    finally:
        ctx.try_shutdown()


def wait_for_nodes(domain: int, names: Sequence[str], timeout: float,
                   stop_early: Callable[[], bool]) -> list[str]:
    """Poll the graph of `domain` until every node in `names` offers its services (created
    once its parameters are checked), `stop_early()` is true or `timeout` passes; returns
    the names still missing."""
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=domain, signal_handler_options=SignalHandlerOptions.NO)
    try:
        node = rclpy.create_node("_scara_graph_probe", context=ctx,
                                 enable_rosout=False, start_parameter_services=False)
        end = time.monotonic() + timeout
        missing = list(names)
        while missing and time.monotonic() < end and not stop_early():
            services = {s for s, _ in node.get_service_names_and_types()}
            missing = [n for n in names if f"/{n}/{READY_SERVICE[n]}" not in services]
            time.sleep(0.05)
        node.destroy_node()
        return missing
    finally:
        ctx.try_shutdown()


def cell_nodes_on(domain: int, wait: float = 1.5) -> list[str]:
    """The cell's nodes (plant, trajectory, controller, coordinator, replay) on `domain`."""
    mine = {f"/{n}" for n in (*CELL_NODES, "coordinator")}
    return [n for n in graph_nodes(domain, wait) if n in mine]


def registry_dir() -> Path:
    """This user's record of the cells the launcher started, one file per domain."""
    return Path(tempfile.gettempdir()) / f"scara-cells-{os.getuid()}"


class DomainClaim:
    """This machine's record that a cell of ours runs on a domain: the launcher's pid (while
    it runs) and the process groups of its nodes, in registry_dir()/domain_<d>.json.

    `claim()` refuses a domain whose recorded processes are alive (any checkout of this
    user), then one with a cell's node on its ROS graph (anyone's); an flock makes the check
    and the claim one step, so two launchers cannot both win.
    """

    def __init__(self, domain: int) -> None:
        self.domain = domain
        self.path = registry_dir() / f"domain_{domain}.json"
        self.doc: dict[str, Any] = {}

    def read(self) -> dict[str, Any]:
        try:
            doc = json.loads(self.path.read_text())
        except (OSError, ValueError):
            return {}
        return doc if isinstance(doc, dict) else {}

    @staticmethod
    def alive(doc: Mapping[str, Any]) -> list[int]:
        pids = [int(p) for p in doc.get("pgids", [])]
        out = [g for g in pids if group_alive(g)]
        launcher = int(doc.get("launcher", 0) or 0)
        if launcher and launcher != os.getpid() and _pid_alive(launcher):
            out.append(launcher)
        return out

    def claim(self, kind: str, where: str, graph_wait: float = 1.5,
              meanwhile: Callable[[], Any] | None = None) -> "DomainClaim":
        """Claim the domain; `meanwhile()` runs while the graph is looked at (a second or
        two of waiting for discovery), and its exception, if any, wins."""
        self.path.parent.mkdir(parents=True, exist_ok=True)
        with open(self.path.with_suffix(".lock"), "w") as lock:
            fcntl.flock(lock, fcntl.LOCK_EX)
            old = self.read()
            if self.alive(old):
                raise CellLaunchError(
                    f"ROS_DOMAIN_ID={self.domain} is in use by a cell started here "
                    f"({old.get('kind', '?')}: {old.get('where', '?')}): "
                    + ("scripts/stop_cell.sh" if old.get("kind") == "start_cell" else
                       "wait for it or stop it") + ", or use another ROS_DOMAIN_ID")
            seen: list[str] = []
            look = threading.Thread(target=lambda: seen.extend(
                cell_nodes_on(self.domain, graph_wait)), daemon=True)
            look.start()
            try:
                if meanwhile is not None:
                    meanwhile()
            finally:
                look.join()
            others = sorted(seen)
            if others:
                raise CellLaunchError(
                    f"ROS_DOMAIN_ID={self.domain} already has a cell ({', '.join(others)}): "
                    "stop it, or use another ROS_DOMAIN_ID")
            self.doc = {"kind": kind, "where": where, "launcher": os.getpid(), "pgids": []}
            self._write()
        return self

    def note(self, where: str) -> None:
        self.doc["where"] = where
        self._write()

    def add(self, pgid: int) -> None:
        self.doc["pgids"].append(pgid)
        self._write()

    def detach(self) -> None:
        """The nodes outlive the launcher (start_cell.sh)."""
        self.doc["launcher"] = 0
        self._write()

    def release(self) -> None:
        if self.read().get("launcher") in (os.getpid(), 0) or not self.doc:
            self.path.unlink(missing_ok=True)

    def _write(self) -> None:
        from scara_common.files import atomic_write_text

        atomic_write_text(self.path, json.dumps(self.doc) + "\n")


def _pid_alive(pid: int) -> bool:
    """Whether `pid` is a live launcher (a reused pid of another program is not)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    try:
        cmdline = Path(f"/proc/{pid}/cmdline").read_bytes()
    except OSError:
        return True  # no /proc: trust the pid
    return b"scara_control.cell" in cmdline
