"""One cell per ROS domain and namespace: the domain id, what is on its graph, and this
machine's claims (a cell in a namespace, --namespace, claims only that namespace)."""

from __future__ import annotations

import contextlib
import errno
import fcntl
import json
import os
import stat
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any, Callable, Iterator, Mapping, Sequence

from scara_cell.processes import CELL_NODES, CellLaunchError, group_alive, stop_groups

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
                   stop_early: Callable[[], bool], namespace: str = "") -> list[str]:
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
            missing = [n for n in names
                       if f"{namespace}/{n}/{READY_SERVICE[n]}" not in services]
            time.sleep(0.05)
        node.destroy_node()
        return missing
    finally:
        ctx.try_shutdown()


def cell_nodes_on(domain: int, wait: float = 1.5, namespace: str = "") -> list[str]:
    """The cell's nodes (plant, trajectory, controller, coordinator, replay) on `domain`,
    in `namespace` ('' or '/a')."""
    mine = {f"{namespace}/{n}" for n in (*CELL_NODES, "coordinator")}
    return [n for n in graph_nodes(domain, wait) if n in mine]


def registry_dir() -> Path:
    """This user's record of the cells the launcher started, one file per domain:
    $XDG_RUNTIME_DIR/scara-claims where XDG_RUNTIME_DIR is set (a per-user 0700 folder),
    else $TMPDIR/scara-claims-<uid> (/tmp by default). See private_dir for its checks.
    (Launchers before issue 19 used an unchecked scara-cells-<uid>: not shared with them.)"""
    runtime = os.environ.get("XDG_RUNTIME_DIR", "")
    if runtime:
        return Path(runtime) / "scara-claims"
    return Path(tempfile.gettempdir()) / f"scara-claims-{os.getuid()}"


def private_dir(path: Path) -> Path:
    """`path`, created with mode 0700 if missing, checked with lstat: a real directory (no
    symlink), owned by this user, no access for group or others; CellLaunchError otherwise
    (on a shared /tmp another user may have made it first, to forge or redirect claims)."""
    try:
        os.mkdir(path, 0o700)
    except FileExistsError:
        pass
    except OSError as exc:
        raise CellLaunchError(f"cannot make the claim directory {path}: {exc.strerror}")
    st = os.lstat(path)
    fix = "remove it, or set XDG_RUNTIME_DIR or TMPDIR to a folder of your own"
    if not stat.S_ISDIR(st.st_mode):
        what = "a symlink" if stat.S_ISLNK(st.st_mode) else "not a directory"
        raise CellLaunchError(f"claim directory {path} is {what}: refused ({fix})")
    if st.st_uid != os.getuid():
        raise CellLaunchError(f"claim directory {path} is owned by uid {st.st_uid}, not by "
                              f"you (uid {os.getuid()}): refused ({fix})")
    if st.st_mode & 0o077:
        raise CellLaunchError(f"claim directory {path} has mode {st.st_mode & 0o777:04o}, "
                              f"open to other users: refused (chmod 700 it, or {fix})")
    return path


def open_private(path: Path, flags: int) -> int:
    """os.open of a file in a private_dir: never through a symlink (O_NOFOLLOW), and only a
    regular file of this user; CellLaunchError otherwise."""
    try:
        fd = os.open(path, flags | os.O_NOFOLLOW | os.O_CLOEXEC, 0o600)
    except OSError as exc:
        if exc.errno == errno.ELOOP:
            raise CellLaunchError(f"{path} is a symlink: refused (remove it)") from None
        raise
    st = os.fstat(fd)
    if not stat.S_ISREG(st.st_mode) or st.st_uid != os.getuid():
        os.close(fd)
        raise CellLaunchError(f"{path} is not a regular file of yours: refused (remove it)")
    return fd


class DomainClaim:
    """This machine's record that a cell of ours runs on a domain: the launcher's pid (while
    it runs) and the process groups of its nodes (with their leaders' start times, so that
    a reused pid is never taken for ours), in private_dir(registry_dir())/domain_<d>.json.

    `claim()` refuses a domain whose launcher is alive or whose started cell (start_cell.sh)
    runs (any checkout of this user), then one with a cell's node on its ROS graph
    (anyone's); a dead launcher's leftovers are cleaned up first (`recover`) and said so.
    An flock on domain_<d>.lock makes the check and the claim one step, so two launchers
    cannot both win.
    """

    def __init__(self, domain: int, namespace: str = "") -> None:
        self.domain = domain
        self.namespace = namespace
        flat = namespace.strip("/").replace("/", "__")
        self.path = registry_dir() / (f"domain_{domain}_ns_{flat}.json" if flat else
                                      f"domain_{domain}.json")
        # how messages name what is claimed
        self.label = f"ROS_DOMAIN_ID={domain}" + (f" namespace {namespace}" if flat else "")
        self.doc: dict[str, Any] = {}

    def read(self) -> dict[str, Any]:
        try:
            fd = open_private(self.path, os.O_RDONLY)
        except (OSError, CellLaunchError):
            return {}
        try:
            with os.fdopen(fd) as fh:
                doc = json.loads(fh.read())
        except (OSError, ValueError):
            return {}
        return doc if isinstance(doc, dict) else {}

    @contextlib.contextmanager
    def locked(self) -> Iterator[None]:
        """The domain's flock (its lock file opened without following a symlink)."""
        private_dir(self.path.parent)
        fd = open_private(self.path.with_suffix(".lock"), os.O_RDWR | os.O_CREAT)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX)
            yield
        finally:
            os.close(fd)

    @staticmethod
    def groups(doc: Mapping[str, Any]) -> list[int]:
        """The recorded process groups that are alive and still ours."""
        starts = doc.get("starts", {})
        out = []
        for g in (int(p) for p in doc.get("pgids", [])):
            if not group_alive(g):
                continue
            t = start_time(g)  # None once the leader (the wrapper) has exited
            if t is not None and str(g) in starts and starts[str(g)] != t:
                continue  # the pid is another process now
            out.append(g)
        return out

    @staticmethod
    def launcher_alive(doc: Mapping[str, Any]) -> bool:
        launcher = int(doc.get("launcher", 0) or 0)
        return bool(launcher) and launcher != os.getpid() and _pid_alive(launcher)

    @classmethod
    def alive(cls, doc: Mapping[str, Any]) -> list[int]:
        return cls.groups(doc) + ([int(doc["launcher"])] if cls.launcher_alive(doc) else [])

    def recover(self, doc: Mapping[str, Any], tag: str) -> str:
        """Clean up after a dead launcher (or a started cell whose nodes are gone): stop its
        nodes' process groups, mark its run's summary.json failed if it still says
        running, drop the claim; returns what was cleaned, in words. Call it locked."""
        from scara_cell.run_folder import mark_failed

        pid = int(doc.get("launcher", 0) or 0)
        where = str(doc.get("where", "?"))
        what = f"{doc.get('kind', '?')}: {where}"
        who = (f"a dead launcher (pid {pid}, {what})" if pid else
               f"a started cell whose nodes are gone ({what})")
        done = []
        groups = self.groups(doc)
        if groups:
            info = stop_groups(groups)
            extra = f", needed {', '.join(info['escalated'])}" if info["escalated"] else ""
            done.append(f"stopped {len(groups)} node process group(s) in "
                        f"{info['seconds']:.1f} s{extra}")
        summary = Path(where) / "summary.json"
        try:
            status = json.loads(summary.read_text()).get("status")
        except (OSError, ValueError, AttributeError):
            status = None
        if status == "running":
            mark_failed(Path(where), f"the launcher (pid {pid}) died; cleaned up by {tag}")
            done.append(f"marked {summary} failed")
        self.path.unlink(missing_ok=True)
        done.append("removed its claim")
        return f"ROS_DOMAIN_ID={self.domain}: cleaned up after {who}: {'; '.join(done)}"

    def claim(self, kind: str, where: str, graph_wait: float = 1.5,
              meanwhile: Callable[[], Any] | None = None) -> "DomainClaim":
        """Claim the domain; `meanwhile()` runs while the graph is looked at (a second or
        two of waiting for discovery), and its exception, if any, wins."""
        with self.locked():
            old = self.read()
            if self.launcher_alive(old) or (old.get("kind") == "start_cell" and
                                            self.groups(old)):
                raise CellLaunchError(
                    f"{self.label} is in use by a cell started here "
                    f"({old.get('kind', '?')}: {old.get('where', '?')}): "
                    + ("scripts/stop_cell.sh" + (f" --namespace {self.namespace}"
                                                 if self.namespace else "")
                       if old.get("kind") == "start_cell" else
                       "wait for it or stop it") + ", or use another ROS_DOMAIN_ID")
            if old:
                print(f"[{kind}] {self.recover(old, kind)}", file=sys.stderr, flush=True)
            seen: list[str] = []
            look = threading.Thread(target=lambda: seen.extend(
                cell_nodes_on(self.domain, graph_wait, self.namespace)), daemon=True)
            look.start()
            try:
                if meanwhile is not None:
                    meanwhile()
            finally:
                look.join()
            others = sorted(seen)
            if others:
                raise CellLaunchError(
                    f"{self.label} already has a cell ({', '.join(others)}): "
                    "stop it, or use another ROS_DOMAIN_ID or --namespace")
            self.doc = {"kind": kind, "where": where, "launcher": os.getpid(), "pgids": [],
                        "starts": {}}
            self._write()
        return self

    def note(self, where: str) -> None:
        self.doc["where"] = where
        self._write()

    def add(self, pgid: int) -> None:
        self.doc["pgids"].append(pgid)
        self.doc.setdefault("starts", {})[str(pgid)] = start_time(pgid)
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

        private_dir(self.path.parent)
        atomic_write_text(self.path, json.dumps(self.doc) + "\n")


def start_time(pid: int) -> int | None:
    """The process's start time (clock ticks since boot, /proc/PID/stat field 22), or None."""
    try:
        stat_text = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    return int(stat_text[stat_text.rfind(")") + 2:].split()[19])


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
    return b"scara_cell.cell" in cmdline
