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
from typing import Any, Callable, Sequence

from scara_common.paths import LIFELINE_ENV, NODE_LOG_ENV, source_root

PACKAGES = {"plant": "scara_sim", "trajectory": "scara_traj", "controller": "scara_cell",
            "coordinator": "scara_cell", "replay": "scara_cell", "viewer": "scara_sim",
            "single_process_cell": "scara_cell"}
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
RANGE_VAR = "ROS_AUTOMATIC_DISCOVERY_RANGE"


def node_env(env: dict[str, str]) -> dict[str, str]:
    """The nodes' environment: `env`, plus the cell's Fast DDS profile when the RMW is Fast
    DDS and the user names no profile file of their own. With ROS_AUTOMATIC_DISCOVERY_RANGE
    unset or LOCALHOST (the scripts' default) that is scara_common/fastdds_cell.xml, every
    socket on loopback, and the range becomes SYSTEM_DEFAULT so that rmw_fastrtps adds no
    transport of its own beside the profile's (its LOCALHOST mode adds one open to every
    interface); with SUBNET (the one option for a cell reachable from other machines), OFF
    or SYSTEM_DEFAULT, fastdds_cell_network.xml. Both announce participants every 250 ms."""
    import scara_common

    folder = Path(scara_common.__file__).resolve().parent
    local, network = str(folder / "fastdds_cell.xml"), str(folder / "fastdds_cell_network.xml")
    rmw = env.get("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp") or "rmw_fastrtps_cpp"
    given = [env[v] for v in DDS_PROFILE_VARS if env.get(v)]
    if rmw != "rmw_fastrtps_cpp" or any(g not in (local, network) for g in given):
        return dict(env)
    if given:  # ours, chosen by an earlier node_env (the launcher's caller): kept
        loopback = local in given
    else:
        loopback = env.get(RANGE_VAR, "") in ("", "LOCALHOST")
    profile = Path(local if loopback else network)
    if not profile.is_file():
        return dict(env)
    out = {**env, "FASTRTPS_DEFAULT_PROFILES_FILE": str(profile)}
    if loopback:
        out[RANGE_VAR] = "SYSTEM_DEFAULT"
    return out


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
    lifeline: int | None = None  # read end of the launcher's lifeline pipe: the node's stdin
    quiet: tuple[str, ...] = ()  # lines starting so go to the log only (with tee)
    proc: subprocess.Popen | None = None
    _thread: threading.Thread | None = None
    lines: list[str] = field(default_factory=list)

    def start(self) -> "NodeProcess":
        out: Any = subprocess.PIPE if self.tee else (
            open(self.log_path, "w") if self.log_path else subprocess.DEVNULL)
        env = self.env
        if self.lifeline is not None:
            env = {**env, LIFELINE_ENV: str(os.getpid())}
            if self.tee and self.log_path:
                env[NODE_LOG_ENV] = str(self.log_path)
        self.proc = subprocess.Popen(self.cmd, env=env, stdout=out, stderr=subprocess.STDOUT,
                                     stdin=subprocess.DEVNULL if self.lifeline is None
                                     else self.lifeline,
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
            if not line.startswith(self.quiet):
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
    """Starts nodes, watches them, stops them all (on exit, a signal, or a death).

    With `lifeline` (the nodes must not outlive this process) each node's stdin is the read
    end of a pipe whose write end only this process holds (both ends close-on-exec, so no
    child inherits the write end); when this process exits, however it dies, the kernel
    closes the write end and every node sees end of file within milliseconds, through
    `ros2 run` too, which passes its stdin on (scara_common.ros_io.watch_lifeline). Chosen
    over PR_SET_PDEATHSIG, which would reach only the `ros2 run` wrapper (the node's parent
    is the wrapper, which outlives us) and fires on the death of the forking thread, and
    over a heartbeat, which needs a period and a timeout and costs traffic on every node.
    """

    def __init__(self, tag: str, env: dict[str, str], claim: Any = None,
                 lifeline: bool = False) -> None:
        self.tag = tag
        self.env = env
        self.claim = claim
        self.procs: list[NodeProcess] = []
        self._life = os.pipe() if lifeline else None  # (read, write)

    def start(self, name: str, args: Sequence[str], log_path: Path | None,
              tee: bool = False, quiet: tuple[str, ...] = ()) -> NodeProcess:
        p = NodeProcess(name, node_command(name, args), log_path, self.env, tee,
                        self._life[0] if self._life else None, quiet=quiet).start()
        self.procs.append(p)
        if self.claim is not None:
            self.claim.add(p.pid)
        return p

    def close(self) -> None:
        """Close the lifeline (after stop(): every node is gone by then)."""
        if self._life is not None:
            for fd in self._life:
                os.close(fd)
            self._life = None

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
