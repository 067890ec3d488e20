"""Typed configuration of the control laws and of a batch experiment.

One place builds everything from the params files, so the batch engine and the ROS nodes
(controller, coordinator) get identical objects:
  params/controller.yaml  node 'controller': controller.*, fuzzy.*, nominal.*
  params/scenario.yaml    '/**': disturbance.*, sensor.*, seed
  params/plant.yaml, params/robot.yaml, params/trajectory.yaml (the other packages').
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any, Mapping

from scara_common.config import ParameterError, build, param
from scara_sim.disturbance import ScenarioConfig
from scara_sim.params import PARAMS_DIR, RobotParams

CONTROLLER_NAMES = ("fuzzy_adaptive_ilc", "d_ilc", "pd_ilc", "ocl_pd_ilc", "noilc",
                    "feedforward_pd")


class UnknownControllerError(ParameterError):
    """controller.name is not one of CONTROLLER_NAMES."""


def check_controller_name(name: str) -> str:
    if name not in CONTROLLER_NAMES:
        raise UnknownControllerError(
            f"unknown controller '{name}'; valid names: {', '.join(CONTROLLER_NAMES)}")
    return name


@dataclass(frozen=True)
class AdaptiveConfig:
    """Adaptive ILC of Eq. 9-10 (reading in src/scara_control/README.md)."""

    enabled: bool = param(True, "adaptive term zeta gamma_k (Eq. 9-10) on/off")
    alpha: list[float] = param([82.0] * 5, "learning gain diag(alpha), 5 entries (Eq. 27)",
                               "", 0.0)
    lam: float = param(340.0, "Lambda of the generalised error y = de + Lambda e (Eq. 27)",
                       "1/s", 0.0)
    regressor: str = param("full", "Phi: 'bias' = Y(q, dq, 0) (Property 3) or 'full' = "
                           "Y(q, dq, ddq_d)", "", choices=("bias", "full"))
    regressor_at: str = param("reference", "evaluate Phi at the 'reference' (q_d, dq_d) or "
                              "the 'measured' state (slow)", "",
                              choices=("reference", "measured"))
    normalize: bool = param(True, "scale Phi's columns to unit peak norm along the path, "
                            "then Phi so that max lambda_max(Phi Phi^T) = 1")
    current_iteration: bool = param(
        False, "use gamma_k(t) = gamma_k-1(t) + alpha zeta^T y_k(t) in the same step (Eq. 9-10 "
        "literally); false: use gamma_k-1 and update at the iteration end")


@dataclass(frozen=True)
class RobustConfig:
    enabled: bool = param(True, "robust term D sat(y) (Eq. 9) on/off")
    d: list[float] = param([2.0] * 4, "D per joint", "N m", 0.0)
    sat_width: float = param(1.0, "boundary layer of sat(y) = clip(y / width, -1, 1)", "rad/s",
                             1e-9)


@dataclass(frozen=True)
class IlcConfig:
    """Baseline ILC laws (d_ilc, pd_ilc, ocl_pd_ilc)."""

    shift: int = param(1, "learn u_k+1(n) from errors at sample n + shift (causal ZOH)", "",
                       0, 1)
    d_gamma_d: list[float] = param([96.2] * 4, "D-type learning gain on de", "N m s/rad", 0.0)
    pd_gamma_p: list[float] = param([6100.0] * 4, "PD-type learning gain on e", "N m/rad", 0.0)
    pd_gamma_d: list[float] = param([30.5] * 4, "PD-type learning gain on de", "N m s/rad",
                                    0.0)
    ocl_alpha: float = param(0.2, "alpha of Eq. 7b: feedback (1 - alpha) Kp", "", 0.0, 1.0)
    ocl_beta: float = param(0.2, "beta of Eq. 7b: feedback (1 - beta) Kd", "", 0.0, 1.0)
    ocl_gain: float = param(0.034, "scale c of Eq. 7a's learning gains: tau_fore = c (Kp e_k + "
                            "Kd de_k)", "", 0.0)
    backbone: bool = param(True, "fuzzy adaptive ILC also learns u_k+1 = u_k + c (Kp e_k + "
                           "Kd de_k) (Eq. 6-7a) with the fuzzy-tuned Kp, Kd of Eq. 8")
    q_cutoff: float = param(26.6, "zero-phase Butterworth Q filter on the learned torques "
                            "(order 2, forward-backward); 0 = off", "Hz", 0.0)
    backbone_gain: float = param(0.2541, "scale c of the backbone's learning gains", "", 0.0)


@dataclass(frozen=True)
class NoilcConfig:
    """Norm-optimal ILC (`noilc`): u_k+1 = u_k + L e_k, L = (G^T W G + w I)^-1 G^T W on the
    nominal model's lifted closed loop (src/scara_control/README.md, 'Norm-optimal ILC')."""

    weights: list[float] = param([1.0] * 4, "W: weight of each joint's position error", "",
                                 0.0)
    w_rel: float = param(1.0e-4, "input weight w = w_rel * ||W^1/2 G||_2^2 (the rule for w)",
                         "", 1e-12, 1e6)
    subsamples: int = param(
        1, "m: the cost weights the nominal model's positions at t_n + j dt / m, j = 1..m "
        "(1 = the sampled-only law)", "", 1, 32)
    sample_weight: float = param(
        4.0, "weight of the sample rows (j = m) relative to the between-sample rows", "",
        1e-6, 1e6)
    supervisor: bool = param(True, "watch the run: roll back, raise w, stop learning")
    rise_factor: float = param(
        1.1, "supervisor: an iteration whose error score exceeds rise_factor x the best so "
        "far rolls the memory back to the best iteration's", "", 1.0, 100.0)
    w_raise: float = param(10.0, "supervisor: factor on w_rel at each rollback", "", 1.0,
                           1e6)
    max_raises: int = param(3, "supervisor: raises of w before learning stops", "", 0, 20)
    averaging: bool = param(
        True, "once the error score stops falling, learn with gain 1 / (j + 1) at the j-th "
        "iteration since: u becomes the iteration-domain mean of the one-shot updates, which "
        "averages out measurement noise")
    stall_ratio: float = param(
        0.99, "averaging starts at the first iteration whose error score exceeds "
        "stall_ratio x the previous iteration's", "", 0.0, 10.0)
    min_gain: float = param(0.05, "averaging: the learning gain's floor", "", 0.0, 1.0)


@dataclass(frozen=True)
class StabilityConfig:
    action: str = param("error", "unstable discrete PD loop: 'error', 'warn' or 'ignore'", "",
                        choices=("error", "warn", "ignore"))
    delay: int = param(0, "extra samples of loop delay assumed by the check", "", 0, 5)
    stride: int = param(10, "check every stride-th sample of the path", "", 1)
    divergence_limit: float = param(0.2, "stop a run when any |e| exceeds this", "rad", 0.0)


@dataclass(frozen=True)
class ControllerConfig:
    """params/controller.yaml, 'controller.*'."""

    name: str = param("fuzzy_adaptive_ilc", "control law", "", choices=CONTROLLER_NAMES)
    kp0: list[float] = param([2.4e4] * 4, "Kp0 (Eq. 26)", "N m/rad", 0.0)
    kd0: list[float] = param([120.0] * 4, "Kd0 (Eq. 26)", "N m s/rad", 0.0)
    feedforward: bool = param(True, "model torque feedforward of Figure 8 on/off")
    feedforward_sampling: str = param(
        "average", "torque feedforward held over [t_n, t_n+1]: the 'start' sample or the "
        "'average' of its two ends (trapezoid)", "", choices=("start", "average"))
    fuzzy_enabled: bool = param(True, "fuzzy gain tuning Kp = Kp0 + dKp (Eq. 8) on/off")
    adaptive: AdaptiveConfig = field(default_factory=AdaptiveConfig)
    robust: RobustConfig = field(default_factory=RobustConfig)
    ilc: IlcConfig = field(default_factory=IlcConfig)
    noilc: NoilcConfig = field(default_factory=NoilcConfig)
    stability: StabilityConfig = field(default_factory=StabilityConfig)

    def __post_init__(self) -> None:
        for name, v, n in (("kp0", self.kp0, 4), ("kd0", self.kd0, 4),
                           ("adaptive.alpha", self.adaptive.alpha, 5),
                           ("robust.d", self.robust.d, 4),
                           ("ilc.d_gamma_d", self.ilc.d_gamma_d, 4),
                           ("ilc.pd_gamma_p", self.ilc.pd_gamma_p, 4),
                           ("ilc.pd_gamma_d", self.ilc.pd_gamma_d, 4),
                           ("noilc.weights", self.noilc.weights, 4)):
            if len(v) != n:
                raise ParameterError(f"parameter 'controller.{name}' needs {n} entries, "
                                     f"got {len(v)}")


def build_controller_config(flat: Mapping[str, Any]) -> ControllerConfig:
    """ControllerConfig from flat params; an unknown name lists the valid ones."""
    if "controller.name" in flat:
        check_controller_name(str(flat["controller.name"]))
    return build(ControllerConfig, flat, "controller.")


@dataclass(frozen=True)
class NominalExtras:
    """'nominal.*' beyond RobotParams: what the model-based law (`noilc`) adds to Eq. 2-3."""

    ee_inertia: float = param(8.0e-6, "the controller's end-effector inertia about z (Eq. 3a "
                              "leaves it out; used by noilc only)", "kg m^2", 0.0, 1.0)


NOMINAL_EXTRA_NAMES = tuple(f"nominal.{n}" for n in ("ee_inertia",))


def build_nominal(flat: Mapping[str, Any]) -> tuple[RobotParams, NominalExtras]:
    """The controller's nominal model parameters from flat 'nominal.*' params."""
    base = {k: v for k, v in flat.items() if k not in NOMINAL_EXTRA_NAMES}
    extra = {k: v for k, v in flat.items() if k in NOMINAL_EXTRA_NAMES}
    return (build(RobotParams, base, "nominal.", require_all=True),
            build(NominalExtras, extra, "nominal."))


@dataclass(frozen=True)
class ParamFiles:
    """The params files of one experiment (defaults: the repository's params/)."""

    controller: Path = PARAMS_DIR / "controller.yaml"
    scenario: Path = PARAMS_DIR / "scenario.yaml"
    plant: Path = PARAMS_DIR / "plant.yaml"
    robot: Path = PARAMS_DIR / "robot.yaml"
    trajectory: Path = PARAMS_DIR / "trajectory.yaml"


@dataclass(frozen=True)
class CoordinatorConfig:
    """The iteration coordinator's parameters (params/coordinator.yaml)."""

    iterations: int = param(15, "iterations to run", "", 1, 100_000)
    out_dir: str = param("", "run folder ('' = runs/ros_<time>_<pid> in the working "
                         "directory)")
    params_dir: str = param("", "folder of the experiment's params files (for summary.json's "
                            "scenario block; '' = the installed defaults)")
    startup_timeout: float = param(60.0, "wait for the other nodes at start", "s", 0.1,
                                   3600.0)
    service_timeout: float = param(10.0, "wait for one service answer", "s", 0.1, 3600.0)
    run_timeout: float = param(10.0, "wait for the next sample of a run before giving up",
                               "s", 0.1, 3600.0)
    record: bool = param(True, "write one bag per iteration")
    mode: str = param("lockstep", "the plant's mode, for the report",
                      choices=("lockstep", "realtime"))
    session: str = param("", "prefix of the run ids '<session>-<k>' ('' = 8 random hex "
                         "digits; fix it to compare two cells' bags byte for byte)")
    serve: bool = param(False, "take experiments as goals of ~/run_experiment "
                        "(scara_interfaces/action/RunExperiment) until stopped, instead of "
                        "running `iterations` once and exiting")


@dataclass(frozen=True)
class ExperimentConfig:
    """Everything a run needs except the plant model itself (built by the engine)."""

    controller: ControllerConfig
    fuzzy: Any  # scara_control.fuzzy.FuzzyConfig
    nominal: RobotParams  # the controller's (mismatched) robot model
    scenario: ScenarioConfig
    iterations: int = 15
    files: ParamFiles = field(default_factory=ParamFiles)
    robot: RobotParams = field(default_factory=RobotParams)  # the true robot (plant)
    plant: Any = None  # scara_sim.plant.PlantConfig
    path: Any = None  # scara_traj.path.PathConfig
    overrides: Mapping[str, Any] = field(default_factory=dict)
    nominal_extras: NominalExtras = field(default_factory=NominalExtras)


def check_reset_state(reset: Any) -> None:
    """ParameterError unless every entry of `reset_state` is NaN (the path's start): the
    batch engine starts every iteration at q_d(0), dq_d(0) (Assumption 1), so a run with
    another start state would differ from it silently."""
    values = [float(v) for v in reset]
    if not all(math.isnan(v) for v in values):
        raise ParameterError(
            f"parameter 'reset_state' = {values!r}: an experiment starts every iteration at "
            "the path's start (q_d(0), dq_d(0), as the batch engine does); leave reset_state "
            "unset (all .nan) for run_experiment.sh (start_cell.sh takes it)")


def _only(flat: Mapping[str, Any], heads: set[str], where: str) -> dict[str, Any]:
    """The names of `flat` under `heads`; ParameterError naming any other."""
    other = sorted(k for k in flat if k.split(".")[0] not in heads)
    if other:
        raise ParameterError(f"unknown parameter '{other[0]}' for {where}")
    return dict(flat)


def load_experiment(files: ParamFiles | None = None, iterations: int = 15,
                    overrides: Mapping[str, Any] | None = None,
                    params_dir: str | Path | None = None) -> ExperimentConfig:
    """Build the experiment from a params folder (default: the installed params) plus
    `overrides`, flat names of any node's parameters ('controller.name', 'friction.viscous',
    'path.duration', 'seed', ...), layered as the ROS nodes get them (scara_control.overrides).
    """
    from scara_control.fuzzy import FuzzyConfig  # the fuzzy engineer's module
    from scara_control.overrides import node_params, read_overrides
    from scara_sim.plant import PlantConfig
    from scara_traj.path import PathConfig

    if iterations < 1:
        raise ParameterError(f"iterations must be at least 1, got {iterations}")
    folder = Path(params_dir) if params_dir is not None else (
        files.controller.parent if files is not None else PARAMS_DIR)
    files = ParamFiles(*(folder / f"{n}.yaml" for n in
                         ("controller", "scenario", "plant", "robot", "trajectory")))
    overrides = dict(overrides or {})
    ctrl = node_params(folder, "controller", overrides)
    if "controller.name" in ctrl:
        check_controller_name(str(ctrl["controller.name"]))
    plant = node_params(folder, "plant", overrides)
    traj = node_params(folder, "trajectory", overrides)
    _only(ctrl, {"controller", "fuzzy", "nominal", "memory"}, "the controller")
    controller = build_controller_config(ctrl)
    fuzzy = build(FuzzyConfig, ctrl, "fuzzy.")
    nominal, extras = build_nominal(ctrl)
    scen_heads = {f.name for f in fields(ScenarioConfig)}
    plant_heads = {f.name for f in fields(PlantConfig)}
    extra = {"mode", "idle_rate", "reset_state"}
    _only(plant, scen_heads | plant_heads | {"robot"} | extra, "the plant")
    # what the plant node takes but the batch engine cannot reproduce: refused, never
    # ignored (the engine runs lockstep from the path's start)
    if plant.get("mode", "lockstep") != "lockstep":
        raise ParameterError(f"parameter 'mode' = {plant['mode']!r}: the batch engine runs "
                             "lockstep only")
    if "reset_state" in plant:
        check_reset_state(plant["reset_state"])
    scenario = build(ScenarioConfig, {k: v for k, v in plant.items()
                                      if k.split(".")[0] in scen_heads}, "")
    plant_cfg = build(PlantConfig, {k: v for k, v in plant.items()
                                    if k.split(".")[0] in plant_heads}, "", require_all=True)
    robot = build(RobotParams, plant, "robot.", require_all=True)
    _only(traj, {"robot", "path"}, "the trajectory")
    path = build(PathConfig, traj, "path.")
    return ExperimentConfig(controller, fuzzy, nominal, scenario, iterations, files, robot,
                            plant_cfg, path, {**read_overrides(folder), **overrides}, extras)
