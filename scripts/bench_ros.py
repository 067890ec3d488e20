#!/usr/bin/env python3
"""Benchmark of the ROS cell: sim time / wall time of the lockstep four-node graph.

In one run: the batch engine (in-process, same params) and the ROS graph (plant, trajectory,
controller, coordinator as separate processes) for 15 iterations each; the ROS figure
excludes start-up (the coordinator's clock starts once the cell answers). Also the per-step
compute floor (plant step + control law, in-process) and, for reference, the same graph with
the cheap feedforward_pd law (transport cost without the fuzzy law). Writes
bench/results_ros.json. Goal (issue 5): ROS sim/wall >= 1.0 on this machine.
"""

from __future__ import annotations

import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "tests"))
ITERATIONS = 15
GOAL = 1.0


def batch(iterations: int) -> dict:
    from scara_control.config import load_experiment
    from scara_control.engine import build_setup

    from scara_control.engine import run_iteration

    setup = build_setup(load_experiment(iterations=iterations))
    n = setup.reference.n_samples
    error, done, t0 = None, 0, time.perf_counter()
    try:
        for k in range(1, iterations + 1):
            run_iteration(setup.controller, setup.simulator, setup.reference, k)
            done = k
    except ValueError as exc:  # DivergenceError: timing over the iterations completed
        error = str(exc)
    wall = time.perf_counter() - t0
    sim = max(done, 1) * (n - 1) * setup.reference.dt
    # per-step floor: plant step + control law of a first iteration, timed in-process
    fresh = build_setup(load_experiment(iterations=1))
    ctrl, simu, ref = fresh.controller, fresh.simulator, fresh.reference
    simu.reset(np.concatenate([ref.q[0], ref.dq[0]]), 1)
    ctrl.reset_iteration()
    t_law = t_plant = 0.0
    for k in range(n - 1):
        q, dq = simu.measure()
        t0 = time.perf_counter()
        tau = ctrl.command(k, q, dq)
        t1 = time.perf_counter()
        simu.step(tau)
        t_law += t1 - t0
        t_plant += time.perf_counter() - t1
    return {"sim_to_wall": sim / wall, "seconds_per_iteration": wall / max(done, 1),
            "iterations_completed": done, "error": error,
            "law_us": t_law / (n - 1) * 1e6, "plant_step_us": t_plant / (n - 1) * 1e6}


def ros(iterations: int, controller: str | None, domain: int, viewer: bool = False) -> dict:
    from ros_helpers import Cell, coordinator_cmd, ros_env

    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        extra = {"controller": ["-p", f"controller.name:={controller}"]} if controller else {}
        cell = Cell(domain, tmp / "logs", extra=extra, viewer=viewer)
        try:
            res = subprocess.run(coordinator_cmd(tmp / "run", iterations), env=ros_env(domain),
                                 capture_output=True, text=True, timeout=600)
        finally:
            cell.stop()
        if res.returncode != 0:  # e.g. divergence: timing from the progress lines
            walls = [float(ln.split(" wall ")[1].split()[0]) for ln in res.stdout.splitlines()
                     if ln.startswith("iteration ") and " wall " in ln]
            sim = len(walls) * 0.25
            return {"sim_to_wall": sim / sum(walls) if walls else 0.0,
                    "seconds_per_iteration": float(np.mean(walls)) if walls else 0.0,
                    "iterations_completed": len(walls), "error": res.stderr.strip()[-300:],
                    "step_period_us_p50": 0.0, "step_period_us_p99": 0.0, "law_us_p50": 0.0}
        doc = json.loads((tmp / "run" / "summary.json").read_text())
    period = [t["controller"]["period_us"]["p50"] for t in doc["timing"]]
    p99 = [t["controller"]["period_us"]["p99"] for t in doc["timing"]]
    law = [t["controller"]["compute_us"]["p50"] for t in doc["timing"]]
    return {"sim_to_wall": doc["sim_to_wall"], "seconds_per_iteration":
            doc["seconds_per_iteration"], "step_period_us_p50": float(np.median(period)),
            "step_period_us_p99": float(np.median(p99)), "law_us_p50": float(np.median(law)),
            "final_e_max_deg": doc["iterations"][-1]["e_max_deg"],
            "iterations_completed": len(doc["iterations"]), "error": None}


def main() -> int:
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    domain = int(os.environ.get("BENCH_ROS_DOMAIN_ID", "97"))
    subprocess.run([str(REPO / "scripts" / "build_ws.sh")], check=True)  # no-op if built
    load_before = os.getloadavg()[0]
    b = batch(ITERATIONS)
    r = ros(ITERATIONS, None, domain)
    pd = ros(ITERATIONS, "feedforward_pd", domain)
    # the viewer node (/robot_markers) beside the cell: step period with / without it,
    # the without-run repeated after, so drift in the machine's load shows
    rv = ros(ITERATIONS, None, domain, viewer=True)
    r2 = ros(ITERATIONS, None, domain)
    without = float(np.mean([r["step_period_us_p50"], r2["step_period_us_p50"]]))
    viewer = {"with_viewer": rv, "without_viewer_again": r2,
              "step_period_ratio_p50": rv["step_period_us_p50"] / without if without else None,
              "sim_to_wall_ratio": rv["sim_to_wall"] / float(np.mean(
                  [r["sim_to_wall"], r2["sim_to_wall"]])),
              "goal_step_period_growth": 1.05}
    floor_us = b["law_us"] + b["plant_step_us"]
    out = {
        "iterations": ITERATIONS, "goal_sim_to_wall": GOAL,
        "batch": b, "ros_lockstep": r, "ros_lockstep_feedforward_pd": pd,
        "ros_over_batch": r["sim_to_wall"] / b["sim_to_wall"],
        "viewer": viewer,
        "compute_floor_us_per_step": floor_us,
        "transport_us_per_step": r["step_period_us_p50"] - floor_us,
        "goal_met": r["sim_to_wall"] >= GOAL,
        "load_average_1min_before": load_before, "cpus": os.cpu_count(),
        "machine": platform.platform(), "python": platform.python_version(),
    }
    print(f"{'engine':32s}{'sim/wall':>10s}{'s/iter':>9s}")
    for name, d in (("batch (in-process)", b), ("ROS lockstep, fuzzy adaptive ILC", r),
                    ("ROS lockstep, feedforward_pd", pd)):
        print(f"{name:32s}{d['sim_to_wall']:10.2f}{d['seconds_per_iteration']:9.3f}")
    print(f"compute floor {floor_us:.0f} us/step (law {b['law_us']:.0f} + plant "
          f"{b['plant_step_us']:.0f}); ROS step period p50 {r['step_period_us_p50']:.0f} us, "
          f"p99 {r['step_period_us_p99']:.0f} us; goal sim/wall >= {GOAL}: "
          f"{'met' if out['goal_met'] else 'MISSED'} (load avg {load_before:.2f} on "
          f"{os.cpu_count()} CPUs)")
    ratio = viewer["step_period_ratio_p50"]
    print(f"viewer: step period p50 {rv['step_period_us_p50']:.0f} us with, "
          f"{r['step_period_us_p50']:.0f} / {r2['step_period_us_p50']:.0f} us without "
          f"(before / after): ratio {ratio if ratio is None else f'{ratio:.3f}'} "
          "(goal <= 1.05)")
    Path(REPO / "bench").mkdir(exist_ok=True)
    (REPO / "bench" / "results_ros.json").write_text(json.dumps(out, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
