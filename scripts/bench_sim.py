#!/usr/bin/env python3
"""Benchmark of the robot model: forward dynamics, the 1 ms plant step, energy drift.

The tree steps are timed with both integrator schemes (adaptive, the default, and rk4: the
suffix _rk4); the adaptive scheme's cost per batch iteration is bench_control.py's. Timings
are the best of several repeats, reported in microseconds and as ratios to one bare
pinocchio.aba call on the (mimic-free) tree measured in the same run. Writes
bench/results_sim.json. Goals: one 1 ms integration step within 100 us (issue 2); the
compiled RK4 tree step (scara_step) within 12 aba calls (issue 11), against the floor of four
constraintDynamics calls. The three tree-step implementations are timed in alternating
rounds of the same run (best of all rounds), with aba in each round.
"""

from __future__ import annotations

import json
import platform
import timeit
from pathlib import Path

import numpy as np
import pinocchio as pin

from scara_sim.dynamics import ClosedChainDynamics, ModelConfig
from scara_sim.stepper import ConstraintStepper
from scara_sim.lumped import LumpedDynamics
from scara_sim.params import load_robot_params
from scara_sim.plant import (IntegratorConfig, Plant, PlantConfig, compiled_extension,
                             free_motion, load_plant_config)
from scara_common.bench_stamp import bench_stamp

REPO_ROOT = Path(__file__).resolve().parents[1]

POSE = np.array([0.02, -0.03, -0.55, 0.3])
DTH = np.array([0.5, -0.3, 0.2, 0.4])
GOAL_STEP_US = 100.0
GOAL_COMPILED_X_ABA = 12.0
IMPLEMENTATIONS = ("compiled", "fast", "reference")


def best_us(fn, number: int, repeat: int = 7) -> float:  # noqa: ANN001
    return min(timeit.repeat(fn, number=number, repeat=repeat)) / number * 1e6


def energy_drift(plant: Plant, steps: int = 1000) -> float:
    """|E(1 s) - E(0)| / |E(0)| under constant tau = G(theta_0), no friction."""
    x0 = np.concatenate([plant.model.kin.inverse(POSE), DTH])
    return free_motion(plant, x0, steps).drift


def model_differences(params) -> dict[str, float]:  # noqa: ANN001
    """Real (uniform-rod) bars and end-effector inertia vs the paper's lumped model."""
    from scara_traj.path import load_path_config, make_reference
    lumped = LumpedDynamics(params)
    ref = make_reference(load_path_config(), lumped.kin)
    out = {}
    for name, cfg in (("uniform_bars", ModelConfig(ee_inertia=0.0)),
                      ("uniform_bars_ee", ModelConfig())):
        real = ClosedChainDynamics(params, cfg)
        dm = max(float(np.max(np.abs(real.mass_matrix(q) - lumped.mass_matrix(q)))
                       / np.max(np.abs(lumped.mass_matrix(q)))) for q in ref.q[::5])
        tl = np.array([lumped.inverse(*s) for s in zip(ref.q, ref.dq, ref.ddq)])
        tr = np.array([real.inverse(*s) for s in zip(ref.q, ref.dq, ref.ddq)])
        out[f"{name}_mass_matrix_rel"] = dm
        out[f"{name}_pick_torque_rel_to_peak"] = float(np.max(np.abs(tr - tl))
                                                       / np.max(np.abs(tl)))
        out[f"{name}_pick_torque_max_abs_nm"] = float(np.max(np.abs(tr - tl)))
    out["pick_peak_torque_nm"] = float(np.max(np.abs(tl)))
    return out


def main() -> int:
    params = load_robot_params()
    cfg = load_plant_config()
    real = ClosedChainDynamics(params, cfg.model)
    lumped = LumpedDynamics(params)
    stepper = ConstraintStepper(params, cfg.model, cfg.integrator.stabilization)
    th = real.kin.inverse(POSE)
    tau = real.gravity(th)
    q, v = stepper.tree(th, DTH)
    tau_tree = np.zeros(stepper.nv)
    tau_tree[stepper.i_theta] = tau
    m, d = stepper.model, stepper.data

    def aba_us() -> float:
        return best_us(lambda: pin.aba(m, d, q, v, tau_tree), 2000)

    def cdyn_us() -> float:
        return best_us(lambda: stepper.tree_acceleration(q, v, tau), 1000)

    aba, cdyn = aba_us(), cdyn_us()
    times = {
        "pinocchio_aba_tree": aba,
        "constraint_dynamics_tree": cdyn,
        "forward_closed_chain": best_us(lambda: real.forward(th, DTH, tau), 200),
        "forward_lumped": best_us(lambda: lumped.forward(th, DTH, tau), 200),
    }
    # the tree step's implementations in alternating rounds (aba, constraintDynamics in each)
    ext, why = compiled_extension()
    impls = [i for i in IMPLEMENTATIONS if i != "compiled" or ext is not None]
    steps: dict[str, float] = {}
    for _ in range(3):
        aba, cdyn = min(aba, aba_us()), min(cdyn, cdyn_us())
        for impl in impls:
            for scheme in ("adaptive", "rk4"):
                pc = PlantConfig(model=cfg.model, friction=cfg.friction, limits=cfg.limits,
                                 integrator=IntegratorConfig(
                                     stabilization=cfg.integrator.stabilization,
                                     implementation=impl, scheme=scheme))
                plant = Plant(config=pc, params=params)
                state = {"x": np.concatenate([th, DTH]), "data": plant.new_data()}

                def run(plant: Plant = plant, state: dict = state) -> None:
                    state["x"] = plant.step(state["data"], state["x"], tau, 1e-3)
                t = best_us(run, 200, 5)
                key = impl if scheme == "adaptive" else f"{impl}_rk4"
                steps[key] = min(steps.get(key, t), t)
    times["pinocchio_aba_tree"], times["constraint_dynamics_tree"] = aba, cdyn
    for key in steps:
        times[f"plant_step_tree_{key}"] = steps[key]
    plants = {}
    for method in ("tree", "reduced"):
        pc = PlantConfig(model=cfg.model, friction=cfg.friction, limits=cfg.limits,
                         integrator=IntegratorConfig(method=method,
                                                     stabilization=cfg.integrator.stabilization))
        plant = Plant(config=pc, params=params)
        plants[method] = plant
        state = {"x": np.concatenate([th, DTH]), "data": plant.new_data()}

        def run(plant: Plant = plant, state: dict = state) -> None:
            state["x"] = plant.step(state["data"], state["x"], tau, 1e-3)
        times[f"plant_step_{method}"] = best_us(run, 100 if method == "tree" else 20, 5)
    drift = {}  # the energy check needs a conservative plant: friction off
    for method in plants:
        pc = PlantConfig(model=cfg.model, limits=cfg.limits,
                         integrator=IntegratorConfig(method=method,
                                                     stabilization=cfg.integrator.stabilization))
        drift[method] = energy_drift(Plant(config=pc, params=params))
    diffs = model_differences(params)

    print(f"{'quantity':34s} {'us':>10s} {'x aba':>8s}")
    for k, t in times.items():
        print(f"{k:34s} {t:10.1f} {t / aba:8.1f}")
    step = times["plant_step_tree"]
    verdict = "met" if step <= GOAL_STEP_US else f"missed by {step / GOAL_STEP_US:.2f}x"
    print(f"goal: 1 ms plant step <= {GOAL_STEP_US:.0f} us (tree method, "
          f"{plants['tree'].implementation}): {verdict}")
    fast = times["plant_step_tree_fast"]
    floor = 4.0 * times["constraint_dynamics_tree"]
    to_fast = {k: times[f"plant_step_tree_{k}"] / fast for k in impls}
    for k in impls:
        print(f"tree step {k:9s}: {to_fast[k]:.2f}x the fast step, "
              f"{times[f'plant_step_tree_{k}'] / floor:.2f}x 4 constraintDynamics")
    for k in impls:
        print(f"tree step {k:9s}: adaptive {times[f'plant_step_tree_{k}']:.1f} us, rk4 "
              f"{times[f'plant_step_tree_{k}_rk4']:.1f} us: "
              f"{times[f'plant_step_tree_{k}'] / times[f'plant_step_tree_{k}_rk4']:.2f}x "
              "(this state's intervals, free motion under gravity torque from DTH)")
    if ext is None:
        compiled_met = None
        print(f"compiled step not measured: {why}")
    else:
        # issue 11's goal was set for the RK4 step (the adaptive one: bench_control.py)
        x_aba = times["plant_step_tree_compiled_rk4"] / aba
        compiled_met = bool(x_aba <= GOAL_COMPILED_X_ABA)
        print(f"goal: compiled tree step (rk4) <= {GOAL_COMPILED_X_ABA:.0f}x aba: {x_aba:.1f}x, "
              f"{'met' if compiled_met else 'missed'}")
    for k, e in drift.items():
        print(f"energy drift over 1 s, {k:7s}: {e:.3e} (relative, goal < 1e-6)")
    for k, val in diffs.items():
        print(f"{k:44s} {val:.4g}")
    out = {
        "python": platform.python_version(),
        "pinocchio": pin.__version__,
        "times_us": times,
        "ratios_to_aba": {k: t / aba for k, t in times.items()},
        "goal_step_us": GOAL_STEP_US,
        "goal_met": bool(step <= GOAL_STEP_US),
        "plant_step_tree_implementation": plants["tree"].implementation,
        "tree_step_ratios_to_fast": to_fast,
        "goal_compiled_x_aba": GOAL_COMPILED_X_ABA,
        "goal_compiled_met": compiled_met,
        "energy_drift_1s": drift,
        "model_differences": diffs,
    }
    path = REPO_ROOT / "bench" / "results_sim.json"
    path.parent.mkdir(exist_ok=True)
    path.write_text(json.dumps({**bench_stamp(), **out}, indent=2) + "\n")
    print(f"wrote {Path(path).relative_to(REPO_ROOT)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
