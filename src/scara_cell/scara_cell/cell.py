"""The cell's launcher behind scripts/*.sh: options, run folders, overrides, node processes.

    python -m scara_cell.cell run   [options]   # scripts/run_experiment.sh
    python -m scara_cell.cell start [options]   # scripts/start_cell.sh
    python -m scara_cell.cell stop              # scripts/stop_cell.sh
    python -m scara_cell.cell replay BAG [...]  # scripts/replay.sh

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
import json
import os
import shutil
import signal
import sys
import tempfile
import time
from pathlib import Path
from typing import Any, Callable, Sequence

from scara_common.config import ParameterError
from scara_common.paths import params_dir
from scara_cell.domains import CELL_NODES, DomainClaim, domain_id, wait_for_nodes
from scara_control.law_api import LawPluginError
from scara_control.overrides import check_namespace, ros_args
from scara_cell.run_folder import (check_params, mark_failed, prepare_run_dir, state_dir,
                                   write_params)
from scara_cell.experiment_client import ExperimentClient, GoalRejected
from scara_cell.processes import (CellLaunchError, Launcher, NodeProcess, Stop, check_stop,
                                     describe_exit, group_alive, install_stop_signals,
                                     node_env, stop_groups)


EXTERNAL = "external"  # --controller external: the user's node answers the plant
SERVING = "[coordinator] serving "  # a serving coordinator's first line (start_cell waits)


def log(tag: str, text: str) -> None:
    print(f"[{tag}] {text}", file=sys.stderr, flush=True)


# -- commands -------------------------------------------------------------------------
def _namespace_option(ap: argparse.ArgumentParser) -> None:
    ap.add_argument("--namespace", metavar="NS", default="", help="run the cell's nodes in "
                    "ROS namespace NS (e.g. cell_a): their topics and services are relative "
                    "names, so cells in two namespaces share one ROS_DOMAIN_ID")


def _set_options(ap: argparse.ArgumentParser) -> None:
    _namespace_option(ap)
    ap.add_argument("--set", action="append", default=[], metavar="NAME=YAML",
                    help="any node's parameter, e.g. --set friction.viscous=0.06 "
                    "(repeatable)")
    ap.add_argument("--memory", metavar="FILE", help="controller ILC memory: loaded if "
                    "present, saved after every iteration")


def parser() -> argparse.ArgumentParser:
    from scara_control.config import controller_names

    ap = argparse.ArgumentParser(prog="scara_cell.cell", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="command", required=True)
    run = sub.add_parser("run", prog="scripts/run_experiment.sh",
                         help="one experiment over the four-node graph")
    run.add_argument("--controller", metavar="NAME", help="an installed law (default: "
                     "controller.name of the params): " + ", ".join(controller_names()) +
                     "; 'external': no controller node is started, a node you start "
                     "answers the plant (docs/protocol.md)")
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
    run.add_argument("--single-process", action="store_true",
                     help="all nodes in one process on one thread (lockstep; the same "
                     "results and bags as the four-process graph)")
    _set_options(run)
    start = sub.add_parser("start", prog="scripts/start_cell.sh",
                           help="plant, trajectory, controller in the background")
    start.add_argument("--params", metavar="DIR")
    _set_options(start)
    stop = sub.add_parser("stop", prog="scripts/stop_cell.sh", help="stop a start_cell.sh cell")
    _namespace_option(stop)
    rep = sub.add_parser("replay", prog="scripts/replay.sh", help="republish a bag")
    rep.add_argument("bag", metavar="BAG_FOLDER")
    rep.add_argument("--rate", type=float, default=1.0)
    rep.add_argument("--loop", action="store_true")
    return ap


def _sets(args: argparse.Namespace) -> dict[str, Any]:
    from scara_control.config import check_controller_name
    from scara_control.overrides import parse_sets, route

    sets = parse_sets(args.set)
    if getattr(args, "controller", None) and args.controller != EXTERNAL:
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


def _wait_up(launcher: Launcher, until: Callable[[], bool]) -> NodeProcess | None:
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


def _remove_run(out: Path, existed: bool) -> None:
    """Undo prepare_run_dir: the folder it made, or what it put into the user's folder."""
    if not existed:
        shutil.rmtree(out, ignore_errors=True)
        return
    for e in out.iterdir():
        shutil.rmtree(e, ignore_errors=True) if e.is_dir() else e.unlink(missing_ok=True)


def _check_first(tag: str, source: Path, sets: dict[str, Any], iterations: int,
                 mode: str = "lockstep", experiment: bool = True) -> None:
    """Everything a node or the batch engine would refuse in the params plus `sets`
    (scara_cell.preflight), before anything starts."""
    with tempfile.TemporaryDirectory() as tmp:
        _, warning = check_params(write_params(Path(tmp), source, sets), iterations, mode,
                                  experiment)
    if warning:
        log(tag, f"warning: {warning}")


def cmd_run(args: argparse.Namespace, env: dict[str, str]) -> int:
    if args.iterations < 1:
        raise CellLaunchError(f"--iterations must be at least 1, got {args.iterations}")
    if args.single_process and args.realtime:
        raise CellLaunchError("--single-process runs lockstep only: a free-running plant "
                              "would hold the one thread the whole cell shares")
    if args.controller == EXTERNAL:
        for flag, given in (("--single-process", args.single_process),
                            ("--batch", args.batch), ("--memory", args.memory)):
            if given:
                raise CellLaunchError(f"--controller external cannot take {flag}: it is "
                                      "about the project's own controller node")
    domain = domain_id(env)
    args.namespace = check_namespace(args.namespace)
    sets = _sets(args)
    source = Path(args.params).absolute() if args.params else params_dir()
    mode = "realtime" if args.realtime else "lockstep"
    claim = DomainClaim(domain, args.namespace).claim(
        "run_experiment", f"launcher pid {os.getpid()}",
        meanwhile=lambda: _check_first("run_experiment", source, sets, args.iterations, mode))
    try:
        return _run(args, env, domain, sets, source, claim)
    finally:
        claim.release()


def _run(args: argparse.Namespace, env: dict[str, str], domain: int, sets: dict[str, Any],
         source: Path, claim: "DomainClaim") -> int:
    tag = "run_experiment"
    existed = bool(args.out) and Path(args.out).expanduser().absolute().is_dir()
    out = prepare_run_dir(args.out, args.force)
    claim.note(str(out))
    params = write_params(out, source, sets)
    (out / "logs").mkdir(exist_ok=True)
    mode = "realtime" if args.realtime else "lockstep"
    launcher = Launcher(tag, env, claim, lifeline=True)
    coord: NodeProcess | None = None
    client: ExperimentClient | None = None
    rc = 0
    death = ""
    try:
        if args.single_process:
            log(tag, f"ROS_DOMAIN_ID={domain}, {args.iterations} iterations -> {out} "
                "(single process)")
            coord = launcher.start("single_process_cell", [
                "--params", str(params), "--iterations", str(args.iterations),
                "--out", str(out), "--namespace", args.namespace],
                out / "logs" / "cell.log", tee=True)
        else:
            coord = _start_graph(launcher, params, out, mode, args.iterations, domain,
                                 args.namespace, args.controller == EXTERNAL)
            client = ExperimentClient(domain, args.iterations, str(out), args.namespace)
        got: list[Any] = []

        def finished() -> bool:  # the coordinator exited, or the goal's result came
            if coord.poll() is not None:
                return True
            if client is not None:
                try:
                    res = client.step()
                except GoalRejected as exc:
                    res = exc
                if res is not None:
                    got.append(res)
            return bool(got)

        dead = _wait_up(launcher, finished)
        if dead is None and got:  # the goal's verdict: 0 complete, 1 otherwise
            rc = 0 if getattr(got[0], "status", "") == "complete" else 1
            if isinstance(got[0], GoalRejected):
                log(tag, f"error: {got[0]}")
            launcher.stop([coord])
        elif dead is not None:
            started = any("cell up" in ln for ln in coord.lines)
            death = f"node /{dead.name} {describe_exit(dead.poll() or 0)}"
            rc = _report_death(tag, dead, "during the run" if started else "during start-up")
            launcher.stop([coord])
            if started:
                mark_failed(out, f"{death} during the run")
        else:
            rc = coord.wait()
            if rc not in (0, 1, 2):  # not its own verdict: killed, or a crash
                death = f"node /{coord.name} {describe_exit(rc)}"
                rc = _report_death(tag, coord, "during the run")
                mark_failed(out, death)
    except Stop as stop:
        log(tag, f"{stop} received: stopping the coordinator, then the cell")
        if coord is not None:
            launcher.stop([coord])
        rc = 128 + stop.signum
    finally:
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
        if client is not None:
            client.close()
        info = launcher.stop()
        launcher.close()
        if info.get("escalated"):
            log(tag, f"nodes needed {', '.join(info['escalated'])} to stop")
    if rc != 0 and not (out / "summary.json").exists():
        _remove_run(out, existed)  # a failed start leaves no run folder (the error is shown)
        return rc
    if rc != 0:
        if not death and rc < 128:
            log(tag, f"coordinator failed ({describe_exit(rc)}); node logs in {out / 'logs'}")
        log(tag, f"run folder: {out}")
        return rc
    if args.batch:
        rc = _compare_batch(out, params, args.iterations, mode)
    log(tag, f"run folder: {out}")
    return rc


def _start_graph(launcher: Launcher, params: Path, out: Path, mode: str, iterations: int,
                 domain: int, namespace: str = "", external: bool = False) -> NodeProcess:
    """The four-process graph (and the viewer); returns the coordinator. In a namespace
    the nodes read namespaced copies of the run's params files (logs/namespaced_params).
    `external`: no controller node (the user's answers the plant)."""
    def args(n: str) -> list[str]:
        return ros_args(params, n, namespace, out / "logs" / "namespaced_params")

    launcher.start("plant", [*args("plant"), "-p", f"mode:={mode}"],
                   out / "logs" / "plant.log")
    launcher.start("trajectory", args("trajectory"), out / "logs" / "trajectory.log")
    if not external:
        launcher.start("controller", args("controller"), out / "logs" / "controller.log")
    launcher.start("viewer", args("viewer"), out / "logs" / "viewer.log")
    where = f" namespace {namespace}" if namespace else ""
    log(launcher.tag, f"ROS_DOMAIN_ID={domain}{where}, {iterations} iterations -> {out}"
        + (" (external controller: start your node, docs/protocol.md)" if external else ""))
    extra = ["-p", "external_controller:=true"] if external else []
    # a serving coordinator: the experiment is this launcher's goal (experiment_client)
    return launcher.start("coordinator", [
        *args("coordinator"), "-p", f"iterations:={iterations}",
        "-p", f"out_dir:={out}", "-p", f"mode:={mode}", "-p", f"params_dir:={params}",
        "-p", "serve:=true", *extra], out / "logs" / "coordinator.log", tee=True,
        quiet=(SERVING,))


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


def cmd_start(args: argparse.Namespace, env: dict[str, str]) -> int:
    tag = "start_cell"
    domain = domain_id(env)
    ns = args.namespace = check_namespace(args.namespace)
    sets = _sets(args)
    source = Path(args.params).absolute() if args.params else params_dir()
    state = state_dir(domain, ns)
    claim = DomainClaim(domain, ns).claim("start_cell", str(state),
                                      meanwhile=lambda: _check_first(
                                          "start_cell", source, sets, 1, experiment=False))
    launcher = Launcher(tag, env, claim)
    try:
        state.mkdir(parents=True, exist_ok=True)
        params = state / "params"
        if params.exists():
            shutil.rmtree(params)
        write_params(state, source, sets)
        for n in CELL_NODES:
            launcher.start(n, ros_args(params, n, ns, state / "namespaced_params"),
                           state / f"{n}.log")
        # the coordinator serves experiment goals (<ns>/coordinator/run_experiment)
        coord = launcher.start("coordinator", [
            *ros_args(params, "coordinator", ns, state / "namespaced_params"),
            "-p", "serve:=true", "-p", f"params_dir:={params}"], state / "coordinator.log")
        names = (*CELL_NODES, "coordinator")
        missing = wait_for_nodes(domain, CELL_NODES, 60.0,
                                 lambda: launcher.dead(names) is not None, ns)
        log_file = state / "coordinator.log"
        end = time.monotonic() + 120.0  # its experiment setup, then the cell's bring-up
        while not missing and launcher.dead(names) is None and time.monotonic() < end and \
                SERVING not in (log_file.read_text(errors="replace")
                                                if log_file.is_file() else ""):
            check_stop()
            time.sleep(0.05)
        if not missing and coord.poll() is None and time.monotonic() >= end:
            missing = ["coordinator (not serving after 120 s)"]
        dead = launcher.dead(names)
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
    print(f"cell started ({claim.label}); logs in {state}; stop: scripts/stop_cell.sh"
          + (f" --namespace {ns}" if ns else ""), flush=True)
    print(f"experiments: ros2 action send_goal --feedback {ns.rstrip('/')}/coordinator/"
          "run_experiment scara_interfaces/action/RunExperiment \"{iterations: 3}\"",
          flush=True)
    return 0


def cmd_stop(args: argparse.Namespace, env: dict[str, str]) -> int:
    domain = domain_id(env)
    claim = DomainClaim(domain, check_namespace(args.namespace))
    with claim.locked():
        doc = claim.read()
        if doc.get("kind") not in (None, "start_cell"):
            if claim.launcher_alive(doc):
                raise CellLaunchError(f"{claim.label} runs a {doc['kind']} "
                                      f"({doc.get('where')}), not a started cell: stop "
                                      "that instead")
            print(claim.recover(doc, "stop_cell"), flush=True)  # its launcher died
            return 0
        pgids = claim.groups(doc)
        if not pgids:
            claim.path.unlink(missing_ok=True)
            print(f"no cell running for {claim.label}", flush=True)
            return 0
        info = stop_groups(pgids)
        claim.path.unlink(missing_ok=True)
    extra = f"; needed {', '.join(info['escalated'])}" if info["escalated"] else ""
    print(f"cell stopped ({len(pgids)} nodes in {info['seconds']:.2f} s{extra})", flush=True)
    return 0


def cmd_replay(args: argparse.Namespace, env: dict[str, str]) -> int:
    from scara_cell.replay import read_bag

    domain_id(env)
    bag = Path(args.bag).expanduser().absolute()
    if not args.rate > 0:
        raise CellLaunchError(f"--rate must be positive, got {args.rate}")
    read_bag(bag)  # refuse a truncated or mislabelled bag before starting a node
    launcher = Launcher("replay", env, lifeline=True)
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
        launcher.close()
    return rc


COMMANDS = {"run": cmd_run, "start": cmd_start, "stop": cmd_stop, "replay": cmd_replay}


def main(argv: Sequence[str] | None = None) -> int:
    install_stop_signals()
    args = parser().parse_args(argv)
    env = dict(os.environ)
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    env["PYTHONUNBUFFERED"] = "1"
    env = node_env(env)
    os.environ.update(env)  # this process's own graph looks use the same profile
    tag = {"run": "run_experiment", "start": "start_cell", "stop": "stop_cell",
           "replay": "replay"}[args.command]
    try:
        return COMMANDS[args.command](args, env)
    except (CellLaunchError, ParameterError, LawPluginError) as exc:
        log(tag, f"error: {exc}")
        return 2
    except ValueError as exc:  # a refused bag, a bad path (ReplayError, PathError, ...)
        log(tag, f"error: {exc}")
        return 2
    except Stop as stop:
        return 128 + stop.signum
    except SystemError as exc:  # Stop raised inside a C extension's callback
        if isinstance(exc.__cause__, Stop):
            return 128 + exc.__cause__.signum
        raise
    except OSError as exc:
        log(tag, f"error: {exc}")
        return 1


if __name__ == "__main__":
    sys.exit(main())
