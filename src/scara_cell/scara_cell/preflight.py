"""The launcher's up-front check: everything a node would refuse, refused before any starts.

`check_params(params, iterations, mode)` runs, on the run's params folder and the values
the launcher passes with `-p`:
  - each node's own `declare(p)` (plant, trajectory, controller, coordinator, viewer) on
    `FlatParameters`: the values the node would get, read as rcl reads its files, with
    rclpy's type rules and the descriptors' ranges, unknown names refused;
  - the robot model's construction (`make_plant`, `Kinematics`), the path's singularity
    check (`make_reference`), the controller's construction;
  - the batch engine's loader, setup and stability check (`engine.check_stability`: the
    same StabilityReport goes into the ROS summary), and one plant step from the path's
    start with the controller's first command (a model that gives NaN at sample 0);
  - for an experiment, what the batch engine cannot reproduce (a `reset_state`).
A failure is a ParameterError of one line naming the parameter, or, for a model or path
that cannot be built, the run's overrides that feed it.
"""

from __future__ import annotations

import math
import warnings
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from scara_common.config import ParameterError
from scara_control.config import check_reset_state


def _suspects(overrides: Mapping[str, Any], heads: tuple[str, ...]) -> str:
    """'; overrides: robot.a_x = 0' for the run's overrides under `heads`."""
    names = [f"{k} = {v!r}" for k, v in overrides.items() if k.split(".")[0] in heads]
    return f" (this run's overrides: {', '.join(names)})" if names else ""


def check_params(params: Path, iterations: int, mode: str = "lockstep",
                 experiment: bool = True) -> Any:
    """Every check a node or the engine would make of the run's params; returns the
    StabilityReport and a marginal loop's warning ('' if none); ParameterError /
    ValueError with one line for a refused value."""
    from scara_common.flat_params import FlatParameters
    from scara_cell import controller_node, coordinator_params
    from scara_cell.bag_markers import bag_markers
    from scara_control.config import load_experiment
    from scara_control.engine import stability_report
    from scara_control.overrides import node_params, read_overrides
    from scara_sim import plant_node, viewer_node
    from scara_sim.kinematics import Kinematics
    from scara_sim.plant import make_plant
    from scara_traj import trajectory_node
    from scara_traj.path import make_reference

    launcher = {"plant": {"mode": mode},
                "coordinator": {"iterations": iterations, "out_dir": "", "mode": mode,
                                "params_dir": str(params)}}

    def given(node: str) -> FlatParameters:
        return FlatParameters(node, {**node_params(params, node), **launcher.get(node, {})})

    overrides = read_overrides(params)
    robot, plant_cfg, _, _, _, reset = plant_node.declare(given("plant"))
    if experiment:
        check_reset_state(reset)
    traj_robot, path = trajectory_node.declare(given("trajectory"))
    controller_node.declare(given("controller"))
    coordinator_params.declare(given("coordinator"))
    viewer_node.declare(given("viewer"))
    with np.errstate(all="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        try:
            plant = make_plant(plant_cfg, robot)
            bag_markers(params)
            # PathError: the path's workspace and singularity checks
            reference = make_reference(path, Kinematics(traj_robot))
        except np.linalg.LinAlgError as exc:
            raise ParameterError(f"the robot model (or the path on it) cannot be built "
                                 f"({exc})" + _suspects(overrides, ("robot", "model", "path"))
                                 ) from None
        exp = load_experiment(iterations=iterations, params_dir=params)
        try:
            setup, report, warning = stability_report(exp, plant, reference)
        except np.linalg.LinAlgError as exc:
            raise ParameterError(f"the controller's nominal model cannot be built ({exc})"
                                 + _suspects(overrides, ("nominal",))) from None
        ctrl = setup.controller
        ctrl.reset_iteration()
        x0 = np.concatenate([reference.q[0], reference.dq[0]])
        try:
            x1 = plant.step(plant.new_data(), x0, ctrl.command(0, x0[:4], x0[4:]),
                            reference.dt)
            why = "" if np.all(np.isfinite(x1)) else "not finite"
        except ValueError as exc:
            why = str(exc)
    if why:
        raise ParameterError(f"the plant's first step from the path's start failed ({why})"
                             + _suspects(overrides, ("friction", "model", "robot",
                                                     "integrator", "limits", "engine",
                                                     "mujoco")))
    return report, warning
