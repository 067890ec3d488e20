"""Benchmark: time to build the pick-path reference (writes bench/results_traj.json).

Timings are reported as ratios to a reference measured in the same run: the bare
closed-form IK over the same 251 poses (the least any reference builder must do).
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Callable

import numpy as np

from scara_sim.kinematics import Kinematics
from scara_sim.params import load_robot_params
from scara_traj.path import PathConfig, PickPath, make_reference
from scara_common.bench_stamp import bench_stamp

REPO_ROOT = Path(__file__).resolve().parents[1]

REPEATS = 7


def best_time(fn: Callable[[], object], repeats: int = REPEATS) -> float:
    """Minimum wall time of `repeats` calls  [s]."""
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def main() -> None:
    kin = Kinematics(load_robot_params())
    cfg = PathConfig()
    tau = np.linspace(0.0, 1.0, cfg.n_samples)
    poses = PickPath(cfg).evaluate(tau)[0]
    t_ik = best_time(lambda: [kin.inverse(x) for x in poses])
    t_spline = best_time(lambda: PickPath(cfg))
    path = PickPath(cfg)
    t_eval = best_time(lambda: path.evaluate(tau))
    t_build = best_time(lambda: make_reference(cfg, kin))
    rows = {
        "ik_251_poses (reference)": t_ik,
        "pick_path_construction": t_spline,
        "path_evaluate_251": t_eval,
        "make_reference": t_build,
    }
    print(f"{'step':28s} {'seconds':>10s} {'ratio to IK':>12s}")
    for name, t in rows.items():
        print(f"{name:28s} {t:10.5f} {t / t_ik:12.2f}")
    result = {
        "reference": "closed-form IK of the 251 path poses, same run",
        "repeats": REPEATS,
        "seconds": {k.split(" ")[0]: v for k, v in rows.items()},
        "ratio_to_ik": {k.split(" ")[0]: v / t_ik for k, v in rows.items()},
        "goal": "make_reference well under 1 s (built at node start-up and in tests)",
        "goal_met": t_build < 0.5,
    }
    out = REPO_ROOT / "bench" / "results_traj.json"
    Path(out).parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({**bench_stamp(), **result}, indent=2) + "\n")
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
