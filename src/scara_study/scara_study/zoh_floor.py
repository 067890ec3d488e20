"""The ZOH floor of the default path (scara_control.hold_floor), printed or as JSON for the
study (scripts/run_study.sh writes runs/study/hold_floor.json).

    python -m scara_study.zoh_floor [--points 8] [--substeps 8] [--json]
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from scara_control import engine
from scara_control.config import load_experiment
from scara_control.hold_floor import hold_floor
from scara_sim.kinematics import Kinematics



def main(argv: list[str] | None = None) -> int:
    """python -m scara_study.zoh_floor: the ZOH floor of the default path."""
    ap = argparse.ArgumentParser(prog="python -m scara_study.zoh_floor")
    ap.add_argument("--points", type=int, default=8, help="dense points per interval")
    ap.add_argument("--substeps", type=int, default=8,
                    help="plant steps per ms (the plant's scheme: adaptive, error-controlled "
                    "in each step; rk4: fixed)")
    ap.add_argument("--json", action="store_true", help="print the figures as JSON")
    args = ap.parse_args(argv)
    cfg = load_experiment(iterations=1, overrides={"controller.name": "noilc"})
    setup = engine.build_setup(cfg)
    c = cfg.controller
    fl = hold_floor(setup.plant, setup.reference, Kinematics(cfg.robot), c.kp0, c.kd0,
                    setup.controller.tau_ff, args.points, per_ms=args.substeps)
    if args.json:
        print(json.dumps({"points": args.points, "plant_steps_per_ms": args.substeps,
                          **fl.as_dict()}, indent=2))
        return 0
    fmt = "  ".join
    print(f"ZOH floor of the default path, {args.points} points per 1 ms interval, "
          f"{args.substeps} plant steps per ms, {len(fl.costs)} Gauss-Newton evaluations "
          f"(gradient {fl.gradient:.1e})")
    print("  worst [deg]   " + fmt(f"{v:.3e}" for v in np.degrees(fl.worst)))
    print("  rms [deg]     " + fmt(f"{v:.3e}" for v in np.degrees(fl.rms)))
    print("  at samples    " + fmt(f"{v:.3e}" for v in np.degrees(fl.sampled_worst)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
