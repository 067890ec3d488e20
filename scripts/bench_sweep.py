"""Benchmark of the Dask sweeps: writes bench/results_sweep.json.

On one spec (2 laws x 8 draws x 15 iterations, as in the study: 16 points), all in the
same run:
- bare: the points' experiments run in this process with engine.build_setup + run (the
  reference of every ratio);
- in-process sweep (--workers 0): the sweep's own bookkeeping (table, summaries) on top;
- LocalCluster with 1 and with 2 workers, twice each, alternating (the better of the two
  counts): cluster start (workers' imports included), then points per second; the goal is
  >= 1.8x for 2 workers against 1 on 2 cores (other users of the machine lower it: the load
  average is reported);
- resume of the finished sweep: no point runs, no cluster starts;
- fuzzy surface: a fresh build against the disk cache a new worker reads.
Run from the repository root or anywhere: `.venv/bin/python scripts/bench_sweep.py`.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
import time
from pathlib import Path
from scara_common.bench_stamp import bench_stamp

ROOT = Path(__file__).resolve().parents[1]
SPEC = {"laws": ["fuzzy_adaptive_ilc", "pd_ilc"], "iterations": 15,
        "draws": {"count": 8, "seed": 11, "parameters": {
            f"nominal.mismatch.{m}": {"uniform": [0.85, 1.15]}
            for m in ("m_b", "m_l", "m_1", "m_2")}}}


def _sweep(spec, out: Path, workers: int) -> dict:
    from scara_study.sweep import run_sweep

    t0 = time.perf_counter()
    res = run_sweep(spec, out, workers=workers, progress=False)
    wall = time.perf_counter() - t0
    work = wall - res.cluster_seconds
    return {"workers": workers, "points_run": res.ran, "wall_s": wall,
            "cluster_up_s": res.cluster_seconds, "after_cluster_s": work,
            "points_per_s": res.ran / work if work > 0 and res.ran else None}


def _surface() -> dict:
    from scara_control.config import load_experiment
    from scara_control.fuzzy import FuzzyScheduler, surface

    cfg = load_experiment().fuzzy
    inf = FuzzyScheduler(cfg).inference
    t0 = time.perf_counter()
    table = surface.build_surface_table(inf, cfg.surface_resolution)
    build = time.perf_counter() - t0
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "s.npz"
        surface._save(path, table)
        t0 = time.perf_counter()
        loaded = surface._load(path, cfg.surface_resolution)
        load = time.perf_counter() - t0
    return {"build_s": build, "disk_load_s": load, "load_ok": loaded is not None,
            "build_over_load": build / load}


def main() -> None:
    from scara_control import engine
    from scara_study.sweep import expand, parse_spec

    load0 = os.getloadavg()
    spec = parse_spec(SPEC)
    pts = expand(spec)
    engine.run(engine.build_setup(pts[0].config))  # warm: imports, the fuzzy surface
    t0 = time.perf_counter()
    for p in pts:
        engine.run(engine.build_setup(p.config))
    bare = time.perf_counter() - t0
    tmp = Path(tempfile.mkdtemp(prefix="bench_sweep_"))
    try:
        inproc = _sweep(spec, tmp / "w0", 0)
        runs = {1: [], 2: []}
        for k, w in enumerate((2, 1, 2, 1)):
            runs[w].append(_sweep(spec, tmp / f"w{w}_{k}", w))
        one, two = (max(runs[w], key=lambda r: r["points_per_s"]) for w in (1, 2))
        resume = _sweep(spec, tmp / "w2_0", 2)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    n = len(pts)
    out = {
        "points": n, "iterations": spec.iterations, "laws": list(spec.laws),
        "cpus": len(os.sched_getaffinity(0)), "loadavg_before": load0,
        "loadavg_after": os.getloadavg(),
        "bare_engine_s_per_point": bare / n,
        "in_process_sweep": inproc, "local_1_worker": one, "local_2_workers": two,
        "points_per_s_all_tries": {f"{w}_workers": [r["points_per_s"] for r in runs[w]]
                                   for w in (1, 2)},
        "resume_finished": resume,
        "speedup_2_vs_1_workers": two["points_per_s"] / one["points_per_s"],
        "speedup_goal": 1.8,
        "ratio_cluster_up_to_bare_point": two["cluster_up_s"] / (bare / n),
        "ratio_in_process_sweep_to_bare": inproc["wall_s"] / bare,
        "ratio_1_worker_point_to_bare_point": (one["after_cluster_s"] / n) / (bare / n),
        "ratio_resume_to_bare_sweep": resume["wall_s"] / bare,
        "fuzzy_surface": _surface(),
    }
    print(f"{n} points; bare engine {bare / n * 1e3:.0f} ms per point; load average "
          f"{load0[0]:.2f} -> {out['loadavg_after'][0]:.2f} on {out['cpus']} cpus")
    for k in ("in_process_sweep", "local_1_worker", "local_2_workers", "resume_finished"):
        r = out[k]
        pps = f"{r['points_per_s']:.2f}" if r["points_per_s"] else "-"
        print(f"{k:18s} wall {r['wall_s']:6.2f} s  cluster up {r['cluster_up_s']:5.2f} s  "
              f"points run {r['points_run']:3d}  points/s {pps}")
    print(f"2 workers / 1 worker: {out['speedup_2_vs_1_workers']:.2f}x (goal >= 1.8x); "
          f"cluster up = {out['ratio_cluster_up_to_bare_point']:.1f} bare points; "
          f"1-worker point = {out['ratio_1_worker_point_to_bare_point']:.2f} x bare; "
          f"resume = {out['ratio_resume_to_bare_sweep']:.3f} x the bare sweep")
    fs = out["fuzzy_surface"]
    print(f"fuzzy surface: build {fs['build_s']:.2f} s, disk load {fs['disk_load_s'] * 1e3:.1f}"
          f" ms ({fs['build_over_load']:.0f}x)")
    (ROOT / "bench").mkdir(exist_ok=True)
    (ROOT / "bench" / "results_sweep.json").write_text(
        json.dumps({**bench_stamp(), **out}, indent=2) + "\n")


if __name__ == "__main__":
    main()
