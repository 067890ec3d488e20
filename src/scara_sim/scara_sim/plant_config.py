"""The plant's configuration (`plant` node parameters besides `robot.*`): model, friction,
torque limits, integrator, engine and MuJoCo settings, and their loader from
params/plant.yaml. Plain dataclasses; plant.py and mujoco_plant.py build on them.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from scara_common.config import (ParameterError, build, check_fields, field_names, load_ros_params,
                              param)
from scara_sim.dynamics import ModelConfig
from scara_sim.params import PARAMS_DIR


@dataclass(frozen=True)
class FrictionConfig:
    """Joint friction of the plant (`plant.friction.*`)."""

    viscous: float = param(0.0, "viscous friction coefficient per joint", "N m s/rad", 0.0)
    coulomb: float = param(0.0, "Coulomb friction torque per joint", "N m", 0.0)
    smoothing_velocity: float = param(
        0.01, "velocity scale of the tanh smoothing of the Coulomb term", "rad/s", 1e-9)

    def __post_init__(self) -> None:
        check_fields(self, "friction.")


@dataclass(frozen=True)
class LimitsConfig:
    """Actuator limits (`plant.limits.*`)."""

    torque: float = param(0.0, "symmetric motor torque limit |tau_i|; 0 disables clipping",
                          "N m", 0.0)

    def __post_init__(self) -> None:
        check_fields(self, "limits.")


METHODS = ("tree", "reduced")
SCHEMES = ("adaptive", "rk4")


@dataclass(frozen=True)
class IntegratorConfig:
    """Integration over each hold interval (`plant.integrator.*`; integrator.py)."""

    scheme: str = param(
        "adaptive", "'adaptive': Cash-Karp 5(4) with error control inside each hold "
        "interval (the interval end hit exactly); 'rk4': classical RK4 in `substeps` fixed "
        "sub-steps", "", choices=SCHEMES)
    substeps: int = param(1, "rk4: sub-steps per plant step (the step is dt / substeps); "
                          "adaptive: the largest step is dt / substeps", "", 1, 1000)
    tolerance: float = param(
        3.0e-11, "adaptive: local error per step allowed on each actuated theta", "rad",
        1.0e-15, 1.0)
    velocity_tolerance: float = param(
        3.0e-10, "adaptive: local error per step allowed on each actuated dtheta", "rad/s",
        1.0e-14, 10.0)
    method: str = param(
        "tree", "'tree': the Pinocchio tree state with constraintDynamics (fast); "
        "'reduced': (theta, dtheta) with model.forward", "", choices=METHODS)
    stabilization: float = param(
        20.0, "Baumgarte rate of the tree method's constraint drift correction "
        "(Kp = w^2, Kd = 2 w)", "rad/s", 0.0, 1.0e3)
    implementation: str = param(
        "auto", "tree method's step: 'compiled' (the scara_step C++ extension), 'fast' "
        "(Python, scalar friction and checks), 'reference' (the numpy step 'fast' is tested "
        "against) or 'auto' (compiled if the extension imports, else fast, with one log "
        "line); all give the same state to 1e-12", "",
        choices=("auto", "compiled", "fast", "reference"))

    def __post_init__(self) -> None:
        check_fields(self, "integrator.")


# 'RK4', 'implicitfast', 'Euler': mj_step with MuJoCo's integrator (mjINT_RK4, ...) and
# MuJoCo's own friction (joint damping, frictionloss); the project's RK4 on mj_forward with
# the project's tanh friction per stage only under its own name (mujoco_plant docstring)
PROJECT_RK4 = "project_rk4_on_mj_forward"
MJ_INTEGRATORS = ("RK4", "implicitfast", "Euler", PROJECT_RK4)


@dataclass(frozen=True)
class MujocoConfig:
    """Settings of the MuJoCo engine (`plant.mujoco.*`; used with `engine: mujoco`)."""

    integrator: str = param(
        "RK4", "'RK4', 'implicitfast', 'Euler': mj_step with that MuJoCo integrator, "
        "friction as MuJoCo joint damping + frictionloss; 'project_rk4_on_mj_forward': "
        "the project's RK4 on mj_forward's qacc with its tanh friction per stage (not "
        "MuJoCo stepping)", "", choices=MJ_INTEGRATORS)
    timeconst: float = param(
        0.002, "solref time constant of the loop-closure and screw equalities (MuJoCo "
        "raises it to 2 timesteps)", "s", 1e-6, 1.0)
    dampratio: float = param(1.0, "solref damping ratio of the equalities", "", 0.0, 10.0)
    impedance: float = param(
        0.9999, "solimp dmin of the equalities (1: hard constraint)", "", 0.0001, 0.9999)
    impedance_max: float = param(
        0.9999, "solimp dmax of the equalities (MuJoCo's default 0.95)", "", 0.0001, 0.9999)
    friction_timeconst: float = param(
        0.002, "solreffriction time constant of the frictionloss rows (dry friction; "
        "MuJoCo raises it to 2 timesteps)", "s", 1e-6, 1.0)
    friction_impedance: float = param(
        0.9999, "solimpfriction dmin = dmax of the frictionloss rows (1: ideal stick)", "",
        0.0001, 0.9999)
    solver_iterations: int = param(50, "Newton solver iterations (mjOption.iterations)",
                                   "", 1, 1000)
    solver_tolerance: float = param(1e-12, "Newton solver tolerance (mjOption.tolerance)",
                                    "", 0.0, 1e-2)
    screw: str = param(
        "armature", "'armature': end-effector inertia as armature I/(h/2pi)^2 on the upper "
        "platform's slide (exact, 16 DoF); 'equality': end-effector hinge tied to the slide "
        "by a soft joint equality (polycoef, 17 DoF)", "", choices=("armature", "equality"))

    def __post_init__(self) -> None:
        check_fields(self, "mujoco.")


ENGINES = ("pinocchio", "mujoco")


@dataclass(frozen=True)
class PlantConfig:
    """Everything under the `plant` node's parameters besides `robot.*`."""

    model: ModelConfig = field(default_factory=ModelConfig)
    friction: FrictionConfig = field(default_factory=FrictionConfig)
    limits: LimitsConfig = field(default_factory=LimitsConfig)
    integrator: IntegratorConfig = field(default_factory=IntegratorConfig)
    engine: str = param("pinocchio", "physics engine of the plant: 'pinocchio' (the "
                        "project's closed-chain model) or 'mujoco' (a generated MJCF, "
                        "scara_sim.mujoco_plant)", "", choices=ENGINES)
    mujoco: MujocoConfig = field(default_factory=MujocoConfig)

    def __post_init__(self) -> None:
        check_fields(self)


def load_plant_config(path: str | Path | None = None, node_name: str = "plant",
                      require_all: bool = True) -> PlantConfig:
    """PlantConfig from `params/plant.yaml` (or `path`).

    Names under model./friction./limits./integrator. that PlantConfig lacks are errors, and
    with `require_all` (default) so is any missing field; the message names the parameter.
    """
    path = PARAMS_DIR / "plant.yaml" if path is None else Path(path)
    flat = load_ros_params(path, node_name)
    known = set(field_names(PlantConfig))
    sections = {n.split(".")[0] for n in known}
    sub = {k: v for k, v in flat.items() if k.split(".")[0] in sections}
    unknown = sorted(set(sub) - known)
    if unknown:
        raise ParameterError(f"unknown parameter '{unknown[0]}'")
    return build(PlantConfig, sub, "", require_all=require_all)

