"""The simulated robot: a dynamics model, joint friction, torque limits and the 1 ms step
(integrator.py: Cash-Karp 5(4) with error control, or RK4). The configuration is in
plant_config.py, the friction law in friction.py, the tree method's step in tree_step.py
(names re-exported here).

State and input (python-control style, `dynamics(t, x, u, params)`):

    states  x = [theta_1..4 [rad], dtheta_1..4 [rad/s]]
    inputs  u = [tau_1..4 [N m]]  motor torque commands (clipped to +-limits.torque)
    output  xdot = [dtheta, ddtheta [rad/s^2]]

    ddtheta = forward(theta, dtheta, sat(u) - tau_f(dtheta)),
    tau_f = viscous dtheta + coulomb tanh(dtheta / smoothing_velocity)

Model and data, as in Pinocchio (model, data) or Drake (system, context): a `Plant` is the
model, never changed by stepping; what carries from one step to the next (the tree state
and the work counters) is in a `PlantData` the caller holds:

    data = plant.new_data()
    x = plant.step(data, x, tau, dt)
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Mapping

import math

import numpy as np

from scara_sim.dynamics import ClosedChainDynamics
from scara_sim.friction import friction_torque, saturate
from scara_sim.integrator import IntegratorWork, friction_band, hold_interval, hermite
from scara_sim.model_api import Array, DynamicsModel, StateError, check_vector
from scara_sim.params import RobotParams
from scara_sim.plant_config import (ENGINES, METHODS, MJ_INTEGRATORS, PROJECT_RK4, SCHEMES,
                                    FrictionConfig, IntegratorConfig, LimitsConfig,
                                    MujocoConfig, PlantConfig, load_plant_config)
from scara_sim.stepper import ConstraintStepper
from scara_sim.tree_step import TreeStep, compiled_extension

if TYPE_CHECKING:
    from scara_sim.mujoco_plant import MujocoPlant

__all__ = ["ENGINES", "METHODS", "MJ_INTEGRATORS", "PROJECT_RK4", "SCHEMES", "FreeMotion",
           "FrictionConfig", "IntegratorConfig", "LimitsConfig", "MujocoConfig", "Plant",
           "PlantConfig", "PlantData", "compiled_extension", "dynamics", "free_motion",
           "friction_torque", "load_plant_config", "make_plant", "saturate"]


@dataclass
class PlantData:
    """What a Plant carries between steps, held by the caller (`Plant.new_data()`).

    x, q, v: the x last returned and the Pinocchio tree state (q, v) it came from; a step
    from that x continues on (q, v), any other x is rebuilt (tree method only). work: the
    integrator's counters over the steps taken with this data."""

    x: list[float] | None = None
    q: Array | None = None
    v: Array | None = None
    work: IntegratorWork = field(default_factory=IntegratorWork)

    def forget(self) -> None:
        """Drop the tree state: the next step rebuilds it from its x."""
        self.x = self.q = self.v = None

    def reset_work(self) -> None:
        """Zero the work counters."""
        self.work = IntegratorWork()


def dynamics(t: float, x: Array, u: Array, params: Mapping[str, Any]) -> Array:
    """xdot = f(t, x, u) with params {'model': DynamicsModel, 'config': PlantConfig}."""
    model: DynamicsModel = params["model"]
    config: PlantConfig = params["config"]
    theta, dtheta = x[:4], x[4:]
    tau = saturate(np.asarray(u, dtype=float), config.limits) - friction_torque(
        dtheta, config.friction)
    return np.concatenate([dtheta, model.forward(theta, dtheta, tau)])


class Plant:
    """`step(data, x, tau, dt)`: x(t + dt) under tau held (ZOH), by the scheme of
    `integrator.scheme` (integrator.py): Cash-Karp 5(4) with error control (default) or RK4
    in `integrator.substeps` sub-steps. `step_dense` also returns the state between.

    With a ClosedChainDynamics model and `integrator.method = 'tree'`, the integration runs
    on the Pinocchio tree's (q, v) with constraintDynamics (Baumgarte-stabilised; tree_step.py),
    kept in the caller's PlantData while the x passed in is the x last returned with it;
    otherwise on (theta, dtheta) with `model.forward`. Both integrate the same ODE (tests
    compare them). `data.work` counts intervals, steps and acceleration evaluations.
    The plant keeps no state of its own between calls (its buffers are scratch).
    """

    def __init__(self, model: DynamicsModel | None = None, config: PlantConfig | None = None,
                 params: RobotParams | None = None) -> None:
        self.config = PlantConfig() if config is None else config
        if not isinstance(self.config, PlantConfig):
            raise TypeError(f"config must be a PlantConfig, got {type(self.config).__name__}")
        if model is None:
            if params is None:
                raise TypeError("Plant needs a model or RobotParams")
            model = ClosedChainDynamics(params, self.config.model)
        if not isinstance(model, DynamicsModel):
            raise TypeError(f"model must implement DynamicsModel, got {type(model).__name__}")
        self.model = model
        self.params = {"model": model, "config": self.config}
        integ = self.config.integrator
        self.band = friction_band(self.config.friction)
        self.stepper: ConstraintStepper | None = None
        self.tree_step: TreeStep | None = None
        if integ.method == "tree" and isinstance(model, ClosedChainDynamics):
            self.stepper = ConstraintStepper(model.params, model.config, integ.stabilization)
            self.tree_step = TreeStep(self.stepper, self.config)
        # the tree step that runs: 'compiled', 'fast' or 'reference' (None: no tree step)
        self.implementation = None if self.tree_step is None else self.tree_step.implementation
        # the fast tree step (Python or compiled), or None: `step` takes its shortcut
        self._fast = (self.tree_step.run if self.implementation in ("fast", "compiled")
                      else None)

    def new_data(self) -> PlantData:
        """A fresh PlantData for this plant: no tree state yet, zero work."""
        return PlantData()

    def applied_torque(self, tau: Array) -> Array:
        """The motor torque that acts (after clipping)  [N m]."""
        return saturate(check_vector(tau, "tau"), self.config.limits)

    def xdot(self, x: Array, tau: Array) -> Array:
        """dynamics(0, x, tau, params)."""
        return dynamics(0.0, x, tau, self.params)

    def step(self, data: PlantData, x: Array, tau: Array, dt: float) -> Array:
        """x(t + dt) from x(t) under constant tau  [rad, rad/s]; updates `data`."""
        fast = self._fast
        if fast is not None and type(x) is np.ndarray and type(tau) is np.ndarray:
            tl = tau.tolist()
            if (data.x is not None and len(tl) == 4 and math.isfinite(sum(tl))
                    and data.x == x.tolist() and 0.0 < dt < math.inf):
                out, data.q, data.v, _ = fast(data.q, data.v, tl, dt, 0, data.work)
                data.x = out.tolist()
                return out
        return self._step(data, x, tau, dt, 0)[0]

    def step_dense(self, data: PlantData, x: Array, tau: Array, dt: float, m: int
                   ) -> tuple[Array, Array]:
        """(x(t + dt), X): X (m-1, 8) is [theta, dtheta] at t + j dt / m, j = 1..m-1, from
        the scheme's interpolant (quintic Hermite on each step). x(t + dt) and `data` are
        left as `step` leaves them, bit for bit; it costs one more evaluation."""
        if type(m) is not int or m < 1:  # noqa: E721 (bool is no count)
            raise StateError(f"m must be an int >= 1, got {m!r}")
        return self._step(data, x, tau, dt, m)  # type: ignore[return-value]

    def _step(self, data: PlantData, x: Array, tau: Array, dt: float, m: int
              ) -> tuple[Array, Array | None]:
        """step (m = 0) or step_dense (m >= 1) with the checks of the inputs."""
        x = np.asarray(x, dtype=float)
        if x.shape != (8,) or not np.isfinite(x).all():
            raise StateError(f"x must be a finite array of shape (8,), got {x!r}")
        tau = check_vector(tau, "tau")
        if not (dt > 0.0 and np.isfinite(dt)):
            raise StateError(f"dt must be positive and finite, got {dt!r}")
        if self.tree_step is not None:
            if data.x is not None and data.x == x.tolist():  # lists: cheaper than array_equal
                q, v = data.q, data.v
            else:
                q, v = self.tree_step.stepper.tree(x[:4], x[4:])
            out, data.q, data.v, dense = self.tree_step.run(q, v, tau.tolist(), dt, m,
                                                            data.work)
            data.x = out.tolist()
            return out, dense
        return self._step_reduced(data, x, tau, dt, m)

    def _step_reduced(self, data: PlantData, x: Array, tau: Array, dt: float, m: int
                      ) -> tuple[Array, Array | None]:
        """The generic path: (theta, dtheta) with model.forward (Plant.xdot)."""
        integ = self.config.integrator
        if integ.scheme == "adaptive":
            xdot = self.xdot

            def f(vv: Array, qq: Array) -> Array:
                return xdot(np.concatenate([qq, vv]), tau)[4:]

            q, v, dense = hold_interval(f, x[:4], x[4:], dt, m, slice(None), integ,
                                        self.band, data.work)
            return np.concatenate([q, v]), dense
        n = integ.substeps  # today's RK4 on x, kept operation for operation
        h = dt / n
        fx = self.xdot
        segs = []
        for j in range(n):
            k1 = fx(x, tau)
            k2 = fx(x + 0.5 * h * k1, tau)
            k3 = fx(x + 0.5 * h * k2, tau)
            k4 = fx(x + h * k3, tau)
            xn = x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
            if m > 0:
                segs.append((j * h, h, x[:4], x[4:], k1[4:], xn[:4], xn[4:]))
            x = xn
        dense = hermite(segs, fx(x, tau)[4:], dt, m) if m > 0 else None
        data.work.add(n, 0, 4 * n + (m > 0))
        return x, dense


def make_plant(config: PlantConfig, robot: RobotParams) -> Plant | MujocoPlant:
    """The plant of `config.engine`: Plant (Pinocchio) or mujoco_plant.MujocoPlant."""
    if not isinstance(config, PlantConfig):
        raise TypeError(f"config must be a PlantConfig, got {type(config).__name__}")
    if config.engine == "mujoco":
        from scara_sim.mujoco_plant import MujocoPlant  # imports mujoco only when asked
        return MujocoPlant(config, robot)
    return Plant(None, config, robot)


@dataclass(frozen=True)
class FreeMotion:
    """Result of `free_motion`: the visited states and the relative energy drift."""

    states: Array  # (steps + 1, 8): x_0 .. x_steps  [rad, rad/s]
    drift: float  # |E(end) - E(0)| / |E(0)| with E = T + V - tau0 . theta  [-]


def free_motion(plant: Plant, x0: Array, steps: int, dt: float = 1e-3) -> FreeMotion:
    """Integrate under the constant torque tau0 = G(theta_0), a conservative load, so that
    T + V - tau0 . theta is a constant of the motion (the energy check of the plant)."""
    model = plant.model
    x = np.array(x0, dtype=float)
    tau0 = model.gravity(x[:4])

    def total(x: Array) -> float:
        return model.energy(x[:4], x[4:]).total - float(tau0 @ x[:4])

    e0, xs, data = total(x), [x], plant.new_data()
    for _ in range(steps):
        x = plant.step(data, x, tau0, dt)
        xs.append(x)
    return FreeMotion(np.array(xs), abs(total(x) - e0) / abs(e0))
