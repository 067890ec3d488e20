"""Node processes of the cell's launcher: start, watch and stop them through any wrapper.

Each node runs as `ros2 run PKG EXE ...` when `ros2` is on PATH, else as the installed
executable, in a session (process group) of its own. Stopping a node signals its whole
group, so the signal reaches the node through any wrapper (`ros2 run` forwards nothing):
SIGINT first, SIGTERM after a grace period, SIGKILL last.
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable, Sequence

from scara_common.paths import source_root

if TYPE_CHECKING:
    from scara_control.domains import DomainClaim

PACKAGES = {"plant": "scara_sim", "trajectory": "scara_traj", "controller": "scara_control",
            "coordinator": "scara_control", "replay": "scara_control", "viewer": "scara_sim",
            "single_process_cell": "scara_control"}
CELL_NODES = ("plant", "trajectory", "controller", "viewer")
GRACE_S = 5.0  # SIGINT -> SIGTERM
KILL_S = 2.0  # SIGTERM -> SIGKILL


class CellLaunchError(ValueError):
    """A launcher option, run folder or environment is not usable (exit 2)."""


class Stop(Exception):
    """SIGINT or SIGTERM reached the launcher."""

    def __init__(self, signum: int) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


DDS_PROFILE_VARS = ("FASTRTPS_DEFAULT_PROFILES_FILE", "FASTDDS_DEFAULT_PROFILES_FILE")


def node_env(env: dict[str, str]) -> dict[str, str]:
    """The nodes' environment: `env`, plus the cell's Fast DDS profile (scara_common's
    fastdds_cell.xml: announcements every 250 ms) when the RMW is Fast DDS and the user
    names no profile file of their own."""
    import scara_common

    rmw = env.get("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp") or "rmw_fastrtps_cpp"
    if rmw != "rmw_fastrtps_cpp" or any(env.get(v) for v in DDS_PROFILE_VARS):
        return dict(env)
    profile = Path(scara_common.__file__).resolve().parent / "fastdds_cell.xml"
    if not profile.is_file():
        return dict(env)
    return {**env, "FASTRTPS_DEFAULT_PROFILES_FILE": str(profile)}


def install_dir() -> Path:
    root = source_root()
    if root is None:
        raise CellLaunchError("cannot find the ros_ws/ workspace of this checkout")
    return root / "ros_ws" / "install"


def node_command(name: str, args: Sequence[str]) -> list[str]:
    """`ros2 run PKG EXE ARGS` when ros2 is on PATH, else the installed executable."""
    pkg = PACKAGES[name]
    if shutil.which("ros2"):
        return ["ros2", "run", pkg, name, *args]
    exe = install_dir() / pkg / "lib" / pkg / name
    if not exe.is_file():
        raise CellLaunchError(f"{exe} missing: run scripts/setup.sh")
    return [str(exe), *args]


def group_alive(pgid: int) -> bool:
    """Whether process group `pgid` has a member that is not a zombie. (A zombie has exited;
    when its parent is gone, only init reaps it, and a container's init may never do.)"""
    try:
        os.killpg(pgid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    proc = Path("/proc")
    if not proc.is_dir():
        return True
    for entry in proc.iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
        except OSError:
            continue
        fields = stat[stat.rfind(")") + 2:].split()  # after "pid (comm) "
        if len(fields) > 2 and int(fields[2]) == pgid and fields[0] != "Z":
            return True
    return False


def stop_groups(pgids: Sequence[int], grace: float = GRACE_S,
                reap: Callable[[], Any] = lambda: None) -> dict[str, Any]:
    """SIGINT to each process group, SIGTERM after `grace` s, SIGKILL after KILL_S more;
    returns which escalations were needed and how long the stop took. `reap()` collects
    the exit status of our own children (so none lingers as a zombie)."""
    t0 = time.monotonic()
    used: list[str] = []
    for sig, wait in ((signal.SIGINT, grace), (signal.SIGTERM, KILL_S),
                      (signal.SIGKILL, KILL_S)):
        alive = [g for g in pgids if group_alive(g)]
        if not alive:
            break
        if sig != signal.SIGINT:
            used.append(sig.name)
        for g in alive:
            try:
                os.killpg(g, sig)
            except ProcessLookupError:
                pass
        end = time.monotonic() + wait
        while time.monotonic() < end:
            reap()
            if not any(group_alive(g) for g in alive):
                break
            time.sleep(0.02)
    return {"seconds": time.monotonic() - t0, "escalated": used}


@dataclass
class NodeProcess:
    """One node (or its `ros2 run` wrapper) in a session of its own, output to a log."""

    name: str
    cmd: list[str]
    log_path: Path | None
    env: dict[str, str]
    tee: bool = False  # also copy the output to this process's stdout
    proc: subprocess.Popen | None = None
    _thread: threading.Thread | None = None
    lines: list[str] = field(default_factory=list)

    def start(self) -> "NodeProcess":
        out: Any = subprocess.PIPE if self.tee else (
            open(self.log_path, "w") if self.log_path else subprocess.DEVNULL)
        self.proc = subprocess.Popen(self.cmd, env=self.env, stdin=subprocess.DEVNULL,
                                     stdout=out, stderr=subprocess.STDOUT,
                                     start_new_session=True, text=self.tee)
        if self.tee:
            self._thread = threading.Thread(target=self._pump, daemon=True)
            self._thread.start()
        elif out is not subprocess.DEVNULL:
            out.close()
        return self

    def _pump(self) -> None:
        fh = open(self.log_path, "w") if self.log_path else None
        stream = self.proc.stdout if self.proc is not None else None
        for line in stream or ():
            sys.stdout.write(line)
            sys.stdout.flush()
            self.lines.append(line)
            if fh:
                fh.write(line)
                fh.flush()
        if fh:
            fh.close()

    @property
    def pid(self) -> int:
        return self.proc.pid if self.proc else -1

    def poll(self) -> int | None:
        return self.proc.poll() if self.proc else None

    def wait(self) -> int:
        rc = self.proc.wait() if self.proc else 0
        if self._thread is not None:
            self._thread.join(timeout=5)
        return rc

    def error_text(self, lines: int = 6) -> str:
        """The node's own error: the last lines of its output."""
        text = "".join(self.lines) if self.tee else (
            self.log_path.read_text(errors="replace") if self.log_path and
            self.log_path.is_file() else "")
        rows = [ln for ln in text.splitlines() if ln.strip()]
        return "\n".join(rows[-lines:])


def describe_exit(rc: int) -> str:
    """A node's exit status in words. `ros2 run` passes on a killed child's negative code
    as its own exit status, 256 - signal (SIGKILL: 247)."""
    if rc < 0:
        return f"killed by {signal.Signals(-rc).name}"
    if rc > 128 and rc - 128 in signal.valid_signals():
        return f"stopped by {signal.Signals(rc - 128).name} (exit {rc})"
    if 256 - 64 < rc < 256 and 256 - rc in (signal.SIGKILL, signal.SIGSEGV, signal.SIGABRT,
                                             signal.SIGBUS, signal.SIGTERM):
        return f"killed by {signal.Signals(256 - rc).name} (exit {rc} from ros2 run)"
    return f"exit {rc}"


class Launcher:
    """Starts nodes, watches them, stops them all (on exit, a signal, or a death)."""

    def __init__(self, tag: str, env: dict[str, str], claim: "DomainClaim | None" = None
                 ) -> None:
        self.tag = tag
        self.env = env
        self.claim = claim
        self.procs: list[NodeProcess] = []

    def start(self, name: str, args: Sequence[str], log_path: Path | None,
              tee: bool = False) -> NodeProcess:
        p = NodeProcess(name, node_command(name, args), log_path, self.env, tee).start()
        self.procs.append(p)
        if self.claim is not None:
            self.claim.add(p.pid)
        return p

    def dead(self, names: Sequence[str] = CELL_NODES) -> NodeProcess | None:
        for p in self.procs:
            if p.name in names and p.poll() is not None:
                return p
        return None

    def stop(self, procs: Sequence[NodeProcess] | None = None) -> dict[str, Any]:
        todo = list(self.procs if procs is None else procs)
        info = stop_groups([p.pid for p in todo if p.pid > 0],
                           reap=lambda: [p.poll() for p in todo])
        for p in todo:
            p.wait()
        return info


_STOPS: list[int] = []


def check_stop() -> None:
    """Raise Stop again if a signal arrived (its first raise may have been swallowed)."""
    if _STOPS:
        raise Stop(_STOPS[0])


def install_stop_signals() -> None:
    """SIGINT and SIGTERM raise Stop (SIGINT restored even when inherited as ignored)."""
    def handler(signum: int, frame: Any) -> None:
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
        _STOPS.append(signum)
        raise Stop(signum)

    signal.signal(signal.SIGINT, handler)
    signal.signal(signal.SIGTERM, handler)
