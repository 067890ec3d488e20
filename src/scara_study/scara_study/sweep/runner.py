"""Run a sweep's points on Dask (a LocalCluster by default) and store each as it finishes.

Default: a LocalCluster on 127.0.0.1 with one single-threaded worker process per core. The
workers' BLAS/OpenMP pools are pinned to one thread (OMP_NUM_THREADS, OPENBLAS_NUM_THREADS,
MKL_NUM_THREADS = 1, Dask's nanny pre-spawn environment, set here explicitly), so N
workers use N cores. `scheduler="tcp://HOST:8786"` uses an existing cluster instead
(`dask scheduler`, `dask worker tcp://HOST:8786 --nthreads 1 --nworkers N`; start those
workers with the same variables set to 1). `workers=0` runs the points in this process
without Dask (debugging, tests).

A write that fails (a full disk) stops the sweep: the table keeps the points of its last
consistent write, summary.json is rewritten as 'failed' with the reason (room for it is
held in the folder's RESERVE_FILE while the sweep runs), and a SweepWriteError says so.

The fuzzy surface (~1.4 s to build) is cached per process and on disk
(scara_control.fuzzy.surface, $SCARA_CACHE_DIR): a worker loads it once, from disk, and
keeps it for all its points.
"""

from __future__ import annotations

import errno
import logging
import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterator, Sequence

from scara_common.bench_stamp import bench_stamp
from scara_control.engine import scenario_dict
from scara_study.sweep.point import ERROR, OK, PointResult, run_point
from scara_study.sweep.spec import Point, Spec, expand, resolved_params
from scara_study.sweep.store import (Store, SweepWriteError, previous_calls,
                                       write_sweep_summary)

BLAS_ENV = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
FLUSH_SECONDS = 1.0  # results.parquet and summary.json rewritten at most this often
RESERVE_MIN = 64 * 1024  # bytes held for the final summary.json: at least this, and
RESERVE_FACTOR = 2  # this many times the first summary.json's size
ENGINES = ("batch", "ros")  # batch: the engine on Dask; ros: goals on running cells


@dataclass
class Outcome:
    """What a sweep call did."""

    points: int  # in the spec
    skipped: int  # finished before this call (resume)
    ran: int  # run by this call
    counts: dict[str, int]  # ok / failed / error over the whole table
    status: str  # complete, interrupted
    wall_seconds: float
    cluster_seconds: float  # starting (or connecting to) the cluster
    workers: int


def _loadavg() -> float | None:
    return os.getloadavg()[0] if hasattr(os, "getloadavg") else None


def default_workers() -> int:
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else \
        (os.cpu_count() or 1)


def run_sweep(spec: Spec, out: str | Path, workers: int | None = None,
              scheduler: str | None = None, progress: bool = True, engine: str = "batch",
              cells: Sequence[int] = ()) -> Outcome:
    """Run every point of `spec` not yet finished in `out`; returns the Outcome.
    A KeyboardInterrupt stops the sweep: the table keeps the points done, summary.json
    says 'interrupted', and the interrupt propagates. A failed write (disk full) stops it
    too: summary.json says 'failed' with the reason, and a SweepWriteError (one line: the
    file, the points kept, the summary's state) propagates. `engine` 'ros': the points
    are goals on cells started on the ROS_DOMAIN_IDs `cells` (sweep/ros_engine.py)."""
    t0 = time.perf_counter()
    pts = expand(spec)
    if engine not in ENGINES:
        raise ValueError(f"engine {engine!r} is not one of: {', '.join(ENGINES)}")
    if engine == "ros":  # before the folder is touched
        from scara_study.sweep.ros_engine import check_points

        if not cells:
            raise ValueError("--engine ros needs --cells (ROS_DOMAIN_IDs, e.g. 41,42)")
        check_points(spec, pts)
    folder = Path(out)
    try:
        store = Store(folder, spec, pts)
    except SweepWriteError as exc:
        raise _write_error(exc, folder, "nothing was run", None) from exc
    done = store.finished()
    todo = [p for p in pts if p.key not in done]
    n_workers = default_workers() if workers is None else workers
    if engine == "ros":
        n_workers, scheduler = len(cells), "cells " + ",".join(map(str, cells))
    info: dict[str, Any] = {"spec": spec.as_dict(), "engine": engine,
                            "scheduler": scheduler or ("local" if n_workers else "in-process"),
                            "points_total": len(pts),
                            "points_skipped": len(pts) - len(todo),
                            "base": _base(spec, pts),
                            "points": [{"point": p.key, "law": p.law, "draw": p.draw,
                                        "values": dict(p.values)} for p in pts]}
    state = {"status": "running", "cluster_seconds": 0.0, "point_seconds": 0.0, "ran": 0}
    calls = previous_calls(folder)  # one entry per call into this folder (resumes)
    started = time.strftime("%Y-%m-%dT%H:%M:%S%z")
    load_before = _loadavg()

    def summary(counts: dict[str, int] | None = None) -> int:
        call = {"started": started, "machine": bench_stamp()["machine"],
                "status": state["status"],
                "workers": state.get("workers", n_workers),
                "scheduler": info["scheduler"], "points_run": state["ran"],
                "wall_seconds": time.perf_counter() - t0,
                "cluster_seconds": state["cluster_seconds"],
                "point_seconds_sum": state["point_seconds"],
                "loadavg_1min": [load_before, _loadavg()]}  # other users of the cores
        extra = {state["status"]: state["reason"]} if "reason" in state else {}
        return write_sweep_summary(folder, {
            **info, "status": state["status"], **extra,
            "counts": store.counts() if counts is None else counts,
            "calls": calls + [call]}).stat().st_size

    bar = _Bar(len(todo), progress)
    if engine == "ros":
        from scara_study.sweep.ros_engine import run_on_cells

        results = run_on_cells(spec, pts, todo, folder, cells, state)
    else:
        results = _execute(todo, n_workers, scheduler, state)
    last = time.perf_counter()
    try:
        store.reserve(max(RESERVE_MIN, RESERVE_FACTOR * summary()))
        for res in results:
            # the table and the sweep's summary at most every FLUSH_SECONDS: rewriting and
            # fsyncing them for every point kept the client busy on a 2-core machine
            now = time.perf_counter()
            flush = now - last >= FLUSH_SECONDS or state["ran"] + 1 == len(todo)
            store.add(res, flush=flush)
            state["ran"] += 1
            state["point_seconds"] += res.seconds
            bar.update(res)
            if flush:
                summary()
                last = now
        store.write()
        store.release()
        state["status"] = "complete"
        summary()
    except KeyboardInterrupt:
        state["status"] = "interrupted"
        store.release()
        store.write()
        summary()
        raise
    except RuntimeError as exc:  # --engine ros: a cell could not be started (CellStartError)
        state["status"], state["reason"] = "failed", str(exc)
        store.release()
        store.write()
        summary()
        raise
    except SweepWriteError as exc:
        state["status"], state["reason"] = "failed", str(exc)
        store.release()  # room for the summary below
        kept = store.counts(store.on_disk)
        try:
            summary(kept)
            said = "summary.json says failed"
        except SweepWriteError as again:
            said = f"summary.json could not be rewritten either ({again})"
        raise _write_error(exc, folder, f"{sum(kept.values())} of {len(pts)} points kept in "
                           f"{folder / 'results.parquet'}", said) from exc
    finally:
        results.close()  # stops the cluster now, not when the traceback is dropped
        bar.close()
    return Outcome(len(pts), len(pts) - len(todo), state["ran"], store.counts(),
                   "complete", time.perf_counter() - t0, state["cluster_seconds"],
                   state.get("workers", n_workers))


def _write_error(exc: SweepWriteError, folder: Path, kept: str,
                 said: str | None) -> SweepWriteError:
    """The one line of a failed write: what failed, what is kept, what the summary says."""
    what = "disk full" if exc.errno == errno.ENOSPC else "write failed"
    err = SweepWriteError(f"{what}: {exc}; {kept}" + (f"; {said}" if said else ""))
    err.errno = exc.errno
    return err


def _base(spec: Spec, pts: Sequence[Point]) -> dict[str, Any]:
    """The resolved parameters shared by every point (each point's own summary.json has
    them all; the sweep's lists each point's swept values beside these)."""
    if not pts:
        return {}
    first = resolved_params(pts[0].config)
    varying = {k for p in pts[1:] for k, v in resolved_params(p.config).items()
               if first.get(k) != v}
    return {"resolved": {k: v for k, v in first.items() if k not in varying},
            "varying": sorted(varying), "files": scenario_dict(pts[0].config)["files"]}


def _execute(todo: Sequence[Point], n_workers: int, scheduler: str | None,
             state: dict[str, Any]) -> Iterator[PointResult]:
    if not todo:
        return
    if n_workers == 0 and scheduler is None:
        for p in todo:
            yield run_point(p)
        return
    from distributed import Client, LocalCluster, as_completed
    import dask

    t0 = time.perf_counter()
    os.environ.update(BLAS_ENV)  # inherited by spawned workers (and the nanny sets them)
    cluster = client = None
    futures: list[Any] = []
    try:
        with dask.config.set({"distributed.nanny.pre-spawn-environ": {
                **dask.config.get("distributed.nanny.pre-spawn-environ", {}), **BLAS_ENV}}):
            if scheduler is None:
                cluster = LocalCluster(n_workers=n_workers, threads_per_worker=1,
                                       processes=True, host="127.0.0.1",
                                       dashboard_address=None,
                                       # a lost worker is an 'error' row with its reason;
                                       # Dask's own log would only add shutdown noise
                                       silence_logs=logging.CRITICAL)
            client = Client(scheduler or cluster)
        client.run(_warm)  # imports on every worker: part of the start, not of a point
        state["cluster_seconds"] = time.perf_counter() - t0
        state["workers"] = len(client.nthreads())
        futures = [client.submit(run_point, p, key=f"sweep-point-{p.key}", pure=False)
                   for p in todo]
        by_key = {f.key: p for f, p in zip(futures, todo)}
        for fut in as_completed(futures):
            try:
                yield fut.result()
            except Exception as exc:  # noqa: BLE001 - a lost worker: recorded, run on resume
                yield PointResult(by_key[fut.key], ERROR, f"{type(exc).__name__}: {exc}")
            fut.release()
    finally:  # cancel, then stop the workers before the scheduler (no heartbeat errors)
        if client is not None and futures:
            client.cancel(futures)
        if cluster is not None:
            cluster.close()
        if client is not None:
            client.close()


def _warm() -> None:
    """Import the engine and the fuzzy package in a worker (about a second, once)."""
    import scara_control.fuzzy  # noqa: F401
    import scara_study.sweep.point  # noqa: F401


class _Bar:
    """tqdm bar: points done / failed, ETA."""

    def __init__(self, total: int, enabled: bool):
        self.bar = None
        self.bad = 0
        if enabled and total:
            from tqdm import tqdm
            self.bar = tqdm(total=total, unit="point", desc="sweep", dynamic_ncols=True)

    def update(self, res: PointResult) -> None:
        if res.status != OK:
            self.bad += 1
        if self.bar is not None:
            self.bar.set_postfix(failed=self.bad, refresh=False)
            self.bar.update(1)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()

