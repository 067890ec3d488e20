#!/usr/bin/env python3
"""Benchmark of the ROS cell: sim time / wall time of the lockstep graph.

In one run: the batch engine (in-process, same params), the four-process graph (plant,
trajectory, controller, coordinator as separate processes) and the single-process cell
(`single_process_cell`: the same nodes on one thread) for 15 iterations each; the ROS
figures exclude start-up (the coordinator's clock starts once the cell answers). Also the
per-step compute floor (plant step + control law, in-process), the four-process graph with
the cheap feedforward_pd law (transport cost without the fuzzy law), and the viewer's cost.
Writes bench/results_ros.json with the load average. Goals (issue 11): four processes
sim/wall >= 1.2, single process >= 2.0.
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
from scara_common.bench_stamp import bench_stamp

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "tests"))
ITERATIONS = 15
PAIRS = 3
GOAL = 1.2  # four processes (issue 11; issue 5 asked 1.0)
GOAL_SINGLE = 2.0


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


def cpu_seconds(pid: int) -> float | None:
    """User + system CPU time of process `pid` so far [s] (/proc), None when unreadable."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return None
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def ros(iterations: int, controller: str | None, domain: int, viewer: bool = False,
        watch: bool = False) -> dict:
    """One lockstep run; `viewer`: with the viewer node; `watch`: and a subscriber of
    /robot_markers in this process (as RViz or Foxglove would be), so the viewer draws."""
    from ros_helpers import Cell, Probe, coordinator_cmd, ros_env

    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        extra = {"controller": ["-p", f"controller.name:={controller}"]} if controller else {}
        cell = Cell(domain, tmp / "logs", extra=extra, viewer=viewer)
        probe = None
        try:
            cmd = coordinator_cmd(tmp / "run", iterations)
            if watch:
                from visualization_msgs.msg import MarkerArray

                probe, got = Probe(domain, "bench_watcher"), []
                sub = probe.node.create_subscription(MarkerArray, "/robot_markers",
                                                     got.append, 10)
                probe.wait_for(lambda: sub.get_publisher_count() > 0, 60, "the viewer")
                proc = subprocess.Popen(cmd, env=ros_env(domain), stdout=subprocess.PIPE,
                                        stderr=subprocess.PIPE, text=True)
                while proc.poll() is None:
                    probe.spin(0.02)
                out, err = proc.communicate()
                res = subprocess.CompletedProcess(cmd, proc.returncode, out, err)
                if not got:
                    raise RuntimeError("the watched viewer published no markers")
            else:
                res = subprocess.run(cmd, env=ros_env(domain), capture_output=True, text=True,
                                     timeout=600)
        finally:
            cpu = {n: cpu_seconds(p.p.pid) for n, p in cell.procs.items()}
            if probe is not None:
                probe.close()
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
    return {"cpu_s_per_node": cpu, "sim_to_wall": doc["sim_to_wall"], "seconds_per_iteration":
            doc["seconds_per_iteration"], "step_period_us_p50": float(np.median(period)),
            "step_period_us_p99": float(np.median(p99)), "law_us_p50": float(np.median(law)),
            "final_e_max_deg": doc["iterations"][-1]["e_max_deg"],
            "iterations_completed": len(doc["iterations"]), "error": None}


def single(iterations: int, domain: int) -> dict:
    """One lockstep run of the single-process cell (its own executable, as `ros2 run`
    starts it); CPU seconds of the process from getrusage."""
    import resource

    from ros_helpers import PARAMS, exe, ros_env

    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "run"
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        res = subprocess.run([exe("scara_cell", "single_process_cell"), "--params",
                              str(PARAMS), "--iterations", str(iterations), "--out", str(out)],
                             env=ros_env(domain), capture_output=True, text=True, timeout=600)
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        if res.returncode != 0:
            return {"sim_to_wall": 0.0, "error": res.stderr.strip()[-300:]}
        doc = json.loads((out / "summary.json").read_text())
    period = [t["controller"]["period_us"]["p50"] for t in doc["timing"]]
    return {"cpu_s": (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime),
            "sim_to_wall": doc["sim_to_wall"],
            "seconds_per_iteration": doc["seconds_per_iteration"],
            "step_period_us_p50": float(np.median(period)),
            "final_e_max_deg": doc["iterations"][-1]["e_max_deg"],
            "iterations_completed": len(doc["iterations"]), "error": None}


def bench_viewer(first: dict, domain: int) -> dict:
    """The viewer node (/robot_markers) beside the cell: runs with it alternate with runs
    without it (`first` is the run before the first one with it): first with nobody
    subscribed to /robot_markers (a plain run_experiment.sh: the viewer then only reads
    /joint_states), then watched by a subscriber (the viewer draws every k-th sample). Each
    with-viewer step period p50 is divided by the mean of its two neighbours without
    (cancels a linear drift of the machine's load). Goal: growth <= 5 %."""
    without = [first]
    with_viewer = []
    for watch in (False, True):
        with_viewer.append(ros(ITERATIONS, None, domain, viewer=True, watch=watch))
        without.append(ros(ITERATIONS, None, domain))
    key = "step_period_us_p50"
    ratios = [w[key] / (0.5 * (a[key] + b[key])) if a[key] and b[key] else None
              for w, a, b in zip(with_viewer, without, without[1:])]
    good = [x for x in ratios if x is not None]
    median = float(np.median(good)) if good else None
    return {"with_viewer_step_period_us_p50": [w[key] for w in with_viewer],
            "without_viewer_step_period_us_p50": [w[key] for w in without],
            "with_viewer_sim_to_wall": [w["sim_to_wall"] for w in with_viewer],
            "without_viewer_sim_to_wall": [w["sim_to_wall"] for w in without],
            "cases": ["viewer, no subscriber", "viewer, watched"],
            "viewer_cpu_s": [w["cpu_s_per_node"].get("viewer") for w in with_viewer],
            "plant_cpu_s": [w["cpu_s_per_node"].get("plant") for w in with_viewer],
            "step_period_ratios": ratios, "step_period_ratio_median": median,
            "goal_ratio": 1.05, "goal_met": bool(good) and max(good) <= 1.05}


def main() -> int:
    from scara_cell.domain_leases import lease_domain

    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    # one domain of SCARA_TEST_DOMAINS (default 40-99) for the whole benchmark: held from
    # other tests, drills and benchmarks, none with participants, freed at the end
    lease = lease_domain(graph_wait=1.5)
    try:
        return _main(lease.domain)
    finally:
        lease.release()


def _main(domain: int) -> int:
    subprocess.run([str(REPO / "scripts" / "build_ws.sh")], check=True)  # no-op if built
    load_before = os.getloadavg()[0]
    b = batch(ITERATIONS)
    # four processes and single process alternate (PAIRS each): this VM's speed drifts by
    # +-20 % within minutes, so the ratio is taken per pair and the medians are reported
    fours, ones = [], []
    for _ in range(PAIRS):
        fours.append(ros(ITERATIONS, None, domain))
        ones.append(single(ITERATIONS, domain))
    r = sorted(fours, key=lambda d: d["sim_to_wall"])[PAIRS // 2]
    one = sorted(ones, key=lambda d: d["sim_to_wall"])[PAIRS // 2]
    pair_ratios = [b["sim_to_wall"] / a["sim_to_wall"] if a["sim_to_wall"] else None
                   for a, b in zip(fours, ones)]
    pd = ros(ITERATIONS, "feedforward_pd", domain)
    viewer = bench_viewer(fours[-1], domain)
    floor_us = b["law_us"] + b["plant_step_us"]
    out = {
        "iterations": ITERATIONS, "goal_sim_to_wall": GOAL,
        "goal_single_process_sim_to_wall": GOAL_SINGLE,
        "batch": b, "ros_lockstep": r, "ros_single_process": one,
        "ros_lockstep_feedforward_pd": pd,
        "ros_over_batch": r["sim_to_wall"] / b["sim_to_wall"],
        "four_process_sim_to_wall_runs": [d["sim_to_wall"] for d in fours],
        "single_process_sim_to_wall_runs": [d["sim_to_wall"] for d in ones],
        "single_over_four_process_per_pair": pair_ratios,
        "single_over_four_process": float(np.median([x for x in pair_ratios if x]))
        if any(pair_ratios) else None,
        "single_same_errors_as_four_process": one.get("final_e_max_deg") == r.get(
            "final_e_max_deg"),
        "viewer": viewer,
        "compute_floor_us_per_step": floor_us,
        "transport_us_per_step": r["step_period_us_p50"] - floor_us,
        "goal_met": r["sim_to_wall"] >= GOAL,
        "goal_single_process_met": one["sim_to_wall"] >= GOAL_SINGLE,
        "load_average_1min_before": load_before, "load_average_1min_after": os.getloadavg()[0],
        "cpus": os.cpu_count(),
        "python": platform.python_version(),
    }
    print(f"{'engine':32s}{'sim/wall':>10s}{'s/iter':>9s}")
    for name, d in (("batch (in-process)", b), ("ROS lockstep, fuzzy (median)", r),
                    ("ROS single process, fuzzy (median)", one),
                    ("ROS lockstep, feedforward_pd", pd)):
        print(f"{name:32s}{d['sim_to_wall']:10.2f}{d['seconds_per_iteration']:9.3f}")
    print(f"compute floor {floor_us:.0f} us/step (law {b['law_us']:.0f} + plant "
          f"{b['plant_step_us']:.0f}); ROS step period p50 {r['step_period_us_p50']:.0f} us, "
          f"p99 {r['step_period_us_p99']:.0f} us; goal sim/wall >= {GOAL}: "
          f"{'met' if out['goal_met'] else 'MISSED'}; single process "
          f"{one['sim_to_wall']:.2f} = {out['single_over_four_process'] or 0:.2f}x the four "
          f"processes (median of {PAIRS} pairs; runs four "
          f"{' '.join(f'{d:.2f}' for d in out['four_process_sim_to_wall_runs'])}, single "
          f"{' '.join(f'{d:.2f}' for d in out['single_process_sim_to_wall_runs'])}), "
          f"goal >= {GOAL_SINGLE}: "
          f"{'met' if out['goal_single_process_met'] else 'MISSED'}, same final errors: "
          f"{out['single_same_errors_as_four_process']} (load avg {load_before:.2f} on "
          f"{os.cpu_count()} CPUs)")
    fmt = lambda xs: " ".join(f"{x:.0f}" for x in xs)  # noqa: E731
    print(f"viewer: step period p50 [us] with (unwatched, watched) "
          f"{fmt(viewer['with_viewer_step_period_us_p50'])}, without "
          f"{fmt(viewer['without_viewer_step_period_us_p50'])} (alternating); ratios "
          f"{' '.join(f'{x:.3f}' for x in viewer['step_period_ratios'] if x)} (goal <= 1.05: "
          f"{'met' if viewer['goal_met'] else 'MISSED'}); viewer CPU "
          f"{' / '.join(f'{c:.2f}' for c in viewer['viewer_cpu_s'] if c is not None)} s vs plant "
          f"{' / '.join(f'{c:.2f}' for c in viewer['plant_cpu_s'] if c is not None)} s "
          f"over the {ITERATIONS} iterations and start-up")
    Path(REPO / "bench").mkdir(exist_ok=True)
    (REPO / "bench" / "results_ros.json").write_text(
        json.dumps({**bench_stamp(), **out}, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
