"""Batch engine: N iterations of the pick path in-process, on the same plant, path and
controller code the ROS nodes use (PlantSimulator + Controller protocol).

    python -m scara_control.engine --controller NAME --iterations N --out DIR

Each iteration starts at q_d(0), dq_d(0) (Assumption 1); the controller's memory carries
over. Errors come from the measured samples 0..N-1 and, beside them, from the true motion at
the samples and between them against the B-spline path (metrics.py: measured, sampled,
continuous). Writes DIR/summary.json, errors.csv (first and last iteration) and memory.npz.
"""

from __future__ import annotations

import argparse
import sys
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np
from numpy.typing import NDArray

from scara_control.config import (ExperimentConfig, StabilityConfig, controller_names,
                                  load_experiment)
from scara_control.controllers import make_controller, nominal_model
from scara_control.law_api import Law, LawPluginError
from scara_control.metrics import (IterationErrors, error_rows, iteration_errors,
                                   tracking_errors, true_errors, write_errors, write_summary)
from scara_control.nominal import mismatch_line, mismatch_table
from scara_control.laws import get_law
from scara_control.overrides import parse_sets
from scara_control.stability import StabilityReport, check_controller, enforce
from scara_common.config import to_dict
from scara_sim.disturbance import Disturbance, Sensor
from scara_sim.kinematics import Kinematics
from scara_sim.plant import Plant, make_plant
from scara_sim.simulator import PlantSimulator
from scara_traj.path import dense_reference, make_reference

Array = NDArray[np.float64]
ENGINE_NAME = "batch"


class DivergenceError(ValueError):
    """The closed loop blew up during an iteration (error limit or plant failure)."""


@dataclass
class IterationRecord:
    """Measured errors of one iteration (rad, rad/s) and its indices."""

    errors: IterationErrors
    e: Array
    de: Array
    tau: Array  # command (N-1, 4)
    x: Array | None = None  # true plant state [q, dq] per sample (N, 8)
    tau_applied: Array | None = None  # torque that acted over each step (N-1, 4): clipped
                                      # command + disturbance
    x_dense: Array | None = None  # true state at t_n + j dt / m, j = 1..m-1 (N-1, m-1, 8)
    e_true: Array | None = None  # q_d - true q at the samples (N, 4)
    e_cont: Array | None = None  # q_d - true q on the dense grid ((N-1) m + 1, 4)


@dataclass
class RunResult:
    controller: str
    dt: float
    t: Array
    iterations: list[IterationRecord] = field(default_factory=list)
    stability: StabilityReport | None = None
    seconds_per_iteration: float = 0.0

    @property
    def errors(self) -> list[IterationErrors]:
        return [r.errors for r in self.iterations]


@dataclass
class Setup:
    """The objects of one experiment, built once from an ExperimentConfig."""

    config: ExperimentConfig
    reference: Any
    controller: Law
    simulator: PlantSimulator
    plant: Plant
    dense_q_d: Array | None = None  # the path at the dense grid (path.dense_reference)


def build_setup(config: ExperimentConfig, reference: Any = None, plant: Plant | None = None,
                dense_q_d: Array | None = None) -> Setup:
    """Reference, plant (Pinocchio truth + friction), disturbance, sensor and controller;
    the path on the dense grid (`dense_q_d`, computed unless given) for the continuous
    error."""
    robot = config.robot
    if reference is None:
        reference = make_reference(config.path, Kinematics(robot))
    if plant is None:
        plant = make_plant(config.plant, robot)
    scen = config.scenario
    dist = (Disturbance(scen.disturbance, reference.t, reference.q, reference.dq, scen.seed)
            if scen.disturbance.any_enabled else None)
    sensor = (Sensor(scen.sensor, scen.seed, reference.n_samples)
              if scen.sensor.any_enabled else None)
    m = scen.dense_points
    if dense_q_d is None:
        dense_q_d = _dense_path(reference, robot, m)
    sim = PlantSimulator(plant, dist, sensor, reference.dt, m if dense_q_d is not None else 1)
    nominal = nominal_model(config.controller.name, config.nominal, config.nominal_extras)
    ctrl = make_controller(config.controller, config.law_config, reference, nominal,
                           {"fuzzy": config.fuzzy, **config.sections})
    return Setup(config, reference, ctrl, sim, plant, dense_q_d)


def _dense_path(reference: Any, robot: Any, m: int) -> Array | None:
    """The path on the dense grid of `reference`'s samples, or None for a reference that is
    not (a prefix of) its path config's grid, e.g. one built by hand."""
    path = getattr(reference, "config", None)
    if path is None:
        return None
    n = reference.n_samples
    dense = dense_reference(path, Kinematics(robot), m)[:(n - 1) * m + 1]
    if dense.shape[0] != (n - 1) * m + 1 or not np.allclose(dense[::m], reference.q,
                                                             rtol=0.0, atol=1e-9):
        return None
    return dense


def check_stability(setup: Setup) -> StabilityReport:
    """Discrete loop spectral radius with the plant's inertia along the path; raises or
    warns per controller.stability.action."""
    st = setup.config.controller.stability
    rep = check_controller(setup.controller, setup.plant.model.mass_matrix, setup.reference.dt,
                           st.delay, st.stride)
    enforce(rep, st.action)
    return rep


def run_iteration(ctrl: Law, sim: PlantSimulator, reference: Any, iteration: int,
                  dense_q_d: Array | None = None, limit: float | None = None
                  ) -> IterationRecord:
    """One pass of the path: the loop every engine (batch or ROS) must reproduce. With the
    path on the simulator's dense grid (`dense_q_d`), the record has the sampled and
    continuous errors of the true motion too."""
    n_s = reference.n_samples
    q_meas, dq_meas = np.empty((n_s, 4)), np.empty((n_s, 4))
    taus, applied, x_true = np.empty((n_s - 1, 4)), np.empty((n_s - 1, 4)), np.empty((n_s, 8))
    sim.reset(np.concatenate([reference.q[0], reference.dq[0]]), iteration)
    ctrl.reset_iteration()
    if limit is None:  # controller.stability.divergence_limit (the laws' shared config)
        shared = getattr(ctrl, "shared", None)
        limit = (shared.stability if shared is not None
                 else StabilityConfig()).divergence_limit
    q_d = reference.q
    for n in range(n_s - 1):
        q, dq = sim.measure()
        q_meas[n], dq_meas[n], x_true[n] = q, dq, sim.state
        err = float(np.abs(q_d[n] - q).max())
        if err > limit:
            raise DivergenceError(f"iteration {iteration}, sample {n}: |e| = {err:.3g} rad "
                                  f"exceeds controller.stability.divergence_limit = {limit:g}")
        tau = ctrl.command(n, q, dq)
        taus[n] = tau
        try:
            sim.step(tau)
        except ValueError as exc:
            raise DivergenceError(f"iteration {iteration}, sample {n}: plant step failed "
                                  f"({exc})") from exc
        applied[n] = sim.last_torque
    q, dq = sim.measure()
    q_meas[-1], dq_meas[-1], x_true[-1] = q, dq, sim.state
    ctrl.observe(n_s - 1, q, dq)
    ctrl.end_iteration()
    e, de = tracking_errors(reference.q, reference.dq, q_meas, dq_meas)
    if dense_q_d is None:
        return IterationRecord(iteration_errors(iteration, e, de), e, de, taus, x_true, applied)
    x_dense = sim.truth()[1]  # the states at the samples are x_true
    e_true, e_cont = true_errors(reference.q, dense_q_d, x_true, x_dense)
    errs = iteration_errors(iteration, e, de, e_true, e_cont, sim.dense_points)
    return IterationRecord(errs, e, de, taus, x_true, applied, x_dense, e_true, e_cont)


def run(setup: Setup, iterations: int | None = None,
        progress: Callable[[IterationErrors], None] | None = None) -> RunResult:
    """Run the experiment's iterations; progress(errors) after each."""
    n_it = setup.config.iterations if iterations is None else iterations
    result = RunResult(setup.controller.name, setup.reference.dt, setup.reference.t)
    result.stability = check_stability(setup)
    t0 = time.perf_counter()
    for k in range(1, n_it + 1):
        rec = run_iteration(setup.controller, setup.simulator, setup.reference, k,
                            setup.dense_q_d,
                            setup.config.controller.stability.divergence_limit)
        result.iterations.append(rec)
        if progress is not None:
            progress(rec.errors)
    result.seconds_per_iteration = (time.perf_counter() - t0) / max(n_it, 1)
    return result


def scenario_dict(config: ExperimentConfig) -> dict[str, Any]:
    """The scenario block of summary.json (engine's, coordinator's, sweep points'): every
    resolved parameter of the run (disturbances, sensor, seed, controller, fuzzy, nominal
    model, robot, plant, path) plus the overrides and the params files."""
    spec = get_law(config.controller.name)
    return {**to_dict(config.scenario), "controller_config": to_dict(config.controller),
            "law_config": {spec.namespace: to_dict(config.law_config)},
            "fuzzy": to_dict(config.fuzzy),
            "nominal": {**to_dict(config.nominal), **to_dict(config.nominal_extras)},
            "nominal_mismatch": mismatch_table(config),  # robot, nominal, factor of each
            "robot": to_dict(config.robot), "plant": to_dict(config.plant),
            "path": to_dict(config.path), "overrides": dict(config.overrides),
            "files": {k: str(v) for k, v in to_dict(config.files).items()}}


def write_run(out_dir: str | Path, setup: Setup, result: RunResult) -> Path:
    """summary.json, errors.csv (first and last iteration) and memory.npz in out_dir."""
    out = Path(out_dir)
    recs = result.iterations
    extra = {"stability": result.stability.as_dict() if result.stability else None,
             "seconds_per_iteration": result.seconds_per_iteration,
             # what a learning supervisor did (noilc: rollback, raise_w, stop_learning)
             "learning_events": list(getattr(setup.controller, "events", []))}
    path = write_summary(out, result.controller, ENGINE_NAME, result.dt, len(result.t),
                         scenario_dict(setup.config), result.errors, extra)
    if recs:
        chosen = [recs[0]] if len(recs) == 1 else [recs[0], recs[-1]]
        write_errors(out, result.t, [error_rows(r.errors.iteration, r.e, r.de, r.e_true,
                                                r.e_cont, r.errors.dense_points)
                                     for r in chosen])
    setup.controller.memory.save(out / "memory.npz")
    return path


def format_row(it: IterationErrors) -> str:
    def columns(values: Sequence[float]) -> str:
        return " ".join(f"{v:9.3e}" for v in values)
    row = (f"{it.iteration:3d}  e_max " + columns(it.e_max_deg)
           + "  e_rms " + columns(it.e_rms_deg))
    if it.e_cont_max_deg is not None:
        row += "  continuous e_max " + columns(it.e_cont_max_deg)
    return row


def format_table(errors: Sequence[IterationErrors]) -> str:
    """E_rms and E_max per joint at the samples (measured) and, where recorded, the
    continuous E_max of the true motion, one row per iteration [deg]."""
    cont = bool(errors) and all(it.e_cont_max_deg is not None for it in errors)
    names = [f"e_rms_{j}" for j in range(1, 5)] + [f"e_max_{j}" for j in range(1, 5)] + (
        [f"cont_max_{j}" for j in range(1, 5)] if cont else [])
    head = "  k  " + "".join(f"{n + ' [deg]':>18}" for n in names)
    rows = [f"{it.iteration:3d}  " + "".join(
        f"{v:18.4e}" for v in (*it.e_rms_deg, *it.e_max_deg,
                               *(it.e_cont_max_deg or () if cont else ()))) for it in errors]
    note = ("e_rms, e_max: measured samples; cont_max: worst |e| of the true motion between "
            f"samples ({errors[0].dense_points} points per interval)" if cont else
            "e_rms, e_max: measured samples")
    return "\n".join([head] + rows + [note])


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m scara_control.engine", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--controller", choices=None, default=None,
                    help=f"control law ({', '.join(controller_names())}); default from "
                    "params/controller.yaml")
    ap.add_argument("--iterations", type=int, default=15)
    ap.add_argument("--out", type=Path, required=True, help="run folder to write")
    ap.add_argument("--params-dir", type=Path, default=None,
                    help="folder with controller/scenario/plant/robot/trajectory.yaml")
    ap.add_argument("--set", action="append", default=[], metavar="NAME=YAML",
                    help="override a parameter, e.g. --set disturbance.periodic.enabled=true")
    args = ap.parse_args(argv)
    try:
        overrides = parse_sets(args.set)
        if args.controller is not None:
            overrides["controller.name"] = args.controller
        config = load_experiment(None, args.iterations, overrides, args.params_dir)
        setup = build_setup(config)
        print(mismatch_line(config), flush=True)
        result = run(setup, progress=lambda it: print(format_row(it), flush=True))
    except (ValueError, LawPluginError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    path = write_run(args.out, setup, result)
    st = result.stability
    if st is not None:
        print(f"stability: {st.outcome.value}, spectral radius {st.radius_nominal:.3f} "
              f"(worst gain corner {st.radius_worst:.3f})")
    print(format_table(result.errors))
    for ev in getattr(setup.controller, "events", []):  # noilc's supervisor
        print(f"iteration {ev['iteration']}: {ev['action']} ({ev['reason']})")
    print(f"{result.seconds_per_iteration * 1e3:.1f} ms per iteration; wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())


def stability_report(experiment: Any, plant: Any = None, reference: Any = None,
                     dense_q_d: Any = None) -> tuple[Any, Any, str]:
    """(the batch engine's Setup, its StabilityReport, the warning of a marginal loop or
    ''), raising UnstableLoopError per controller.stability.action, as the engine does."""
    setup = build_setup(experiment, reference, plant, dense_q_d)
    with warnings.catch_warnings(record=True) as seen:
        warnings.simplefilter("always")
        report = check_stability(setup)
    return setup, report, "; ".join(str(w.message) for w in seen)
