"""The study's robustness table: every learning law on plants and paths its model lacks.

    python -m scara_study.robustness [--runs runs/study/robust] [--iterations 40]
        [--only CASE ...] [--laws LAW ...]

Each case changes the default scenario in one way the controller's nominal model does not
know (or the engine that plays the robot); every learning law runs `iterations` iterations
of it in the batch engine, and `section` renders the table of docs/results.md from the run
folders (first and final error, sampled and continuous, and whether E_rms rose above 1.1x
its best by the last iteration).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from scara_control import engine
from scara_control.config import load_experiment
from scara_control.metrics import IterationErrors, MetricsError, read_summary
from scara_control.nominal import factor_for

LAWS = ("d_ilc", "pd_ilc", "ocl_pd_ilc", "fuzzy_adaptive_ilc", "noilc")
ITERATIONS = 40
RISE = 1.1  # E_rms of the last iteration above RISE x its best: "rose"
MASSES = ("m_b", "m_l", "m_1", "m_2")
PAYLOAD = 0.5  # kg on the lower sub-platform (the tool's side), unknown to the controller
BOTH_DIST_NOISE = {"disturbance.periodic.enabled": True,
                   "disturbance.non_periodic.enabled": True,
                   "sensor.noise_enabled": True, "sensor.quantization_enabled": True}


@dataclass(frozen=True)
class Case:
    key: str
    title: str
    overrides: dict[str, Any]


def _masses(scale: float) -> dict[str, float]:
    """The nominal masses at `scale` x the plant's (factors on robot.*, params/robot.yaml)."""
    return {f"nominal.mismatch.{m}": scale for m in MASSES}


def cases() -> list[Case]:
    """The robustness cases (the nominal masses relative to the plant's own)."""
    exp = load_experiment(iterations=1)
    robot, nominal, ee = exp.robot, exp.nominal, exp.nominal_extras.ee_inertia
    return [
        Case("masses_plus30", "nominal masses +30 %", _masses(1.3)),
        Case("masses_minus30", "nominal masses -30 %", _masses(0.7)),
        Case("ee_plus50", "nominal ee inertia +50 %", {"nominal.ee_inertia": 1.5 * ee}),
        Case("ee_minus50", "nominal ee inertia -50 %", {"nominal.ee_inertia": 0.5 * ee}),
        Case("payload", f"{PAYLOAD:g} kg payload on the platform",
             # the model keeps its m_2: its factor on the heavier robot.m_2, exactly
             {"robot.m_2": robot.m_2 + PAYLOAD,
              "nominal.mismatch.m_2": factor_for(robot.m_2 + PAYLOAD, nominal.m_2)}),
        Case("slow_path", "slower path (0.35 s)", {"path.duration": 0.35}),
        Case("fast_path", "faster path (0.20 s)", {"path.duration": 0.20}),
        Case("dist_noise", "both disturbances + noise + quantisation", BOTH_DIST_NOISE),
        *mujoco_cases(),
    ]


def mujoco_cases() -> list[Case]:
    """Each honest MuJoCo setting (MuJoCo's own mj_step, constraints and friction)."""
    return [Case(f"mujoco_{name}", f"MuJoCo mj_step, {title}",
                 {"engine": "mujoco", **over}) for name, title, over in MUJOCO_SETTINGS]


MUJOCO_SETTINGS: tuple[tuple[str, str, dict[str, Any]], ...] = (
    ("rk4", "RK4 (stiff equalities, the default)", {"mujoco.integrator": "RK4"}),
    ("rk4_soft", "RK4, MuJoCo's default solref 20 ms / solimp 0.9, 0.95",
     {"mujoco.integrator": "RK4", "mujoco.timeconst": 0.02, "mujoco.impedance": 0.9,
      "mujoco.impedance_max": 0.95}),
    ("implicitfast", "implicitfast", {"mujoco.integrator": "implicitfast"}),
    ("screw_equality", "RK4, screw as a soft equality",
     {"mujoco.integrator": "RK4", "mujoco.screw": "equality"}),
)


def run_case(case: Case, law: str, folder: Path, iterations: int) -> dict[str, Any]:
    """One law on one case into folder/summary.json; a refused or diverged run is recorded
    with its reason (folder/failed.json)."""
    t0 = time.perf_counter()
    try:
        cfg = load_experiment(iterations=iterations,
                              overrides={**case.overrides, "controller.name": law,
                                         "controller.stability.action": "warn"})
        setup = engine.build_setup(cfg)
        result = engine.run(setup)
        engine.write_run(folder, setup, result)
        return {"ok": True, "seconds": time.perf_counter() - t0}
    except ValueError as exc:
        folder.mkdir(parents=True, exist_ok=True)
        doc = {"ok": False, "reason": f"{type(exc).__name__}: {exc}",
               "seconds": time.perf_counter() - t0}
        (folder / "failed.json").write_text(json.dumps(doc, indent=2) + "\n")
        return doc


def run_all(runs_dir: Path, iterations: int = ITERATIONS,
            only: Sequence[str] | None = None, laws: Sequence[str] | None = None) -> None:
    for case in cases():
        if only and case.key not in only:
            continue
        for law in laws or LAWS:
            res = run_case(case, law, runs_dir / case.key / law, iterations)
            print(f"robustness {case.key:22s} {law:20s} "
                  f"{'ok' if res['ok'] else 'FAILED: ' + res['reason'][:80]}"
                  f"  {res['seconds']:.1f} s", flush=True)


@dataclass(frozen=True)
class Outcome:
    """What the table shows of one run [deg]."""

    first: float  # max over joints, iteration 1, true state at the samples
    final: float
    final_cont: float  # max over joints of the continuous error, last iteration
    rms_best: float  # min over iterations of max-joint E_rms (true, sampled)
    rms_last: float
    iterations: int
    stopped: str  # the learning supervisor's last word ('' when it never acted)

    @property
    def rose(self) -> bool:
        return self.rms_last > RISE * self.rms_best


def outcome(folder: Path) -> Outcome | str:
    """The run's Outcome, or why there is none."""
    failed = folder / "failed.json"
    if failed.is_file():
        return json.loads(failed.read_text())["reason"]
    try:
        doc = read_summary(folder)
    except MetricsError as exc:
        return f"not run ({exc})"
    its: list[IterationErrors] = doc["iterations"]
    rms = [max(i.e_true_rms_deg or i.e_rms_deg) for i in its]
    events = doc.get("learning_events") or []
    return Outcome(max(its[0].e_true_max_deg or its[0].e_max_deg),
                   max(its[-1].e_true_max_deg or its[-1].e_max_deg),
                   max(its[-1].e_cont_max_deg or (np.nan,)), min(rms), rms[-1], len(its),
                   events[-1]["action"] + f" (iteration {events[-1]['iteration']})"
                   if events else "")


def section(runs_dir: Path, laws: Sequence[str] | None = None) -> str:
    """The markdown table of the robustness runs (a line saying how to make it if absent)."""
    if not runs_dir.is_dir():
        return ("Not run here: `python -m scara_study.robustness --runs "
                f"{runs_dir}` (part of `scripts/run_study.sh`).\n")
    head = ("| case | law | it. | first (sampled) | final (sampled) | final (continuous) | "
            f"E_rms last / best | rose > {RISE:g}x | learning supervisor |")
    rows = [head, "| " + " | ".join(["---"] * 9) + " |"]
    for case in cases():
        for law in laws or LAWS:
            o = outcome(runs_dir / case.key / law)
            if isinstance(o, str):
                rows.append(f"| {case.title} | {law} | - | {o[:90]} | | | | | |")
                continue
            rows.append(f"| {case.title} | {law} | {o.iterations} | {o.first:.2e} | "
                        f"{o.final:.2e} | {o.final_cont:.2e} | "
                        f"{o.rms_last / o.rms_best:.2f} | {'**yes**' if o.rose else 'no'} | "
                        f"{o.stopped or '-'} |")
    return "\n".join(rows) + "\n"


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m scara_study.robustness", description=__doc__)
    ap.add_argument("--runs", type=Path, default=Path("runs/study/robust"))
    ap.add_argument("--iterations", type=int, default=ITERATIONS)
    ap.add_argument("--only", nargs="*", default=None, help="case keys to (re)run")
    ap.add_argument("--laws", nargs="*", default=None, choices=LAWS,
                    help="laws to (re)run (all by default)")
    args = ap.parse_args(argv)
    run_all(args.runs, args.iterations, args.only, args.laws)
    print(section(args.runs, args.laws))
    return 0


if __name__ == "__main__":
    sys.exit(main())
