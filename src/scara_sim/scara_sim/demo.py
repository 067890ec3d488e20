"""Model self-check and demo: prints the figures of the robot model and draws it.

    .venv/bin/python -m scara_sim.demo [--out docs/figures/robot_home.png] [--no-plot]
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path

import numpy as np

from scara_sim.dynamics import ClosedChainDynamics, ModelConfig
from scara_sim.stepper import ConstraintStepper
from scara_sim.kinematics import Kinematics
from scara_sim.lumped import LumpedDynamics
from scara_common.paths import source_root
from scara_sim.params import load_robot_params
from scara_sim.plant import FrictionConfig, Plant, free_motion, load_plant_config
from scara_sim.render import HOME_POSE, render_robot

DEFAULT_OUT = (source_root() or Path.cwd()) / "docs" / "figures" / "robot_home.png"


def _rel(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.max(np.abs(a - b)) / np.max(np.abs(b)))


def self_check(seed: int = 0, n: int = 200) -> dict[str, float]:
    """Figures of the model on random workspace states (all should be tiny except 'real')."""
    params = load_robot_params()
    cfg = load_plant_config()
    kin = Kinematics(params)
    lumped = LumpedDynamics(params)
    equiv = ClosedChainDynamics(params, ModelConfig(bar_inertia="lumped", ee_inertia=0.0))
    real = ClosedChainDynamics(params, cfg.model)
    oracle = ConstraintStepper(params, cfg.model)
    rng = np.random.default_rng(seed)
    low, high = np.array([-0.17, -0.1, -0.65, -np.pi]), np.array([0.17, 0.1, -0.45, np.pi])
    out = {"ik_fk": 0.0, "lumped_equiv_M": 0.0, "lumped_equiv_tau": 0.0, "oracle": 0.0,
           "fwd_inv": 0.0, "real_vs_lumped_M": 0.0}
    for _ in range(n):
        pose = rng.uniform(low, high)
        th, dth, ddth = kin.inverse(pose), 3 * rng.normal(size=4), 20 * rng.normal(size=4)
        out["ik_fk"] = max(out["ik_fk"], float(np.max(np.abs(kin.forward(th) - pose))))
        out["lumped_equiv_M"] = max(out["lumped_equiv_M"],
                                    _rel(equiv.mass_matrix(th), lumped.mass_matrix(th)))
        out["lumped_equiv_tau"] = max(out["lumped_equiv_tau"], _rel(
            equiv.inverse(th, dth, ddth), lumped.inverse(th, dth, ddth)))
        tau = real.inverse(th, dth, ddth)
        out["oracle"] = max(out["oracle"], _rel(oracle.forward(th, dth, tau), ddth))
        out["fwd_inv"] = max(out["fwd_inv"], _rel(real.forward(th, dth, tau), ddth))
        out["real_vs_lumped_M"] = max(out["real_vs_lumped_M"],
                                      _rel(real.mass_matrix(th), lumped.mass_matrix(th)))
    # energy check: free motion without friction (the default plant has friction)
    plant = Plant(config=dataclasses.replace(cfg, friction=FrictionConfig()), params=params)
    x0 = np.concatenate([kin.inverse(HOME_POSE), [0.5, -0.3, 0.2, 0.4]])
    t0 = time.perf_counter()
    motion = free_motion(plant, x0, 1000)
    out["step_us"] = (time.perf_counter() - t0) * 1e3
    out["energy_drift_1s"] = motion.drift
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=DEFAULT_OUT, help="picture to write")
    ap.add_argument("--no-plot", action="store_true", help="skip the picture")
    ap.add_argument("--samples", type=int, default=200, help="random states to check")
    args = ap.parse_args(argv)
    params = load_robot_params()
    kin = Kinematics(params)
    real = ClosedChainDynamics(params, load_plant_config().model)
    th = kin.inverse(HOME_POSE)
    m = real.mass_matrix(th)
    print("parallel SCARA robot model (Table 1 of Wu, Niu, Li 2023; layout in "
          "src/scara_sim/README.md)")
    print(f"  home pose {HOME_POSE.tolist()} -> theta [deg] "
          f"{np.round(np.degrees(th), 3).tolist()}")
    print(f"  Pinocchio tree: nq = {real.model.nq}, nv = {real.model.nv} "
          f"(4 actuated + 8 elbow + 3 platform + phi; upper platform = mimic of phi)")
    print(f"  M(home) eigenvalues [kg m^2]: {np.round(np.linalg.eigvalsh(m), 5).tolist()}")
    print(f"  G(home) [N m]: {np.round(real.gravity(th), 4).tolist()}")
    fig = self_check(n=args.samples)
    print(f"self-check on {args.samples} random workspace states (max over states):")
    rows = [("IK -> FK pose error [m, rad]", "ik_fk", 1e-10),
            ("Pinocchio (lumped bars) vs Eq. 2-3, M (rel)", "lumped_equiv_M", 1e-9),
            ("Pinocchio (lumped bars) vs Eq. 2-3, tau (rel)", "lumped_equiv_tau", 1e-9),
            ("constraintDynamics oracle vs projection (rel)", "oracle", 1e-8),
            ("forward(inverse(ddtheta)) - ddtheta (rel)", "fwd_inv", 1e-9),
            ("energy drift over 1 s of 1 ms steps (rel)", "energy_drift_1s", 1e-6)]
    ok = True
    for label, key, bound in rows:
        good = fig[key] < bound
        ok &= good
        print(f"  {label:48s} {fig[key]:.2e}  (< {bound:.0e}: {'ok' if good else 'FAIL'})")
    print(f"  real plant (uniform bars, ee inertia) vs Eq. 2-3, M (rel): "
          f"{fig['real_vs_lumped_M']:.3f}  (model mismatch, by design)")
    print(f"  plant step (tree RK4, this run, not a benchmark): {fig['step_us']:.0f} us")
    if not args.no_plot:
        path = render_robot(kin, HOME_POSE, args.out)
        print(f"wrote {path}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
