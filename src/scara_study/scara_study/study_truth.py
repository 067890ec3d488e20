"""docs/results.md's fields on the truth of the figures: the hold floor, noilc against it,
the sensor-noise target, the robustness table and the engine cross-check.

Read from the study's run folder (scripts/run_study.sh writes hold_floor.json,
mujoco_compare.json, robust/ beside the experiments' folders); nothing typed in.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Callable, Mapping

import numpy as np

from scara_study import robustness

TARGET_CONT = 2e-5  # deg, noilc's continuous worst error (issue 18)
FLOOR_RATIO = 1.3  # noilc's continuous worst error within this of the hold floor
COUNT_RATIO = 2.0  # the true continuous error with the sensor on, in encoder counts
HOLD_FLOOR_FILE = "hold_floor.json"
ENGINE_FILE = "mujoco_compare.json"
ROBUST_DIR = "robust"


def _cells(values: Any) -> str:
    """Table cells of floats: 'a | b | c' in the page's 3-digit form."""
    return " | ".join(f"{float(v):.2e}" for v in values)


def fields(runs_dir: Path, summaries: Mapping[str, Mapping[str, Any]],
           ok: Callable[[bool], str], counts_per_rev: int) -> dict[str, str]:
    """The ${...} fields of the template's truth sections."""
    fl = json.loads((runs_dir / HOLD_FLOOR_FILE).read_text())
    worst = np.array(fl["worst_deg"])
    no = summaries["noilc"]["iterations"][-1]
    cont = np.array(no.e_cont_max_deg)
    ratio = cont / worst
    count = 360.0 / counts_per_rev
    noise = np.array(summaries["noilc_noise"]["iterations"][-1].e_cont_max_deg)
    cases, bad = 0, []
    for case in robustness.cases():
        o = robustness.outcome(runs_dir / ROBUST_DIR / case.key / "noilc")
        if isinstance(o, str):
            bad.append(f"{case.key}: {o[:60]}")
            continue
        cases += 1
        if o.rose and "stop_learning" not in o.stopped:
            bad.append(f"{case.key}: E_rms {o.rms_last / o.rms_best:.2f}x its best")
    return {
        "floor_text": f"{float(worst.max()):.2e} deg worst",
        "floor_points": str(fl["points"]),
        "floor_worst": _cells(fl["worst_deg"]), "floor_rms": _cells(fl["rms_deg"]),
        "floor_sampled": _cells(fl["sampled_worst_deg"]),
        "noilc_cont_text": f"{', '.join(f'{v:.2e}' for v in cont)} deg ("
                           f"{float(ratio.max()):.2f}x the floor at worst)",
        "noilc_cont_ok": ok(bool(np.all(cont <= TARGET_CONT)
                                 and np.all(ratio <= FLOOR_RATIO))),
        "noilc_cont_row": ", ".join(f"{v:.2e}" for v in cont),
        "noilc_floor_ratio": f"{float(ratio.min()):.2f}-{float(ratio.max()):.2f}",
        "count_text": f"{count:.2e} deg per count, so <= {COUNT_RATIO * count:.2e} deg",
        "noilc_noise_true_text": ", ".join(f"{v:.2e}" for v in noise) + " deg",
        "noilc_noise_true_ok": ok(bool(np.all(noise <= COUNT_RATIO * count))),
        "robust_it": str(robustness.ITERATIONS),
        "robust_text": (f"{cases} cases run; " + ("none rose" if not bad else
                                                  "; ".join(bad))),
        "robust_ok": ok(not bad and cases == len(robustness.cases())),
        "robust_table": robustness.section(runs_dir / ROBUST_DIR),
        "engine_section": engine_section(runs_dir / ENGINE_FILE),
    }


def engine_section(path: Path) -> str:
    """The open-loop cross-check table of scripts/mujoco_compare.py --quick."""
    if not path.is_file():
        return (f"Not run here: `scripts/mujoco_compare.py --quick --out {path}` (part of "
                "`scripts/run_study.sh`).\n")
    ol = json.loads(path.read_text())["open_loop"]
    rows = ["| MuJoCo setting | friction | max joint deviation [deg] | cause |",
            "| --- | --- | --- | --- |"]
    rows += [f"| {r['variant']} | {r['friction']} | {r['max_dev_deg']:.2e} | {r['cause']} |"
             for r in ol["rows"]]
    return (f"One closed-loop iteration's applied torques (fuzzy adaptive ILC, iteration 1, "
            f"{ol['motion_deg']:.0f} deg of joint motion) replayed open loop on MuJoCo "
            "(`engine=mujoco`: an MJCF generated from robot.yaml, stepped by MuJoCo's own "
            "`mj_step` with its own equality constraints and friction) against the Pinocchio "
            "plant (`scripts/mujoco_compare.py`). The two engines agree where they model the "
            "same physics (stiff loop closures, no dry friction); each other row isolates one "
            "modelling difference and its size.\n\n" + "\n".join(rows) + "\n")
