#!/usr/bin/env python3
"""Benchmark of the MuJoCo engine against the Pinocchio plant (issue 11, part 4).

Step time of `MujocoPlant.step` (1 ms) as a ratio to `Plant.step` (tree RK4) and to one
bare pinocchio.aba on the tree, all measured in this run (interleaved, best of repeats),
and each MuJoCo setting's error: max joint deviation [deg] from the Pinocchio plant over
one iteration of the pick path's feedforward torques plus seeded 2 N m rms steps (the
input of tests/test_mujoco.py). Writes bench/results_mujoco.json.
"""

from __future__ import annotations

import dataclasses
import json
import platform
import timeit
from pathlib import Path

import mujoco
import numpy as np
import pinocchio as pin

from scara_sim.kinematics import Kinematics
from scara_sim.mujoco_plant import feedforward_torques, replay
from scara_sim.params import load_robot_params
from scara_sim.plant import load_plant_config, make_plant
from scara_traj.path import load_path_config, make_reference
from scara_common.bench_stamp import bench_stamp

REPO_ROOT = Path(__file__).resolve().parents[1]
POSE = np.array([0.02, -0.03, -0.55, 0.3])
DTH = np.array([0.5, -0.3, 0.2, 0.4])
SETTINGS = {"mujoco_rk4": {}, "mujoco_rk4_screw_equality": {"screw": "equality"},
            "mujoco_implicitfast": {"integrator": "implicitfast"},
            "mujoco_project_rk4_on_mj_forward": {"integrator": "project_rk4_on_mj_forward"}}


def main() -> int:
    robot, cfg = load_robot_params(), load_plant_config()
    plants = {"pinocchio": make_plant(dataclasses.replace(cfg, engine="pinocchio"), robot)}
    for name, mj in SETTINGS.items():
        plants[name] = make_plant(dataclasses.replace(
            cfg, engine="mujoco", mujoco=dataclasses.replace(cfg.mujoco, **mj)), robot)
    pinp = plants["pinocchio"]
    th = pinp.model.kin.inverse(POSE)
    tau = pinp.model.gravity(th)
    stepper = pinp.stepper
    q, v = stepper.tree(th, DTH)
    tau_tree = np.zeros(stepper.nv)
    tau_tree[stepper.i_theta] = tau

    def stepping(plant):  # noqa: ANN001, ANN202
        state = {"x": np.concatenate([th, DTH])}
        data = plant.new_data()

        def run() -> None:
            state["x"] = plant.step(data, state["x"], tau, 1e-3)
        return run
    fns = {k: stepping(p) for k, p in plants.items()}
    fns["aba"] = lambda: pin.aba(stepper.model, stepper.data, q, v, tau_tree)
    best = {k: np.inf for k in fns}
    for _ in range(7):  # interleaved: load changes hit every entry alike
        for k, fn in fns.items():
            n = 2000 if k == "aba" else 100
            best[k] = min(best[k], timeit.timeit(fn, number=n) / n * 1e6)

    ref = make_reference(load_path_config(), Kinematics(robot))
    x0 = np.concatenate([ref.q[0], ref.dq[0]])
    torques = feedforward_torques(pinp.model, cfg, ref.q, ref.dq, ref.ddq)
    torques = torques + np.random.default_rng(7).normal(0.0, 2.0, torques.shape)
    xp = replay(pinp, x0, torques, ref.dt)  # (on a fresh data)
    dev = {}
    for k in SETTINGS:
        xm = replay(plants[k], x0, torques, ref.dt)
        dev[k] = float(np.degrees(np.abs(xm[:, :4] - xp[:, :4]).max()))

    aba, ours = best["aba"], best["pinocchio"]
    print(f"{'plant step, 1 ms':30s} {'us':>8s} {'x ours':>7s} {'x aba':>7s} {'dev [deg]':>10s}")
    for k in plants:
        d = f"{dev[k]:10.2e}" if k in dev else f"{'(oracle)':>10s}"
        print(f"{k:30s} {best[k]:8.1f} {best[k] / ours:7.2f} {best[k] / aba:7.1f} {d}")
    print(f"{'pinocchio.aba (tree)':30s} {aba:8.1f}")
    out = {
        "python": platform.python_version(),
        "mujoco": mujoco.__version__,
        "pinocchio": pin.__version__,
        "times_us": {**{f"step_{k}": best[k] for k in plants}, "pinocchio_aba_tree": aba},
        "ratios_to_pinocchio_step": {k: best[k] / ours for k in plants},
        "ratios_to_aba": {k: best[k] / aba for k in plants},
        "max_dev_deg_one_iteration": dev,
        "settings": {k: {**dataclasses.asdict(plants[k].config.mujoco)} for k in SETTINGS},
    }
    path = REPO_ROOT / "bench" / "results_mujoco.json"
    path.parent.mkdir(exist_ok=True)
    path.write_text(json.dumps({**bench_stamp(), **out}, indent=2) + "\n")
    print(f"wrote {path.relative_to(REPO_ROOT)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
