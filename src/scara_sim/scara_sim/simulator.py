"""The plant side of one experiment step by step, shared by the batch engine and plant node.

    sim.reset(x0, iteration); for n in 0..N-2: q, dq = sim.measure(); sim.step(tau)
    q, dq = sim.measure()   # sample N-1

`measure()` returns what the plant publishes (sensor model applied); `step(tau)` holds the
command plus the disturbance of sample n over [t_n, t_n+1] and advances n. `truth()` gives
the true states of the iteration so far, at the samples and, with `dense_points` m > 1, at
t_n + j dt / m between them (the plant's `step_dense`): the continuous error's input.
The simulator holds the plant's data (`plant.new_data()`, the state the plant carries from
step to step) for its life; the plant itself keeps none.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from scara_sim.disturbance import Disturbance, Sensor

Array = NDArray[np.float64]


class SimulatorError(ValueError):
    """The simulator was used out of protocol or its state blew up."""


class PlantSimulator:
    """Plant + disturbance + sensor on a fixed sample time; `state` is the true x."""

    def __init__(self, plant: Any, disturbance: Disturbance | None, sensor: Sensor | None,
                 dt: float, dense_points: int = 1) -> None:
        if not dt > 0.0:
            raise SimulatorError(f"dt must be positive, got {dt}")
        if not (isinstance(dense_points, int) and dense_points >= 1):
            raise SimulatorError(f"dense_points must be an integer >= 1, got {dense_points!r}")
        self.plant, self.disturbance, self.sensor, self.dt = plant, disturbance, sensor, dt
        self.dense_points = dense_points
        self.data = plant.new_data()  # the plant's state between steps (PlantData, ...)
        self.state = np.zeros(8)
        self.n = 0
        self.iteration = 0
        self.last_torque = np.zeros(4)  # torque applied over the last step (after clipping)
        self._states: list[Array] = []  # true x at samples 0..n of this iteration
        self._dense: list[Array] = []  # (m - 1, 8) true states inside each interval

    def reset(self, x0: Array, iteration: int) -> None:
        """Start `iteration` (from 1) at the state x0 = [theta, dtheta] (Assumption 1)."""
        x0 = np.array(x0, dtype=float)
        if x0.shape != (8,) or not np.all(np.isfinite(x0)):
            raise SimulatorError(f"x0 must be a finite array of shape (8,), got {x0!r}")
        self.state, self.n, self.iteration = x0, 0, int(iteration)
        self.last_torque = np.zeros(4)
        self._states, self._dense = [x0], []

    def measure(self) -> tuple[Array, Array]:
        """(q, dq) of sample n as published (sensor noise / quantisation applied)."""
        q, dq = self.state[:4], self.state[4:]
        if self.sensor is None:
            return q.copy(), dq.copy()
        return self.sensor.measure(q, dq, self.iteration, self.n)

    def step(self, tau: Array) -> Array:
        """Apply tau (+ disturbance of sample n) over [t_n, t_n+1]; returns the new state."""
        tau = np.asarray(tau, dtype=float)
        if tau.shape != (4,) or not all(map(math.isfinite, tau.tolist())):
            raise SimulatorError(f"sample {self.n}: torque must be 4 finite values, got {tau!r}")
        if self.disturbance is not None:
            tau = tau + self.disturbance.torque(self.n, self.iteration)
        m = self.dense_points
        if m > 1:
            x, inside = self.plant.step_dense(self.data, self.state, tau, self.dt, m)
        else:
            x = self.plant.step(self.data, self.state, tau, self.dt)
        if not all(map(math.isfinite, x.tolist())):
            raise SimulatorError(f"sample {self.n}: plant state is not finite")
        self.state, self.last_torque = x, self.plant.applied_torque(tau)
        self._states.append(x)
        if m > 1:
            self._dense.append(inside)
        self.n += 1
        return x

    def truth(self) -> tuple[Array, Array]:
        """(x (n + 1, 8) at samples 0..n, x_dense (n, m - 1, 8) at t_k + j dt / m): the true
        states of the iteration so far."""
        dense = (np.array(self._dense) if self._dense else
                 np.zeros((len(self._states) - 1, self.dense_points - 1, 8)))
        return np.array(self._states), dense
