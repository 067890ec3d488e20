#!/usr/bin/env python3
"""MuJoCo engine vs the Pinocchio plant: the numbers of src/scara_sim/README.md ("MuJoCo").

1. Open loop: the pick path's feedforward torques (inverse dynamics + friction, one
   iteration, 250 steps of 1 ms), alone and plus seeded 2 N m rms steps (as the test),
   replayed on both engines; max joint deviation [deg] for several MuJoCo settings
   (step times: scripts/bench_mujoco.py).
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


def open_loop() -> dict[str, Any]:
    robot, cfg = load_robot_params(), load_plant_config()
    ref = make_reference(load_path_config(), Kinematics(robot))
    x0 = np.concatenate([ref.q[0], ref.dq[0]])
    pins: dict[tuple[int, bool], np.ndarray] = {}

    def pinocchio(sub: int, steps: bool = True) -> np.ndarray:
        if (sub, steps) not in pins:
            pins[sub, steps] = replay(make_plant(_with(cfg, "pinocchio", sub), robot), x0,
                                      tau if steps else smooth, ref.dt)
        return pins[sub, steps]

    smooth = feedforward_torques(make_plant(cfg, robot).model, cfg, ref.q, ref.dq, ref.ddq)
    # as tests/test_mujoco.py: plus seeded 2 N m rms steps, a feedback loop's jumps
    tau = smooth + np.random.default_rng(7).normal(0.0, 2.0, smooth.shape)
    rows = []
    for label, mj, sub in VARIANTS:
        plant = make_plant(_with(cfg, "mujoco", sub, **mj), robot)
        xm = replay(plant, x0, tau, ref.dt)
        plant.reset()
        xs = replay(plant, x0, smooth, ref.dt)
        rows.append({"variant": label, "substeps": sub, "mujoco": to_plain(mj),
                     "max_dev_deg": _dev(xm, pinocchio(sub)),
                     "smooth_max_dev_deg": _dev(xs, pinocchio(sub, False))})
    x8, x1 = pinocchio(8), pinocchio(1)
    return {"motion_deg": float(np.degrees(np.ptp(x1[:, :4], axis=0)).max()),
            "pinocchio_1_vs_8_substeps_deg": _dev(x1, x8),
            "pinocchio_1_vs_8_substeps_smooth_deg": _dev(pinocchio(1, False),
                                                         pinocchio(8, False)),
            "rows": rows}


def friction_substeps() -> list[dict[str, Any]]:
    """The Pinocchio plant's own 1 ms RK4 against 8 sub-steps under the feedforward torques,
    per friction model: what the engines share (same ODE, same RK4), so no cross-check."""
    from scara_sim.plant import FrictionConfig

    robot, cfg0 = load_robot_params(), load_plant_config()
    ref = make_reference(load_path_config(), Kinematics(robot))
    x0 = np.concatenate([ref.q[0], ref.dq[0]])
    rows = []
    for fr in (cfg0.friction, dataclasses.replace(cfg0.friction, coulomb=0.0),
               dataclasses.replace(cfg0.friction, smoothing_velocity=0.1), FrictionConfig()):
        cfg = dataclasses.replace(cfg0, friction=fr)
        tau = feedforward_torques(make_plant(cfg, robot).model, cfg, ref.q, ref.dq, ref.ddq)
        xs = [replay(make_plant(_with(cfg, "pinocchio", n), robot), x0, tau, ref.dt)
              for n in (1, 8)]
        rows.append({"friction": dataclasses.asdict(fr), "dev_deg": _dev(*xs)})
    return rows


def _dev(a: np.ndarray, b: np.ndarray) -> float:
    """max joint deviation [deg]."""
    return float(np.degrees(np.abs(a[:, :4] - b[:, :4]).max()))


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


def equality_screw_run(iterations: int, law: str = "noilc") -> dict[str, Any]:
    """The same law on MuJoCo with the screw as a soft joint equality (mujoco.screw)."""
    from scara_control.config import load_experiment
    from scara_control.engine import DivergenceError, build_setup, run_iteration

    cfg = load_experiment(None, iterations, {"controller.name": law, "engine": "mujoco",
                                             "mujoco.screw": "equality"})
    setup, e_max = build_setup(cfg), []
    try:
        for k in range(1, iterations + 1):
            rec = run_iteration(setup.controller, setup.simulator, setup.reference, k)
            e_max.append(float(max(rec.errors.e_max_deg)))
    except DivergenceError as exc:
        return {"law": law, "e_max_deg": e_max, "diverged": str(exc)}
    return {"law": law, "e_max_deg": e_max, "diverged": None}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--iterations", type=int, default=15)
    ap.add_argument("--quick", action="store_true", help="open loop only")
    args = ap.parse_args(argv)
    ol = open_loop()
    print(f"open loop: pick-path feedforward torques (+ steps), {ol['motion_deg']:.1f} deg of "
          f"motion; Pinocchio plant 1 vs 8 sub-steps: {ol['pinocchio_1_vs_8_substeps_deg']:.2e}"
          f" deg (feedforward only {ol['pinocchio_1_vs_8_substeps_smooth_deg']:.2e})\n")
    print("| MuJoCo setting | max dev [deg], feedforward + steps | feedforward only |")
    print("|---|---|---|")
    for r in ol["rows"]:
        print(f"| {r['variant']} | {r['max_dev_deg']:.2e} | {r['smooth_max_dev_deg']:.2e} |")
    out: dict[str, Any] = {"open_loop": ol, "friction_substeps": friction_substeps()}
    print("\nPinocchio plant, 1 ms RK4 vs 8 sub-steps, feedforward torques\n")
    print("| viscous [N m s/rad] | coulomb [N m] | v_s [rad/s] | deviation [deg] |")
    print("|---|---|---|---|")
    for r in out["friction_substeps"]:
        f = r["friction"]
        print(f"| {f['viscous']} | {f['coulomb']} | {f['smoothing_velocity']} | "
              f"{r['dev_deg']:.2e} |")
    if not args.quick:
        cl = closed_loop(args.iterations)
        out["closed_loop"] = cl
        out["equality_screw"] = eq = equality_screw_run(args.iterations)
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
        print(f"\n{eq['law']} on MuJoCo with mujoco.screw = equality: e_max [deg] per "
              f"iteration {', '.join(f'{v:.2e}' for v in eq['e_max_deg'])}; "
              f"{eq['diverged'] or 'no divergence'}")
    path = REPO_ROOT / "bench" / "mujoco_compare.json"
    path.parent.mkdir(exist_ok=True)
    path.write_text(json.dumps(out, indent=2) + "\n")
    print(f"\nwrote {path.relative_to(REPO_ROOT)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
