"""Protocol shared by the robot's dynamics models (plant truth and controller nominal).

Both `scara_sim.dynamics.ClosedChainDynamics` (Pinocchio, closed chain) and
`scara_sim.lumped.LumpedDynamics` (the paper's Eq. 2-3) satisfy `DynamicsModel`:

    tau = M(theta) ddtheta + C(theta, dtheta) dtheta + G(theta)          (Eq. 1, omega = 0)

Joint order 1..4, SI units, numpy float64 arrays of shape (4,) or (4, 4).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from scara_sim.kinematics import KinematicsError, SingularConfigurationError

Array = NDArray[np.float64]

__all__ = ["Array", "DynamicsModel", "Energy", "DynamicsError", "StateError",
           "KinematicsError", "SingularConfigurationError", "check_vector"]


class DynamicsError(ValueError):
    """Base class of dynamics failures that are not kinematic."""


class StateError(DynamicsError):
    """A joint state or torque vector with the wrong shape or a non-finite entry."""


@dataclass(frozen=True)
class Energy:
    """Mechanical energy of the mechanism at one state."""

    kinetic: float  # [J]
    potential: float  # gravity, zero at z = 0 and theta = 0  [J]

    @property
    def total(self) -> float:
        """kinetic + potential  [J]."""
        return self.kinetic + self.potential


@runtime_checkable
class DynamicsModel(Protocol):
    """Reduced (actuated-coordinate) dynamics of the four-limb parallel SCARA robot."""

    def mass_matrix(self, theta: Array) -> Array:
        """M(theta), symmetric positive definite (4, 4)  [kg m^2]."""
        ...

    def bias(self, theta: Array, dtheta: Array) -> Array:
        """C(theta, dtheta) dtheta + G(theta), shape (4,)  [N m]."""
        ...

    def gravity(self, theta: Array) -> Array:
        """G(theta), shape (4,)  [N m]."""
        ...

    def forward(self, theta: Array, dtheta: Array, tau: Array) -> Array:
        """ddtheta = M^-1 (tau - C dtheta - G)  [rad/s^2]."""
        ...

    def inverse(self, theta: Array, dtheta: Array, ddtheta: Array) -> Array:
        """tau = M ddtheta + C dtheta + G  [N m]."""
        ...

    def energy(self, theta: Array, dtheta: Array) -> Energy:
        """Kinetic and gravitational potential energy  [J]."""
        ...


def check_vector(v: Array, name: str) -> Array:
    """v as a float64 array of shape (4,); StateError when malformed or not finite."""
    arr = np.asarray(v, dtype=np.float64)
    if arr.shape != (4,):
        raise StateError(f"{name} must have shape (4,), got {arr.shape}")
    if not all(map(math.isfinite, arr.tolist())):  # 4 python floats: ~5x np.isfinite's speed
        raise StateError(f"{name} must be finite, got {arr.tolist()}")
    return arr
