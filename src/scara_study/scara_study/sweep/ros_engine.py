"""`--engine ros`: a sweep's points as experiment goals on running cells (issue 21, item 5).

`--cells 41,42`: the ROS_DOMAIN_IDs of the cells. The sweep starts one cell per domain
itself (scripts/start_cell.sh, with the spec's params_dir and its `set` values: the cell's
own parameters, so a cell already running there is refused, as start_cell.sh refuses it)
and stops them at the end (scripts/stop_cell.sh), also after an error or Ctrl-C. Each point
is one goal of /coordinator/run_experiment (scara_interfaces/action/RunExperiment): the
point's law, its overrides ("key=value" as --set takes them, each checked to read back as
the same value), the spec's iterations, and its run folder <out>/ros/<point>; the cell
applies them through its nodes' `params_dir` (scara_cell.experiment_server). A free cell
takes the next point; the result (the iterations of summary.json, exact JSON floats) is
the same PointResult as the batch engine's, so results.parquet gets the same rows: lockstep,
the same errors bit for bit. Status: complete -> ok; failed (a divergence, a refused
value: 'rejected') -> failed with the cell's reason; anything else (a cell that stopped
answering) -> error, run again on resume.

A running cell's path is fixed: a spec whose points differ in the path's (trajectory),
the coordinator's or the viewer's parameters is refused before any cell starts.
"""

from __future__ import annotations

import json
import os
import shutil
import socket
import subprocess
import sys
import time
from pathlib import Path
from typing import Any, Iterator, Sequence

from scara_common.paths import source_root
from scara_control.metrics import IterationErrors
from scara_study.sweep.point import ERROR, FAILED, OK, PointResult
from scara_study.sweep.spec import Point, Spec, SweepSpecError

RUNS_DIR = "ros"  # <out>/ros/<point>: each goal's run folder
CELL_FIXED = ("trajectory", "coordinator", "viewer")  # a running cell's own parameters
START_TIMEOUT = 180.0  # [s] start_cell.sh, per cell
GOAL_SECONDS = 60.0  # [s] a goal's answer: this plus this per iteration


def parse_cells(text: str) -> list[int]:
    """[41, 42] of '41,42'; SweepSpecError for anything else."""
    try:
        cells = [int(x) for x in text.split(",") if x.strip()]
    except ValueError:
        cells = []
    if not cells or len(set(cells)) != len(cells) or any(not 0 <= c <= 232 for c in cells):
        raise SweepSpecError(f"--cells {text!r}: give distinct ROS_DOMAIN_IDs 0-232, e.g. "
                             "41,42")
    return cells


def set_item(name: str, value: Any) -> str:
    """'name=value' that --set (scara_control.overrides.parse_sets) reads back as `value`."""
    from scara_control.overrides import parse_sets

    def text(v: Any) -> str:
        if isinstance(v, float):
            return repr(v)  # shortest round trip ('1e-05' is a double for rcl too)
        if isinstance(v, (list, tuple)):
            return "[" + ", ".join(text(x) for x in v) + "]"
        return json.dumps(v)

    item = f"{name}={text(value)}"
    back = parse_sets([item]).get(name)
    if back != (list(value) if isinstance(value, tuple) else value) or \
            type(back) is not (list if isinstance(value, tuple) else type(value)):
        raise SweepSpecError(f"--engine ros: {name} = {value!r} does not survive --set's "
                             f"parsing (reads back as {back!r})")
    return item


def check_points(spec: Spec, pts: Sequence[Point]) -> dict[str, Any]:
    """The overrides every cell starts with (the spec's `set`); SweepSpecError when the
    points differ in what a running cell cannot change."""
    from scara_control.overrides import route

    for p in pts:
        for node in CELL_FIXED:
            mine, first = route(p.overrides)[node], route(pts[0].overrides)[node]
            if mine != first:
                names = sorted(k for k in {*mine, *first} if mine.get(k) != first.get(k))
                raise SweepSpecError(f"--engine ros: the points differ in {', '.join(names)} "
                                     f"(/{node}'s parameters), which a running cell cannot "
                                     "change; use the batch engine")
    return dict(spec.fixed)


class CellStartError(RuntimeError):
    """A cell of --cells could not be started (its script's last lines)."""


def _scripts(name: str, domains: Sequence[int], args: Sequence[str], timeout: float
             ) -> list[int]:
    """Run scripts/`name` for each domain at once; the domains it succeeded on, and a
    CellStartError for the first that failed (after all ended)."""
    root = source_root() or Path.cwd()
    procs = [(d, subprocess.Popen([str(root / "scripts" / name), *args], text=True,
                                  env={**os.environ, "ROS_DOMAIN_ID": str(d)},
                                  stdout=subprocess.PIPE, stderr=subprocess.PIPE))
             for d in domains]
    ok, why = [], ""
    for d, p in procs:
        try:
            out, err = p.communicate(timeout=timeout)
        except subprocess.TimeoutExpired:
            p.kill()
            out, err = p.communicate()
            p.returncode = p.returncode or -9
        if p.returncode == 0:
            ok.append(d)
        elif not why:
            last = (err.strip() or out.strip()).splitlines()[-3:]
            why = (f"{name} on ROS_DOMAIN_ID={d} failed (exit {p.returncode}): "
                   + " / ".join(last))
    if why:
        err_ = CellStartError(why)
        err_.ok = ok  # type: ignore[attr-defined]
        raise err_
    return ok


def result_of(point: Point, res: Any, seconds: float, domain: int) -> PointResult:
    """The PointResult of a goal's result (the batch engine's fields)."""
    text = getattr(res, "summary_json", "")  # else the run folder's file (the same text)
    summary = Path(res.run_folder) / "summary.json"
    doc = json.loads(text) if text else json.loads(summary.read_text()) \
        if summary.is_file() else {}
    its = [IterationErrors.from_dict(d) for d in doc.get("iterations", [])]
    status = OK if res.status == "complete" else FAILED if res.status in (
        "failed", "rejected") else ERROR
    extra: dict[str, Any] = {"stability": doc.get("stability"),
                             "seconds_per_iteration": doc.get("seconds_per_iteration"),
                             "learning_events": doc.get("learning_events", []),
                             "run_folder": res.run_folder, "cell_status": res.status,
                             "engine": "ros",  # the point's summary.json: run on a cell
                             "worker": {"host": socket.gethostname(),
                                        "pid": f"ros_domain_{domain}"}}
    return PointResult(point, status, "" if status == OK else res.reason, its,
                       doc.get("dt", point.config.path.dt), doc.get("samples", 0), extra,
                       seconds)


def run_on_cells(spec: Spec, pts: Sequence[Point], todo: Sequence[Point], folder: Path,
                 cells: Sequence[int], state: dict[str, Any]) -> Iterator[PointResult]:
    """Start the cells, run `todo` as goals, yield each PointResult as it comes, stop
    the cells (also when the caller stops early)."""
    fixed = check_points(spec, pts)
    if not todo:
        return
    start_args = (["--params", str(spec.params_dir)] if spec.params_dir else [])
    for k, v in fixed.items():
        start_args += ["--set", set_item(k, v)]
    t0 = time.perf_counter()
    started: list[int] = []
    clients: list[Any] = []  # scara_cell.goal_client.GoalClient
    try:
        try:
            started = _scripts("start_cell.sh", cells, start_args, START_TIMEOUT)
        except CellStartError as exc:
            started = exc.ok  # type: ignore[attr-defined]  (stopped below)
            raise
        from scara_cell.goal_client import GoalClient

        clients = [GoalClient(d) for d in cells]
        end = time.monotonic() + 60.0
        while not all(c.client.server_is_ready() for c in clients):
            for c in clients:
                c.executor.spin_once(timeout_sec=0.01)
            if time.monotonic() > end:
                raise CellStartError("a cell's /coordinator/run_experiment did not appear")
        state["cluster_seconds"] = time.perf_counter() - t0
        state["workers"] = len(clients)
        queue = list(todo)
        limit = GOAL_SECONDS * (1 + spec.iterations)
        while queue or any(c.point is not None for c in clients):
            for c in clients:
                if c.point is None and queue and not c.lost:
                    p = queue.pop(0)
                    run = folder / RUNS_DIR / p.key
                    shutil.rmtree(run, ignore_errors=True)  # an unfinished earlier try
                    over = [set_item(k, v) for k, v in p.overrides.items()
                            if k != "controller.name"]
                    c.send(p, p.law, spec.iterations, over, run)
                if c.point is None:
                    continue
                try:
                    res = c.poll()
                except RuntimeError as exc:
                    res = exc
                seconds = time.perf_counter() - c.t0
                if res is None and seconds > limit:
                    res, c.lost = RuntimeError(f"cell {c.domain}: no result in "
                                               f"{limit:g} s"), True
                if res is None:
                    continue
                p, c.point = c.point, None
                yield (PointResult(p, ERROR, str(res)) if isinstance(res, Exception)
                       else result_of(p, res, seconds, c.domain))
            if all(c.lost for c in clients) and queue:
                for p in queue:
                    yield PointResult(p, ERROR, "no cell left that answers")
                queue = []
    finally:
        for c in clients:
            c.close()
        if started:
            try:
                _scripts("stop_cell.sh", started, [], 60.0)
            except CellStartError as exc:
                print(f"warning: {exc}", file=sys.stderr, flush=True)
