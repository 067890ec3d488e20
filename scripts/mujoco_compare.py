#!/usr/bin/env python3
"""MuJoCo engine vs the Pinocchio plant: the cross-check of src/scara_sim/README.md ("MuJoCo").

1. Open loop: the applied torques of one closed-loop iteration (iteration 1 of the default
   experiment, fuzzy_adaptive_ilc on the Pinocchio plant, batch engine; 250 steps of 1 ms,
   44 deg of motion) replayed on MuJoCo under each setting and on the Pinocchio plant (its
   oracle: its default error-controlled scheme with at most 1/4 ms steps friction off, 1/16
   ms with friction; the rk4 scheme at 1 sub-step for the row that compares RK4s); max
   joint deviation [deg] over the iteration, with the cause each row isolates.
2. Closed loop: 15 iterations of fuzzy_adaptive_ilc and noilc through the batch engine on
   each honest MuJoCo setting (`engine=mujoco`, `mujoco.*` overrides) and on Pinocchio;
   E_max (max over joints) of each iteration, first / best / final, or where it stopped.

    .venv/bin/python scripts/mujoco_compare.py [--iterations 15] [--quick]

Prints markdown tables and writes bench/mujoco_compare.json (or --out).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from scara_sim.mujoco_plant import replay
from scara_sim.plant import PROJECT_RK4, FrictionConfig, PlantConfig, friction_torque, make_plant

REPO_ROOT = Path(__file__).resolve().parents[1]
LAWS = ("fuzzy_adaptive_ilc", "noilc")
SOFT = {"timeconst": 0.02, "impedance": 0.9, "impedance_max": 0.95}  # MuJoCo's defaults
OFF, ON = "off", "on"
# (label, friction off/on, MuJoCo substeps, MujocoConfig changes, cause), Pinocchio oracle
# at 4 (off) or 16 (on) sub-steps unless the label says otherwise
VARIANTS: list[tuple[str, str, int, dict[str, Any], str]] = [
    ("RK4 (default: solref 2 ms, solimp 0.9999)", OFF, 1, {},
     "equality softness (next row)"),
    ("RK4, solref 0.5 ms (4 sub-steps)", OFF, 4, {"timeconst": 5e-4}, "stiffer: 15x less"),
    ("RK4, solref 4 ms", OFF, 1, {"timeconst": 4e-3}, "softer: 3x more"),
    ("RK4, solimp 0.999", OFF, 1, {"impedance": 0.999, "impedance_max": 0.999},
     "softer: 9x more"),
    ("RK4, viscous only (joint damping)", "viscous", 1, {}, "damping = viscous term"),
    ("RK4, friction on (damping + frictionloss)", ON, 1, {},
     "dry friction vs tanh (v_s 0.01)"),
    ("RK4, friction on, 8 sub-steps, solref(friction) 0.25 ms; Pinocchio v_s 3e-4, 128 "
     "sub-steps", "sharp", 8, {"friction_timeconst": 2.5e-4, "timeconst": 2.5e-4},
     "both nearer ideal Coulomb"),
    ("RK4, frictionloss at MuJoCo's default softness (20 ms, 0.9)", ON, 1,
     {"friction_timeconst": 0.02, "friction_impedance": 0.9}, "soft stick"),
    ("mj_step RK4, tanh friction held over each step (issue's 'friction held')", "held", 1,
     {}, "friction not re-evaluated per stage"),
    ("RK4, MuJoCo's default solref 20 ms / solimp 0.9, 0.95", OFF, 1, SOFT,
     "soft loop closures"),
    ("RK4, MuJoCo's default solref/solimp, friction on", ON, 1, SOFT, "soft loops + dry"),
    ("RK4, screw as soft joint equality (17 DoF)", OFF, 1, {"screw": "equality"},
     "soft screw"),
    ("implicitfast", OFF, 1, {"integrator": "implicitfast"}, "1st-order integrator"),
    ("implicitfast, 4 sub-steps", OFF, 4, {"integrator": "implicitfast"}, "4x less"),
    ("implicitfast, friction on", ON, 1, {"integrator": "implicitfast"}, "integrator + dry"),
    ("Euler", OFF, 1, {"integrator": "Euler"}, "1st-order integrator"),
    ("project_rk4_on_mj_forward, friction on (Pinocchio: the rk4 scheme, 1 sub-step)", "same",
     1, {"integrator": PROJECT_RK4}, "same ODE, same RK4: not a cross-check"),
]
# honest settings of the closed-loop runs: name -> overrides
SETTINGS: dict[str, dict[str, Any]] = {
    "pinocchio": {"engine": "pinocchio"},
    "mujoco RK4 (default)": {"engine": "mujoco"},
    "mujoco RK4, default solref/solimp": {"engine": "mujoco", **{
        f"mujoco.{k}": v for k, v in SOFT.items()}},
    "mujoco RK4, screw equality": {"engine": "mujoco", "mujoco.screw": "equality"},
    "mujoco implicitfast": {"engine": "mujoco", "mujoco.integrator": "implicitfast"},
    "mujoco Euler": {"engine": "mujoco", "mujoco.integrator": "Euler"},
}


def _with(cfg: PlantConfig, engine: str, substeps: int, friction: FrictionConfig,
          **mj: Any) -> PlantConfig:
    return dataclasses.replace(
        cfg, engine=engine, friction=friction, mujoco=dataclasses.replace(cfg.mujoco, **mj),
        integrator=dataclasses.replace(cfg.integrator, substeps=substeps))


def _dev(a: np.ndarray, b: np.ndarray) -> float:
    """max joint deviation [deg]."""
    return float(np.degrees(np.abs(a[:, :4] - b[:, :4]).max()))


def held_tanh(plant: Any, x0: np.ndarray, tau: np.ndarray, fric: FrictionConfig
              ) -> np.ndarray:
    """mj_step (RK4) with the tanh friction of the step's start held over it."""
    data = plant.new_data()
    plant.set_state(data, x0)
    m, d, it = plant.mj_model, data.mj_data, plant.i_theta
    xs = [x0]
    for t in tau:
        d.qfrc_applied[it] = t - friction_torque(d.qvel[it], fric)
        mujoco.mj_step(m, d)
        xs.append(np.concatenate([d.qpos[it], d.qvel[it]]))
    return np.array(xs)


def open_loop() -> dict[str, Any]:
    from scara_control.config import load_experiment
    from scara_control.engine import build_setup, run_iteration

    exp = load_experiment(None, 1, {})
    setup = build_setup(exp)
    rec = run_iteration(setup.controller, setup.simulator, setup.reference, 1)
    tau, x0, dt, robot, cfg = rec.tau_applied, rec.x[0], setup.reference.dt, exp.robot, exp.plant
    fr = {OFF: FrictionConfig(), ON: cfg.friction, "held": cfg.friction, "same": cfg.friction,
          "viscous": dataclasses.replace(cfg.friction, coulomb=0.0), "sharp": cfg.friction}
    oracle = {OFF: (4, fr[OFF]), ON: (16, fr[ON]), "held": (16, fr[ON]), "same": (1, fr[ON]),
              "viscous": (4, fr["viscous"]),
              "sharp": (128, dataclasses.replace(cfg.friction, smoothing_velocity=3e-4))}
    pins: dict[str, np.ndarray] = {}
    rows = []
    for label, kind, sub, mj, cause in VARIANTS:
        if kind not in pins:
            n, f = oracle[kind]
            pcfg = _with(cfg, "pinocchio", n, f)
            if kind == "same":  # the project's RK4 on both sides
                pcfg = dataclasses.replace(pcfg, integrator=dataclasses.replace(
                    pcfg.integrator, scheme="rk4"))
            pins[kind] = replay(make_plant(pcfg, robot), x0, tau, dt)
        t0 = time.perf_counter()
        plant = make_plant(_with(cfg, "mujoco", sub, fr[kind] if kind != "held" else fr[OFF],
                                 **mj), robot)
        xm = (held_tanh(plant, x0, tau, fr[ON]) if kind == "held"
              else replay(plant, x0, tau, dt))
        rows.append({"variant": label, "friction": kind, "substeps": sub,
                     "mujoco": {k: v for k, v in mj.items()}, "cause": cause,
                     "max_dev_deg": _dev(xm, pins[kind]),
                     "max_dev_dtheta_deg_s": float(np.degrees(np.abs(
                         xm[:, 4:] - pins[kind][:, 4:]).max())),
                     "seconds": time.perf_counter() - t0})
    p1 = replay(make_plant(_with(cfg, "pinocchio", 1, fr[ON]), robot), x0, tau, dt)
    return {"motion_deg": float(np.degrees(np.ptp(rec.x[:, :4], axis=0)).max()),
            "pinocchio_1_vs_16_substeps_friction_on_deg": _dev(p1, pins[ON]),
            "rows": rows}


def closed_loop(iterations: int, laws: tuple[str, ...] = LAWS) -> list[dict[str, Any]]:
    from scara_control.config import load_experiment
    from scara_control.engine import DivergenceError, build_setup, run_iteration

    rows = []
    for law in laws:
        for name, ov in SETTINGS.items():
            setup = build_setup(load_experiment(None, iterations, {"controller.name": law, **ov}))
            e_max: list[float] = []
            stopped = None
            t0 = time.perf_counter()
            try:
                for k in range(1, iterations + 1):
                    rec = run_iteration(setup.controller, setup.simulator, setup.reference, k)
                    e_max.append(float(max(rec.errors.e_max_deg)))
            except DivergenceError as exc:
                stopped = str(exc)
            rows.append({"law": law, "setting": name, "overrides": ov, "e_max_deg": e_max,
                         "stopped": stopped, "wall_s": time.perf_counter() - t0})
            print(f"  {law} / {name}: {', '.join(f'{v:.2e}' for v in e_max)}"
                  f"{'; ' + stopped if stopped else ''}", flush=True)
    return rows


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--iterations", type=int, default=15)
    ap.add_argument("--quick", action="store_true", help="open loop only")
    ap.add_argument("--out", type=Path, default=REPO_ROOT / "bench" / "mujoco_compare.json",
                    help="the JSON written (the study reads runs/study/mujoco_compare.json)")
    args = ap.parse_args(argv)
    ol = open_loop()
    out: dict[str, Any] = {"mujoco": mujoco.__version__, "open_loop": ol}
    print(f"open loop: iteration 1's applied torques (fuzzy_adaptive_ilc, closed loop on "
          f"Pinocchio), {ol['motion_deg']:.1f} deg of motion; Pinocchio 1 vs 16 sub-steps "
          f"(friction on): {ol['pinocchio_1_vs_16_substeps_friction_on_deg']:.2e} deg\n")
    print("| MuJoCo setting | friction | max dev [deg] | dtheta [deg/s] | cause |")
    print("|---|---|---|---|---|")
    for r in ol["rows"]:
        print(f"| {r['variant']} | {r['friction']} | {r['max_dev_deg']:.2e} | "
              f"{r['max_dev_dtheta_deg_s']:.1e} | {r['cause']} |")
    if not args.quick:
        print(f"\nclosed loop, {args.iterations} iterations, E_max [deg] per iteration")
        out["closed_loop"] = cl = closed_loop(args.iterations)
        out["iterations"] = args.iterations
        print("\n| law | plant | first E_max | best | final E_max | stopped |")
        print("|---|---|---|---|---|---|")
        for r in cl:
            e = r["e_max_deg"]
            print(f"| {r['law']} | {r['setting']} | {e[0]:.3e} | {min(e):.3e} | {e[-1]:.3e} "
                  f"(it. {len(e)}) | {r['stopped'] or '-'} |")
    path = args.out
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(out, indent=2) + "\n")
    print(f"\nwrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
