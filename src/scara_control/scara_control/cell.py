"""The cell's launcher behind scripts/*.sh: options, run folders, overrides, node processes.

    python -m scara_control.cell run   [options]   # scripts/run_experiment.sh
    python -m scara_control.cell start [options]   # scripts/start_cell.sh
    python -m scara_control.cell stop              # scripts/stop_cell.sh
    python -m scara_control.cell replay BAG [...]  # scripts/replay.sh

Each node runs as `ros2 run PKG EXE ...` when `ros2` is on PATH, else as the installed
executable, in a process group (session) of its own. Stopping a node signals its whole
group, so the signal reaches the node through any wrapper (`ros2 run` forwards nothing):
SIGINT first, SIGTERM after a grace period, SIGKILL last. A node that exits during start-up
stops everything within about a second with that node's own error (exit 2 for a parameter
error). SIGINT or SIGTERM of this launcher stops the coordinator first (it writes the
finished iterations), then the rest; exit 130 / 143.
"""

from __future__ import annotations

import argparse
import fcntl
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

from scara_common.config import ParameterError
from scara_common.paths import params_dir, source_root

PACKAGES = {"plant": "scara_sim", "trajectory": "scara_traj", "controller": "scara_control",
            "coordinator": "scara_control", "replay": "scara_control"}
CELL_NODES = ("plant", "trajectory", "controller")
READY_SERVICE = {"plant": "start", "trajectory": "reset", "controller": "learn"}
GRACE_S = 5.0  # SIGINT -> SIGTERM
KILL_S = 2.0  # SIGTERM -> SIGKILL


class CellLaunchError(ValueError):
    """A launcher option, run folder or environment is not usable (exit 2)."""


class Stop(Exception):
    """SIGINT or SIGTERM reached the launcher."""

    def __init__(self, signum: int) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


def log(tag: str, text: str) -> None:
    print(f"[{tag}] {text}", file=sys.stderr, flush=True)


# -- environment ----------------------------------------------------------------------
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


# -- processes ------------------------------------------------------------------------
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
    the exit status of our own children (a zombie still counts as a group member)."""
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
        self.stop_info: dict[str, Any] = {}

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
        self.stop_info = info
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


# -- the graph of a domain ------------------------------------------------------------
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

    def claim(self, kind: str, where: str, graph_wait: float = 1.5) -> "DomainClaim":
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
            others = cell_nodes_on(self.domain, graph_wait)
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
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


# -- run folders and parameters -------------------------------------------------------
def default_run_dir(kind: str = "ros") -> Path:
    base = (source_root() or Path.cwd()) / "runs"
    stamp = time.strftime("%Y%m%d_%H%M%S")
    for i in range(1000):
        d = base / f"{kind}_{stamp}_{os.getpid()}" if i == 0 else \
            base / f"{kind}_{stamp}_{os.getpid()}_{i}"
        try:
            d.mkdir(parents=True)
            return d
        except FileExistsError:
            continue
    raise CellLaunchError(f"no free run folder name under {base}")


RUN_MARKERS = ("summary.json", "params", "bags", "logs", "errors.csv", "batch")


def prepare_run_dir(out: str | None, force: bool) -> Path:
    """A new, empty run folder: `out` (refused when it exists and is not empty, unless
    `force` and it is a run folder, then cleared) or a unique default name."""
    if not out:
        return default_run_dir()
    d = Path(out).expanduser().absolute()
    if d.exists() and not d.is_dir():
        raise CellLaunchError(f"--out {d} exists and is not a folder")
    if d.is_dir() and any(d.iterdir()):
        if not force:
            raise CellLaunchError(f"--out {d} exists and is not empty: choose another "
                                  "folder, or --force to replace that run")
        entries = {e.name for e in d.iterdir()}
        if not entries & set(RUN_MARKERS) or entries - set(RUN_MARKERS) - {".partial"}:
            raise CellLaunchError(f"--force: {d} does not look like a run folder (it holds "
                                  f"{', '.join(sorted(entries)[:5])}); not clearing it")
        for e in d.iterdir():
            shutil.rmtree(e) if e.is_dir() else e.unlink()
    d.mkdir(parents=True, exist_ok=True)
    return d


def write_params(out: Path, source: Path, sets: dict[str, Any]) -> Path:
    from scara_control.overrides import write_run_params

    return write_run_params(source, out / "params", sets).parent


def check_params(params: Path, iterations: int) -> None:
    """Build every node's configuration from the run's params as the nodes will (the batch
    engine's loader): a bad value fails in about a second, before any node starts."""
    from scara_control.config import load_experiment
    from scara_control.memory import check_memory_file
    from scara_control.overrides import node_params

    load_experiment(iterations=iterations, params_dir=params)
    check_memory_file(str(node_params(params, "controller").get("memory.file", "")))


def ros_args(params: Path, node: str) -> list[str]:
    from scara_control.overrides import ros_args as args

    return args(params, node)


# -- commands -------------------------------------------------------------------------
def _set_options(ap: argparse.ArgumentParser) -> None:
    ap.add_argument("--set", action="append", default=[], metavar="NAME=YAML",
                    help="any node's parameter, e.g. --set friction.viscous=0.06 "
                    "(repeatable)")
    ap.add_argument("--memory", metavar="FILE", help="controller ILC memory: loaded if "
                    "present, saved after every iteration")


def parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="scara_control.cell", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="command", required=True)
    run = sub.add_parser("run", prog="scripts/run_experiment.sh",
                         help="one experiment over the four-node graph")
    run.add_argument("--controller", metavar="NAME", help="fuzzy_adaptive_ilc (default), "
                     "d_ilc, pd_ilc, ocl_pd_ilc, feedforward_pd")
    run.add_argument("--iterations", type=int, default=15, metavar="N")
    run.add_argument("--out", metavar="DIR", help="run folder (default runs/ros_<date>_"
                     "<time>_<pid>); refused when it exists and is not empty")
    run.add_argument("--force", action="store_true", help="replace the run in --out")
    run.add_argument("--params", metavar="DIR", help="params folder (default: the "
                     "installed params)")
    run.add_argument("--periodic", action="store_true", help="paper's periodic disturbance")
    run.add_argument("--non-periodic", action="store_true",
                     help="paper's non-periodic disturbance")
    run.add_argument("--random-phase", action="store_true",
                     help="non-repeating random-phase disturbance")
    run.add_argument("--noise", action="store_true", help="sensor noise")
    run.add_argument("--batch", action="store_true", help="also run the batch engine on the "
                     "same params and compare the errors")
    run.add_argument("--realtime", action="store_true",
                     help="free-running plant at 1 kHz of wall time instead of lockstep")
    _set_options(run)
    start = sub.add_parser("start", prog="scripts/start_cell.sh",
                           help="plant, trajectory, controller in the background")
    start.add_argument("--params", metavar="DIR")
    _set_options(start)
    sub.add_parser("stop", prog="scripts/stop_cell.sh", help="stop a start_cell.sh cell")
    rep = sub.add_parser("replay", prog="scripts/replay.sh", help="republish a bag")
    rep.add_argument("bag", metavar="BAG_FOLDER")
    rep.add_argument("--rate", type=float, default=1.0)
    rep.add_argument("--loop", action="store_true")
    return ap


def _sets(args: argparse.Namespace) -> dict[str, Any]:
    from scara_control.config import check_controller_name
    from scara_control.overrides import parse_sets, route

    sets = parse_sets(args.set)
    if getattr(args, "controller", None):
        sets["controller.name"] = check_controller_name(args.controller)
    for flag, name in (("periodic", "disturbance.periodic.enabled"),
                       ("non_periodic", "disturbance.non_periodic.enabled"),
                       ("random_phase", "disturbance.random_phase.enabled"),
                       ("noise", "sensor.noise_enabled")):
        if getattr(args, flag, False):
            sets[name] = True
    if getattr(args, "memory", None):
        mem = Path(args.memory).expanduser().absolute()
        sets["memory.file"] = str(mem)
    route(sets)  # refuse unknown names before anything starts
    return sets


def _wait_up(launcher: Launcher, coord: NodeProcess | None, until: Callable[[], bool],
             tag: str) -> NodeProcess | None:
    """Poll until `until()`; returns a cell node that died meanwhile (or None)."""
    while not until():
        check_stop()
        dead = launcher.dead()
        if dead is not None:
            return dead
        time.sleep(0.05)
    return None


def _report_death(tag: str, p: NodeProcess, during: str) -> int:
    rc = p.poll()
    log(tag, f"node /{p.name} {describe_exit(rc if rc is not None else 0)} {during}:")
    text = p.error_text()
    if text:
        print("\n".join(f"  {ln}" for ln in text.splitlines()), file=sys.stderr, flush=True)
    return 2 if rc == 2 else 1


def _mark_failed(out: Path, reason: str) -> None:
    """summary.json: status failed with `reason` (the coordinator wrote the rest)."""
    from scara_common.files import atomic_write_text

    path = out / "summary.json"
    try:
        doc = json.loads(path.read_text())
    except (OSError, ValueError):
        return
    doc.pop("interrupted", None)
    doc.update(complete=False, status="failed", failed=reason)
    atomic_write_text(path, json.dumps(doc, indent=2, allow_nan=True) + "\n")


def cmd_run(args: argparse.Namespace, env: dict[str, str]) -> int:
    if args.iterations < 1:
        raise CellLaunchError(f"--iterations must be at least 1, got {args.iterations}")
    domain = domain_id(env)
    sets = _sets(args)
    source = Path(args.params).absolute() if args.params else params_dir()
    claim = DomainClaim(domain).claim("run_experiment", f"launcher pid {os.getpid()}")
    try:
        return _run(args, env, domain, sets, source, claim)
    finally:
        claim.release()


def _run(args: argparse.Namespace, env: dict[str, str], domain: int, sets: dict[str, Any],
         source: Path, claim: "DomainClaim") -> int:
    tag = "run_experiment"
    out = prepare_run_dir(args.out, args.force)
    claim.note(str(out))
    params = write_params(out, source, sets)
    check_params(params, args.iterations)
    (out / "logs").mkdir(exist_ok=True)
    mode = "realtime" if args.realtime else "lockstep"
    launcher = Launcher(tag, env, claim)
    coord: NodeProcess | None = None
    rc = 0
    death = ""
    try:
        launcher.start("plant", [*ros_args(params, "plant"), "-p", f"mode:={mode}"],
                       out / "logs" / "plant.log")
        launcher.start("trajectory", ros_args(params, "trajectory"),
                       out / "logs" / "trajectory.log")
        launcher.start("controller", ros_args(params, "controller"),
                       out / "logs" / "controller.log")
        log(tag, f"ROS_DOMAIN_ID={domain}, {args.iterations} iterations -> {out}")
        coord = launcher.start("coordinator", [
            *ros_args(params, "coordinator"), "-p", f"iterations:={args.iterations}",
            "-p", f"out_dir:={out}", "-p", f"mode:={mode}", "-p", f"params_dir:={params}"],
            out / "logs" / "coordinator.log", tee=True)
        dead = _wait_up(launcher, coord, lambda: coord.poll() is not None, tag)
        if dead is not None:
            started = any("cell up" in ln for ln in coord.lines)
            death = f"node /{dead.name} {describe_exit(dead.poll() or 0)}"
            rc = _report_death(tag, dead, "during the run" if started else "during start-up")
            launcher.stop([coord])
            if started:
                _mark_failed(out, f"{death} during the run")
        else:
            rc = coord.wait()
    except Stop as stop:
        log(tag, f"{stop} received: stopping the coordinator, then the cell")
        if coord is not None:
            launcher.stop([coord])
        rc = 128 + stop.signum
    finally:
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
        info = launcher.stop()
        if info.get("escalated"):
            log(tag, f"nodes needed {', '.join(info['escalated'])} to stop")
    if rc != 0:
        if not death and rc < 128:
            log(tag, f"coordinator failed ({describe_exit(rc)}); node logs in {out / 'logs'}")
        log(tag, f"run folder: {out}")
        return rc
    if args.batch:
        rc = _compare_batch(out, params, args.iterations, mode)
    log(tag, f"run folder: {out}")
    return rc


def _compare_batch(out: Path, params: Path, iterations: int, mode: str) -> int:
    import contextlib
    import io

    from scara_control import engine

    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        rc = engine.main(["--params-dir", str(params), "--iterations", str(iterations),
                          "--out", str(out / "batch")])
    if rc != 0:
        log("run_experiment", f"batch engine failed: {buf.getvalue().strip()}")
        return rc
    a, b = (json.loads((p / "summary.json").read_text())["iterations"]
            for p in (out, out / "batch"))
    d = max(abs(x - y) for ia, ib in zip(a, b) for k in ("e_max_deg", "e_rms_deg", "e_ave_deg")
            for x, y in zip(ia[k], ib[k]))
    print(f"[run_experiment] ROS ({mode}) vs batch engine (lockstep): max |difference| of "
          f"the errors {d:.2e} deg", flush=True)
    return 0


def state_dir(domain: int) -> Path:
    """Params and logs of a start_cell.sh cell."""
    return (source_root() or Path.cwd()) / "runs" / f"cell_{domain}"


def cmd_start(args: argparse.Namespace, env: dict[str, str]) -> int:
    tag = "start_cell"
    domain = domain_id(env)
    sets = _sets(args)
    source = Path(args.params).absolute() if args.params else params_dir()
    state = state_dir(domain)
    claim = DomainClaim(domain).claim("start_cell", str(state))
    launcher = Launcher(tag, env, claim)
    try:
        state.mkdir(parents=True, exist_ok=True)
        params = state / "params"
        if params.exists():
            shutil.rmtree(params)
        write_params(state, source, sets)
        for n in CELL_NODES:
            launcher.start(n, ros_args(params, n), state / f"{n}.log")
        missing = wait_for_nodes(domain, CELL_NODES, 60.0,
                                 lambda: launcher.dead() is not None)
        dead = launcher.dead()
        if dead is not None or missing:
            if dead is not None:
                rc = _report_death(tag, dead, "during start-up")
            else:
                log(tag, f"cell not up after 60 s (missing nodes: {', '.join(missing)})")
                rc = 1
            launcher.stop()
            claim.release()
            return rc
    except BaseException:
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        launcher.stop()
        claim.release()
        raise
    claim.detach()
    for p in launcher.procs:  # detach: the nodes outlive this launcher
        p.proc = None
    print(f"cell started (ROS_DOMAIN_ID={domain}); logs in {state}; stop: "
          "scripts/stop_cell.sh", flush=True)
    return 0


def cmd_stop(args: argparse.Namespace, env: dict[str, str]) -> int:
    domain = domain_id(env)
    claim = DomainClaim(domain)
    doc = claim.read()
    if doc.get("kind") not in (None, "start_cell"):
        raise CellLaunchError(f"ROS_DOMAIN_ID={domain} runs a {doc['kind']} "
                              f"({doc.get('where')}), not a started cell: stop that instead")
    pgids = [g for g in doc.get("pgids", []) if group_alive(int(g))]
    if not pgids:
        claim.path.unlink(missing_ok=True)
        print(f"no cell running for ROS_DOMAIN_ID={domain}", flush=True)
        return 0
    info = stop_groups(pgids)
    claim.path.unlink(missing_ok=True)
    extra = f"; needed {', '.join(info['escalated'])}" if info["escalated"] else ""
    print(f"cell stopped ({len(pgids)} nodes in {info['seconds']:.2f} s{extra})", flush=True)
    return 0


def cmd_replay(args: argparse.Namespace, env: dict[str, str]) -> int:
    from scara_control.replay import read_bag

    domain_id(env)
    bag = Path(args.bag).expanduser().absolute()
    if not args.rate > 0:
        raise CellLaunchError(f"--rate must be positive, got {args.rate}")
    read_bag(bag)  # refuse a truncated or mislabelled bag before starting a node
    launcher = Launcher("replay", env)
    try:
        p = launcher.start("replay", ["--ros-args", "-p", f"bag:={bag}", "-p",
                                      f"rate:={args.rate}", "-p",
                                      f"loop:={'true' if args.loop else 'false'}"],
                           None, tee=True)
        rc = p.wait()
    except Stop as stop:
        rc = 128 + stop.signum
    finally:
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        launcher.stop()
    return rc


COMMANDS = {"run": cmd_run, "start": cmd_start, "stop": cmd_stop, "replay": cmd_replay}


def main(argv: Sequence[str] | None = None) -> int:
    install_stop_signals()
    args = parser().parse_args(argv)
    env = dict(os.environ)
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    env["PYTHONUNBUFFERED"] = "1"
    tag = {"run": "run_experiment", "start": "start_cell", "stop": "stop_cell",
           "replay": "replay"}[args.command]
    try:
        return COMMANDS[args.command](args, env)
    except (CellLaunchError, ParameterError) as exc:
        log(tag, f"error: {exc}")
        return 2
    except ValueError as exc:  # a refused bag, a bad path (ReplayError, PathError, ...)
        log(tag, f"error: {exc}")
        return 2
    except Stop as stop:
        return 128 + stop.signum
    except OSError as exc:
        log(tag, f"error: {exc}")
        return 1


if __name__ == "__main__":
    sys.exit(main())
