"""Joint friction and the torque clip of the plant: the one friction law of the Python paths
(the reduced path, the three tree steps, MuJoCo's 'project_rk4_on_mj_forward' and the
engine comparison's feedforward); the C++ step (src/scara_step) writes the same law.

    tau_f(w) = viscous w + coulomb tanh(w / smoothing_velocity)   [N m], opposes motion
"""

from __future__ import annotations

from typing import Any, Callable

import numpy as np

from scara_sim.model_api import Array
from scara_sim.plant_config import FrictionConfig, LimitsConfig


def friction_law(w: Any, viscous: float, coulomb: float, smoothing_velocity: float,
                 tanh: Callable[[Any], Any] = np.tanh) -> Any:
    """tau_f(w) [N m] on a joint velocity w [rad/s]: a numpy array (np.tanh, default) or a
    python float (pass math.tanh: the fast step's scalars). The Coulomb term is skipped
    when coulomb is 0 (the same value, sign of zero included)."""
    tau = viscous * w
    if coulomb > 0.0:
        tau = tau + coulomb * tanh(w / smoothing_velocity)
    return tau


def friction_torque(dtheta: Array, config: FrictionConfig) -> Array:
    """tau_f = viscous dtheta + coulomb tanh(dtheta / v_s)  [N m] (friction_law)."""
    return friction_law(dtheta, config.viscous, config.coulomb, config.smoothing_velocity)


def saturate(tau: Array, config: LimitsConfig) -> Array:
    """Clip to +-limits.torque (no clipping when it is 0)."""
    if config.torque > 0.0:
        return np.clip(tau, -config.torque, config.torque)
    return tau
