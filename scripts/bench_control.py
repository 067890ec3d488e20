"""Benchmark of the batch engine and the control laws: writes bench/results_control.json.

Measures ms per batch iteration (251 steps, plant + controller) for every law, us per
controller step, and the plant-only iteration as the same-run reference (ratios). The goal
is a batch iteration of the fuzzy adaptive law within 15 ms; the paper reports 0.3-0.5 s per iteration.
`integrator`: the fuzzy law's batch iteration on the adaptive plant (integrator.scheme
adaptive, the default) over the old 1-sub-step RK4 plant, timed alternately (issue 18: <= 2x,
stretch 1.3x), and the adaptive plant's evaluations of the acceleration per interval.
"""

from __future__ import annotations

import json
import time
import warnings
from pathlib import Path

import numpy as np

from scara_control import engine
from scara_control.config import controller_names, load_experiment
from scara_common.bench_stamp import bench_stamp

ROOT = Path(__file__).resolve().parents[1]
GOAL_MS = 15.0  # issue 11 (issue 5 asked 20 ms)


def best_of(fn, repeat: int) -> float:
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def interleaved_ratio(ref, plant, a: str, b: str, repeat: int = 9) -> float:  # noqa: ANN001
    """min time of an iteration of law a over law b's, timed alternately (load drifts)."""
    setups = {n: engine.build_setup(load_experiment(iterations=1, overrides={
        "controller.name": n}), ref, plant) for n in (a, b)}
    best = {a: float("inf"), b: float("inf")}
    for k in range(repeat):
        for n, s in setups.items():
            t0 = time.perf_counter()
            engine.run_iteration(s.controller, s.simulator, ref, k + 1)
            best[n] = min(best[n], time.perf_counter() - t0)
    return best[a] / best[b]


def interleaved_fuzzy(ref, plant, plant_only, repeat: int = 9) -> dict:  # noqa: ANN001
    """The default fuzzy adaptive law fused and unfused, and the plant-only iteration,
    timed alternately (this VM's speed drifts by tens of % within a minute): min times
    [ms] and their ratios."""
    setups = {}
    for fused in (True, False):
        s = engine.build_setup(load_experiment(iterations=1), ref, plant)
        s.controller.fused = fused
        setups["fused" if fused else "general"] = s
    best = {"fused": float("inf"), "general": float("inf"), "plant_only": float("inf")}
    for k in range(repeat):
        for name in best:
            t0 = time.perf_counter()
            if name == "plant_only":
                plant_only()
            else:
                engine.run_iteration(setups[name].controller, setups[name].simulator, ref, k + 1)
            best[name] = min(best[name], time.perf_counter() - t0)
    return {"ms": {k: 1e3 * v for k, v in best.items()},
            "fused_over_plant_only": best["fused"] / best["plant_only"],
            "general_over_plant_only": best["general"] / best["plant_only"],
            "fused_over_general": best["fused"] / best["general"],
            "fused_over_goal": 1e3 * best["fused"] / GOAL_MS}


ISSUE18_GOAL, ISSUE18_STRETCH = 2.0, 1.3  # adaptive over rk4, fuzzy law batch iteration


def integrator_cost(ref, repeat: int = 9) -> dict:  # noqa: ANN001
    """The default fuzzy law's batch iteration on the adaptive plant and on the RK4 plant (1
    sub-step), timed alternately, iterations 1..repeat of each (the law learns, both alike);
    PlantData.work over those iterations: evaluations per interval (average, worst)."""
    setups = {scheme: engine.build_setup(load_experiment(iterations=1, overrides={
        "integrator.scheme": scheme, "integrator.substeps": 1}), ref)
        for scheme in ("adaptive", "rk4")}
    best = {k: float("inf") for k in setups}
    for s in setups.values():
        s.simulator.data.reset_work()
    for k in range(repeat):
        for scheme, s in setups.items():
            t0 = time.perf_counter()
            engine.run_iteration(s.controller, s.simulator, ref, k + 1)
            best[scheme] = min(best[scheme], time.perf_counter() - t0)
    ratio = best["adaptive"] / best["rk4"]
    w = setups["adaptive"].simulator.data.work
    return {"ms": {k: 1e3 * v for k, v in best.items()},
            "implementation": setups["adaptive"].plant.implementation,
            "adaptive_over_rk4": ratio, "goal": ISSUE18_GOAL, "stretch": ISSUE18_STRETCH,
            "goal_met": bool(ratio <= ISSUE18_GOAL), "stretch_met": bool(ratio <= ISSUE18_STRETCH),
            "intervals": w.intervals, "evaluations_per_interval": w.evaluations_per_interval,
            "worst_evaluations_in_an_interval": w.worst,
            "steps_per_interval": w.accepted / w.intervals,
            "rejected_per_interval": w.rejected / w.intervals,
            "rk4_evaluations_per_interval":
                setups["rk4"].simulator.data.work.evaluations_per_interval}


def main() -> None:
    warnings.simplefilter("ignore")
    base = engine.build_setup(load_experiment(iterations=1))
    ref, plant, sim = base.reference, base.plant, base.simulator
    n_s = ref.n_samples
    x0 = np.concatenate([ref.q[0], ref.dq[0]])
    tau0 = base.controller.tau_ff

    def plant_only() -> None:
        sim.reset(x0, 1)
        for n in range(n_s - 1):
            sim.measure()
            sim.step(tau0[n])

    t_plant = best_of(plant_only, 7)
    rows = {}
    for name in controller_names():
        variants = [(name, {"controller.name": name})]
        if name == "fuzzy_adaptive_ilc":
            variants.append((name + "/exact_fuzzy", {"fuzzy.evaluation": "exact"}))
            variants.append((name + "/no_fuzzy", {"fuzzy_adaptive_ilc.fuzzy_enabled": False}))
            variants.append((name + "/general_law", {}))  # the law unfused (reference)
        for label, over in variants:
            s = engine.build_setup(load_experiment(iterations=1, overrides=over), ref, plant)
            if label.endswith("/general_law"):
                s.controller.fused = False
            k = [0]

            def one_iteration() -> None:
                k[0] += 1
                engine.run_iteration(s.controller, s.simulator, ref, k[0])

            t_it = best_of(one_iteration, 7)
            c = s.controller
            c.reset_iteration()
            q, dq = ref.q[:n_s - 1] + 1e-5, ref.dq[:n_s - 1] - 1e-4

            def steps() -> None:
                for n in range(n_s - 1):
                    c.command(n, q[n], dq[n])

            t_ctrl = best_of(steps, 7) / (n_s - 1)
            rows[label] = {"ms_per_iteration": 1e3 * t_it, "us_per_controller_step": 1e6 * t_ctrl,
                           "ratio_to_plant_only_iteration": t_it / t_plant,
                           "ratio_to_goal": 1e3 * t_it / GOAL_MS,
                           "speedup_vs_paper_0.3s": 0.3 / t_it}
            if hasattr(c, "build_seconds"):  # noilc: the lifted model and L, once per path
                rows[label]["build_seconds"] = dict(c.build_seconds)
    out = {"samples": n_s, "plant_only_ms_per_iteration": 1e3 * t_plant,
           "plant_us_per_step": 1e6 * t_plant / (n_s - 1), "goal_ms_per_iteration": GOAL_MS,
           "paper_s_per_iteration": [0.3, 0.5], "controllers": rows,
           "noilc_over_pd_ilc_iteration": interleaved_ratio(ref, plant, "noilc", "pd_ilc"),
           "fuzzy_interleaved": interleaved_fuzzy(ref, plant, plant_only),
           "integrator": integrator_cost(ref)}
    print(f"plant only: {1e3 * t_plant:.1f} ms per iteration ({n_s - 1} steps)")
    print(f"{'controller':32s} {'ms/iter':>9s} {'us/step':>9s} {'x plant':>8s} {'x goal':>8s}")
    for label, r in rows.items():
        print(f"{label:32s} {r['ms_per_iteration']:9.1f} {r['us_per_controller_step']:9.1f} "
              f"{r['ratio_to_plant_only_iteration']:8.2f} {r['ratio_to_goal']:8.2f}")
    f = out["fuzzy_interleaved"]
    print(f"fuzzy adaptive ILC, interleaved: fused {f['ms']['fused']:.1f} ms, general "
          f"{f['ms']['general']:.1f} ms, plant only {f['ms']['plant_only']:.1f} ms: fused "
          f"{f['fused_over_plant_only']:.2f}x plant only, {f['fused_over_general']:.2f}x "
          f"general, {f['fused_over_goal']:.2f}x the {GOAL_MS:.0f} ms goal")
    g = out["integrator"]
    print(f"integrator (fuzzy law, {g['implementation']} step): adaptive {g['ms']['adaptive']:.1f} ms, "
          f"rk4 {g['ms']['rk4']:.1f} ms per iteration: {g['adaptive_over_rk4']:.2f}x (goal <= "
          f"{ISSUE18_GOAL:g}: {'met' if g['goal_met'] else 'missed'}; stretch {ISSUE18_STRETCH:g}: "
          f"{'met' if g['stretch_met'] else 'missed'}); evaluations per interval "
          f"{g['evaluations_per_interval']:.2f} average, {g['worst_evaluations_in_an_interval']} "
          f"worst (rk4: {g['rk4_evaluations_per_interval']:.0f}); steps per interval "
          f"{g['steps_per_interval']:.3f}, rejected {g['rejected_per_interval']:.3f}")
    b = rows["noilc"].get("build_seconds", {})
    print(f"noilc iteration / pd_ilc iteration: {out['noilc_over_pd_ilc_iteration']:.3f} "
          f"(goal <= 1.2); noilc build once per path: lifted model "
          f"{b.get('lifted_model', float('nan')):.2f} s, L {b.get('learning_gain', float('nan')):.2f} s")
    (ROOT / "bench").mkdir(exist_ok=True)
    (ROOT / "bench" / "results_control.json").write_text(
        json.dumps({**bench_stamp(), **out}, indent=2) + "\n")


if __name__ == "__main__":
    main()
