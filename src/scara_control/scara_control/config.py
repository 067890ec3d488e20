"""Typed configuration of the control laws and of a batch experiment.

One place builds everything from the params files, so the batch engine and the ROS nodes
(controller, coordinator) get identical objects:
  params/controller.yaml  node 'controller': controller.* (shared), each law's own section
                          (<law>.*, fuzzy.*; scara_control.laws), nominal.* (the model:
                          robot.* of robot.yaml x nominal.mismatch.*)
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
from scara_control.nominal import NominalExtras, NominalMismatch, build_nominal
from scara_sim.params import PARAMS_DIR, RobotParams

class UnknownControllerError(ParameterError):
    """controller.name is not an installed law (scara_control.laws)."""


def controller_names() -> tuple[str, ...]:
    """The installed laws' names (entry points of group scara.laws)."""
    from scara_control.laws import law_names
    return law_names()


def check_controller_name(name: str) -> str:
    """`name` if a law of that name is installed; UnknownControllerError (listing the
    installed names) otherwise."""
    from scara_control.laws import check_law_name
    from scara_control.law_api import UnknownLawError
    try:
        return check_law_name(name)
    except UnknownLawError as exc:
        raise UnknownControllerError(str(exc)) from None


@dataclass(frozen=True)
class StabilityConfig:
    action: str = param("error", "unstable discrete PD loop: 'error', 'warn' or 'ignore'", "",
                        choices=("error", "warn", "ignore"))
    delay: int = param(0, "extra samples of loop delay assumed by the check", "", 0, 5)
    stride: int = param(10, "check every stride-th sample of the path", "", 1)
    divergence_limit: float = param(0.2, "stop a run when any |e| exceeds this", "rad", 0.0)


@dataclass(frozen=True)
class ControllerConfig:
    """params/controller.yaml, 'controller.*': what every law shares (each law's own
    parameters are under its namespace, scara_control.laws)."""

    name: str = param("fuzzy_adaptive_ilc", "control law (an installed law's name)")
    kp0: list[float] = param([2.4e4] * 4, "Kp0 (Eq. 26)", "N m/rad", 0.0)
    kd0: list[float] = param([120.0] * 4, "Kd0 (Eq. 26)", "N m s/rad", 0.0)
    feedforward: bool = param(True, "model torque feedforward of Figure 8 on/off")
    feedforward_sampling: str = param(
        "average", "torque feedforward held over [t_n, t_n+1]: the 'start' sample or the "
        "'average' of its two ends (trapezoid)", "", choices=("start", "average"))
    stability: StabilityConfig = field(default_factory=StabilityConfig)

    def __post_init__(self) -> None:
        for name, v, n in (("kp0", self.kp0, 4), ("kd0", self.kd0, 4)):
            if len(v) != n:
                raise ParameterError(f"parameter 'controller.{name}' needs {n} entries, "
                                     f"got {len(v)}")


def build_controller_config(flat: Mapping[str, Any]) -> ControllerConfig:
    """ControllerConfig from flat params; an unknown name lists the installed ones."""
    if "controller.name" in flat:
        check_controller_name(str(flat["controller.name"]))
    return build(ControllerConfig, {k: v for k, v in flat.items()
                                    if k.startswith("controller.")}, "controller.")


def build_law_configs(flat: Mapping[str, Any], name: str) -> tuple[Any, dict[str, Any]]:
    """(law `name`'s own config, {section: config} of every installed law's sections)
    from flat params; every section present is checked, the missing take the defaults."""
    from scara_control.laws import get_law, law_sections

    get_law(name)  # a broken plug-in fails here, with its name and distribution
    sections = {prefix: build(cls, flat, prefix + ".")
                for prefix, cls in law_sections().items()}
    return sections[get_law(name).namespace], sections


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
    external_controller: bool = param(
        False, "no project controller node: a node of the user's answers the plant "
        "(docs/protocol.md; the launcher's --controller external)")
    session: str = param("", "prefix of the run ids '<session>-<k>' ('' = 8 random hex "
                         "digits; fix it to compare two cells' bags byte for byte)")
    serve: bool = param(False, "take experiments as goals of ~/run_experiment "
                        "(scara_interfaces/action/RunExperiment) until stopped, instead of "
                        "running `iterations` once and exiting")


@dataclass(frozen=True)
class ExperimentConfig:
    """Everything a run needs except the plant model itself (built by the engine)."""

    controller: ControllerConfig
    fuzzy: Any  # scara_control.fuzzy.FuzzyConfig ('fuzzy.*', the fuzzy law's scheduler)
    nominal: RobotParams  # the controller's robot model: robot x mismatch
    scenario: ScenarioConfig
    iterations: int = 15
    files: ParamFiles = field(default_factory=ParamFiles)
    robot: RobotParams = field(default_factory=RobotParams)  # the true robot (plant)
    plant: Any = None  # scara_sim.plant.PlantConfig
    path: Any = None  # scara_traj.path.PathConfig
    overrides: Mapping[str, Any] = field(default_factory=dict)
    nominal_extras: NominalExtras = field(default_factory=NominalExtras)
    mismatch: NominalMismatch = field(default_factory=NominalMismatch)
    law: Any = None  # the chosen law's own config (its namespace; None: the defaults)
    sections: Mapping[str, Any] = field(default_factory=dict)  # every law section, built

    @property
    def law_config(self) -> Any:
        """The chosen law's config (its defaults when built by hand without one)."""
        if self.law is not None:
            return self.law
        from scara_control.laws import get_law
        return get_law(self.controller.name).config()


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
    from scara_control.overrides import node_heads, node_params, read_overrides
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
    _only(ctrl, node_heads()["controller"], "the controller")
    controller = build_controller_config(ctrl)
    law, sections = build_law_configs(ctrl, controller.name)
    fuzzy = sections.get("fuzzy") or build(FuzzyConfig, ctrl, "fuzzy.")
    nominal, mismatch, extras = build_nominal(ctrl)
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
                            plant_cfg, path, {**read_overrides(folder), **overrides}, extras,
                            mismatch, law, sections)
