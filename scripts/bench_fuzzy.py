#!/usr/bin/env python3
"""Benchmark of the fuzzy gain scheduler against scikit-fuzzy (same run, same inputs).

Reports microseconds per scheduler call (all four joints, dKp and dKd) for
`FuzzyScheduler.gains` with evaluation 'surface' (the 1 kHz default) and 'exact', and for
scikit-fuzzy's ControlSystemSimulation (one compute() per joint, cache off), their ratios,
the largest difference exact - scikit-fuzzy and surface - exact on the benchmark inputs,
and the one-off build time of the surface. Writes bench/results_fuzzy.json; `--figure PATH`
also draws the control surfaces (the paper's Figure 4) to PATH.
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import time
from pathlib import Path

import numpy as np
import skfuzzy

from scara_control.fuzzy import (FuzzyConfig, FuzzyScheduler, MamdaniInference, RuleBase,
                                 build_surface_table)
from scara_common.config import to_dict
from scara_common.bench_stamp import bench_stamp

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))  # the scikit-fuzzy oracle is test support
from fuzzy_oracle import OracleScheduler  # noqa: E402


def _inputs(cfg: FuzzyConfig, n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """n input pairs (n, 4) over each joint's domain widened by 10 % each side."""
    rng = np.random.default_rng(seed)
    out = []
    for lo, hi in ((cfg.e_min, cfg.e_max), (cfg.de_min, cfg.de_max)):
        lo, hi = np.array(lo), np.array(hi)
        span = hi - lo
        out.append(rng.uniform(lo - 0.1 * span, hi + 0.1 * span, size=(n, 4)))
    return out[0], out[1]


def _time_per_call(fn, e: np.ndarray, de: np.ndarray, repeats: int) -> float:
    """Best of `repeats` passes over all inputs, seconds per call."""
    best = np.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        for i in range(e.shape[0]):
            fn(e[i], de[i])
        best = min(best, (time.perf_counter() - t0) / e.shape[0])
    return best


def bench(n_fast: int, n_sk: int, mapping: str) -> dict:
    cfg = FuzzyConfig(mapping=mapping, evaluation="exact")
    fast = FuzzyScheduler(cfg)
    surf = FuzzyScheduler(FuzzyConfig(mapping=mapping, evaluation="surface"))
    t0 = time.perf_counter()  # the surface's one-off build (uncached)
    build_surface_table(MamdaniInference(RuleBase(), surf.sets, surf.config.output_points),
                        surf.config.surface_resolution)
    t_build = time.perf_counter() - t0
    oracle = OracleScheduler(cfg, cache=False)
    e, de = _inputs(cfg, n_fast, seed=1)
    fast.gains(e[0], de[0])  # warm-up
    surf.gains(e[0], de[0])
    oracle.gains(e[0], de[0])
    t_fast = _time_per_call(fast.gains, e, de, repeats=3)
    t_surf = _time_per_call(surf.gains, e, de, repeats=3)
    t_sk = _time_per_call(oracle.gains, e[:n_sk], de[:n_sk], repeats=1)
    s_kp = s_kd = 0.0
    for i in range(n_fast):
        a, b = surf.gains(e[i], de[i]), fast.gains(e[i], de[i])
        s_kp = max(s_kp, float(np.max(np.abs(a.d_kp - b.d_kp))))
        s_kd = max(s_kd, float(np.max(np.abs(a.d_kd - b.d_kd))))
    d_kp = d_kd = 0.0
    for i in range(n_sk):
        a, b = fast.gains(e[i], de[i]), oracle.gains(e[i], de[i])
        d_kp = max(d_kp, float(np.max(np.abs(a.d_kp - b.d_kp))))
        d_kd = max(d_kd, float(np.max(np.abs(a.d_kd - b.d_kd))))
    fine = FuzzyScheduler(FuzzyConfig(mapping=mapping, output_points=6001, evaluation="exact"))
    disc = max(float(np.max(np.abs(fast.gains(e[i], de[i]).d_kp - fine.gains(e[i], de[i]).d_kp)))
               for i in range(200))
    return {
        "mapping": mapping,
        "us_per_call_fuzzy_scheduler": t_fast * 1e6,
        "us_per_call_surface": t_surf * 1e6,
        "us_per_call_skfuzzy": t_sk * 1e6,
        "ratio_skfuzzy_over_scheduler": t_sk / t_fast,
        "ratio_exact_over_surface": t_fast / t_surf,
        "surface_build_s": t_build,
        "calls_timed_scheduler": n_fast, "calls_timed_skfuzzy": n_sk,
        "max_abs_diff_d_kp": d_kp, "max_abs_diff_d_kd": d_kd,
        "surface_max_abs_diff_d_kp": s_kp, "surface_max_abs_diff_d_kd": s_kd,
        "surface_max_diff_fraction_of_range": max(s_kp / (cfg.kp_max - cfg.kp_min),
                                                  s_kd / (cfg.kd_max - cfg.kd_min)),
        "d_kp_change_601_to_6001_output_points": disc,
    }


def plot(path: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    rows = [("linear", 0), ("linear", 1), ("zero_centred", 0)]
    fig = plt.figure(figsize=(10, 12))
    for r, (mapping, joint) in enumerate(rows):
        cfg = FuzzyConfig(mapping=mapping)
        sched = FuzzyScheduler(cfg)
        e, de = np.meshgrid(np.linspace(cfg.e_min[joint], cfg.e_max[joint], 61),
                            np.linspace(cfg.de_min[joint], cfg.de_max[joint], 61))
        kp, kd = sched.surface(joint, e, de)
        for c, (z, name) in enumerate(((kp, "dKp [N m/rad]"), (kd, "dKd [N m s/rad]"))):
            ax = fig.add_subplot(3, 2, 2 * r + c + 1, projection="3d")
            ax.plot_surface(e, de, z, cmap="viridis", linewidth=0)
            ax.set_xlabel("e [rad]")
            ax.set_ylabel("de [rad/s]")
            ax.set_title(f"joint {joint + 1}, {mapping}: {name}", fontsize=9)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=90)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--calls", type=int, default=2000, help="scheduler calls timed")
    ap.add_argument("--sk-calls", type=int, default=10, help="scikit-fuzzy calls timed")
    ap.add_argument("--out", type=Path, default=ROOT / "bench" / "results_fuzzy.json")
    ap.add_argument("--figure", type=Path, default=None, help="also draw the surfaces")
    args = ap.parse_args()
    results = [bench(args.calls, args.sk_calls, m) for m in ("linear", "zero_centred")]
    out = {"area": "fuzzy", "what": "one call = dKp and dKd for all four joints",
           "results": results, "config_default": to_dict(FuzzyConfig()),
           "python": platform.python_version(), "numpy": np.__version__,
           "skfuzzy": skfuzzy.__version__}
    print(f"{'mapping':<14}{'exact us':>10}{'skfuzzy us':>12}{'ratio':>7}"
          f"{'max |diff| dKp':>16}{'dKd':>10}{'surface us':>12}{'x faster':>9}"
          f"{'surf-exact dKp':>16}{'dKd':>8}{'build s':>9}")
    for r in results:
        print(f"{r['mapping']:<14}{r['us_per_call_fuzzy_scheduler']:>10.1f}"
              f"{r['us_per_call_skfuzzy']:>12.0f}{r['ratio_skfuzzy_over_scheduler']:>7.0f}"
              f"{r['max_abs_diff_d_kp']:>16.2e}{r['max_abs_diff_d_kd']:>10.2e}"
              f"{r['us_per_call_surface']:>12.1f}{r['ratio_exact_over_surface']:>9.1f}"
              f"{r['surface_max_abs_diff_d_kp']:>16.3f}{r['surface_max_abs_diff_d_kd']:>8.3f}"
              f"{r['surface_build_s']:>9.2f}")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps({**bench_stamp(), **out}, indent=2) + "\n")
    print(f"wrote {args.out}")
    if args.figure is not None:
        plot(args.figure)
        print(f"wrote {args.figure}")


if __name__ == "__main__":
    main()
