#!/usr/bin/env python3
"""MuJoCo engine vs the Pinocchio plant: the numbers of src/scara_sim/README.md ("MuJoCo").

1. Open loop: the pick path's feedforward torques (inverse dynamics + friction, one
   iteration, 250 steps of 1 ms), alone and plus seeded 2 N m rms steps (as the test),
   replayed on both engines; max joint deviation [deg] and
   step time as a ratio to the Pinocchio plant step (same run, best of 3), for several
   MuJoCo settings.
2. Closed loop: 15 iterations of a few learning laws on each engine (batch engine,
   `engine` override); final max |e| [deg] on each.

    .venv/bin/python scripts/mujoco_compare.py [--iterations 15] [--quick]

Prints markdown tables and writes bench/mujoco_compare.json.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from pathlib import Path
from typing import Any

import numpy as np

from scara_sim.kinematics import Kinematics
from scara_sim.mujoco_plant import feedforward_torques, replay
from scara_sim.params import load_robot_params
from scara_sim.plant import PlantConfig, load_plant_config, make_plant
from scara_traj.path import load_path_config, make_reference

REPO_ROOT = Path(__file__).resolve().parents[1]
LAWS = ("pd_ilc", "fuzzy_adaptive_ilc", "noilc")

# (label, MujocoConfig changes, substeps)
VARIANTS: list[tuple[str, dict[str, Any], int]] = [
    ("RK4 (default): solref 2 ms, solimp 0.9999, screw as armature", {}, 1),
    ("RK4, screw as soft joint equality (17 DoF)", {"screw": "equality"}, 1),
    ("RK4, solimp 0.99", {"impedance": 0.99}, 1),
    ("RK4, solref 10 ms", {"timeconst": 0.01}, 1),
    ("RK4, MuJoCo's defaults solref 20 ms, solimp 0.9", {"timeconst": 0.02, "impedance": 0.9}, 1),
    ("mj_RK4 (mj_step, friction held)", {"integrator": "mj_RK4"}, 1),
    ("implicitfast (friction held)", {"integrator": "implicitfast"}, 1),
    ("Euler (friction held)", {"integrator": "Euler"}, 1),
    ("RK4, 4 sub-steps (Pinocchio also 4)", {}, 4),
]


def _with(cfg: PlantConfig, engine: str, substeps: int, **mj: Any) -> PlantConfig:
    return dataclasses.replace(
        cfg, engine=engine, mujoco=dataclasses.replace(cfg.mujoco, **mj),
        integrator=dataclasses.replace(cfg.integrator, substeps=substeps))


def _timed(plant: Any, x0: np.ndarray, tau: np.ndarray, dt: float, repeats: int
           ) -> tuple[np.ndarray, float]:
    """States and the best per-step time [us] over `repeats` replays."""
    best, xs = np.inf, None
    for _ in range(repeats):
        plant.reset()
        t0 = time.perf_counter()
        xs = replay(plant, x0, tau, dt)
        best = min(best, (time.perf_counter() - t0) / len(tau) * 1e6)
    return xs, best


def open_loop(repeats: int = 3) -> dict[str, Any]:
    robot, cfg = load_robot_params(), load_plant_config()
    ref = make_reference(load_path_config(), Kinematics(robot))
    x0 = np.concatenate([ref.q[0], ref.dq[0]])
    pins: dict[int, tuple[np.ndarray, float]] = {}

    def pinocchio(sub: int) -> tuple[np.ndarray, float]:
        if sub not in pins:
            pins[sub] = _timed(make_plant(_with(cfg, "pinocchio", sub), robot), x0, tau,
                               ref.dt, repeats)
        return pins[sub]

    smooth = feedforward_torques(make_plant(cfg, robot).model, cfg, ref.q, ref.dq, ref.ddq)
    # as tests/test_mujoco.py: plus seeded 2 N m rms steps, a feedback loop's jumps
    tau = smooth + np.random.default_rng(7).normal(0.0, 2.0, smooth.shape)
    rows = []
    for label, mj, sub in VARIANTS:
        xp, tp = pinocchio(sub)
        plant = make_plant(_with(cfg, "mujoco", sub, **mj), robot)
        xm, tm = _timed(plant, x0, tau, ref.dt, repeats)
        xs = replay(plant, x0, smooth, ref.dt)
        xps = replay(make_plant(_with(cfg, "pinocchio", sub), robot), x0, smooth, ref.dt)
        rows.append({"variant": label, "substeps": sub, "mujoco": to_plain(mj),
                     "max_dev_deg": float(np.degrees(np.abs(xm[:, :4] - xp[:, :4]).max())),
                     "smooth_max_dev_deg": float(np.degrees(np.abs(xs[:, :4]
                                                                   - xps[:, :4]).max())),
                     "step_us": tm, "pinocchio_step_us": tp, "ratio": tm / tp})
    x8, _ = pinocchio(8)
    x1, _ = pinocchio(1)
    return {"motion_deg": float(np.degrees(np.ptp(x1[:, :4], axis=0)).max()),
            "pinocchio_1_vs_8_substeps_deg": float(np.degrees(np.abs(x1[:, :4]
                                                                       - x8[:, :4]).max())),
            "rows": rows}


def to_plain(d: dict[str, Any]) -> dict[str, Any]:
    return {k: (float(v) if isinstance(v, float) else v) for k, v in d.items()}


def closed_loop(iterations: int, laws: tuple[str, ...] = LAWS) -> list[dict[str, Any]]:
    from scara_control.config import load_experiment
    from scara_control.engine import build_setup, run

    rows = []
    for law in laws:
        row: dict[str, Any] = {"law": law}
        for engine in ("pinocchio", "mujoco"):
            cfg = load_experiment(None, iterations, {"controller.name": law, "engine": engine})
            t0 = time.perf_counter()
            res = run(build_setup(cfg))
            errs = [r.errors for r in res.iterations]
            row[engine] = {"first_e_max_deg": float(max(errs[0].e_max_deg)),
                           "final_e_max_deg": float(max(errs[-1].e_max_deg)),
                           "final_e_rms_deg": float(max(errs[-1].e_rms_deg)),
                           "ms_per_iteration": res.seconds_per_iteration * 1e3,
                           "wall_s": time.perf_counter() - t0}
        rows.append(row)
    return rows


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--iterations", type=int, default=15)
    ap.add_argument("--quick", action="store_true", help="open loop only")
    args = ap.parse_args(argv)
    ol = open_loop()
    print(f"open loop: pick-path feedforward torques, {ol['motion_deg']:.1f} deg of motion; "
          f"Pinocchio 1 vs 8 sub-steps: {ol['pinocchio_1_vs_8_substeps_deg']:.2e} deg\n")
    print("| MuJoCo setting | max dev [deg], feedforward + steps | feedforward only | "
          "step time / Pinocchio step |")
    print("|---|---|---|---|")
    for r in ol["rows"]:
        print(f"| {r['variant']} | {r['max_dev_deg']:.2e} | {r['smooth_max_dev_deg']:.2e} | "
              f"{r['ratio']:.2f} ({r['step_us']:.0f} / {r['pinocchio_step_us']:.0f} us) |")
    out: dict[str, Any] = {"open_loop": ol}
    if not args.quick:
        cl = closed_loop(args.iterations)
        out["closed_loop"] = cl
        out["iterations"] = args.iterations
        print(f"\nclosed loop, {args.iterations} iterations, max over joints of e_max [deg]\n")
        print("| law | iteration 1: Pinocchio / MuJoCo | final: Pinocchio | final: MuJoCo | "
              "ms per iteration: Pinocchio / MuJoCo |")
        print("|---|---|---|---|---|")
        for r in cl:
            p, m = r["pinocchio"], r["mujoco"]
            print(f"| {r['law']} | {p['first_e_max_deg']:.3e} / {m['first_e_max_deg']:.3e} | "
                  f"{p['final_e_max_deg']:.3e} | {m['final_e_max_deg']:.3e} | "
                  f"{p['ms_per_iteration']:.0f} / {m['ms_per_iteration']:.0f} |")
    path = REPO_ROOT / "bench" / "mujoco_compare.json"
    path.parent.mkdir(exist_ok=True)
    path.write_text(json.dumps(out, indent=2) + "\n")
    print(f"\nwrote {path.relative_to(REPO_ROOT)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
