"""Shared helpers of the scara_sim tests (random workspace poses, the pick path)."""

from __future__ import annotations

import numpy as np

from scara_sim.kinematics import Kinematics

# A box of the workspace that is reachable and well conditioned (checked in a test)
BOX_LOW = np.array([-0.17, -0.10, -0.65, -np.pi])
BOX_HIGH = np.array([0.17, 0.10, -0.45, np.pi])


def random_poses(n: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return rng.uniform(BOX_LOW, BOX_HIGH, size=(n, 4))


def pick_reference(kin: Kinematics):  # noqa: ANN201 (scara_traj type)
    from scara_traj.path import load_path_config, make_reference
    return make_reference(load_path_config(), kin)


def short_reference(n: int):  # noqa: ANN201 (a JointReference-like namespace)
    """The default pick path's first `n` samples, for quick controller and engine tests."""
    from types import SimpleNamespace

    from scara_sim.params import load_robot_params
    full = pick_reference(Kinematics(load_robot_params()))
    return SimpleNamespace(t=full.t[:n], q=full.q[:n], dq=full.dq[:n], ddq=full.ddq[:n],
                           dt=full.dt, n_samples=n, config=full.config)


# the independent oracle of the plant's integration (test_sim_accuracy.py): SciPy's DOP853
# at tight tolerances on the reduced ODE Plant.xdot (model.forward, not the tree stepper),
# restarted at every hold interval with that interval's torque
ORACLE_RTOL, ORACLE_ATOL = 1e-12, 1e-14


def oracle_interval(plant, x0: np.ndarray, tau: np.ndarray, dt: float,  # noqa: ANN001
                    m: int = 1) -> np.ndarray:
    """(m + 1, 8): the states at j dt / m, j = 0..m, of x' = plant.xdot(x, tau) from x0."""
    from scipy.integrate import solve_ivp

    ts = np.arange(m + 1) * dt / m
    ts[-1] = dt
    sol = solve_ivp(lambda t, y: plant.xdot(y, tau), (0.0, dt), x0, method="DOP853",
                    rtol=ORACLE_RTOL, atol=ORACLE_ATOL, t_eval=ts)
    if not sol.success:
        raise RuntimeError(f"oracle failed: {sol.message}")
    return sol.y.T


def oracle_replay(plant, x0: np.ndarray, taus: np.ndarray, dt: float) -> np.ndarray:  # noqa: ANN001
    """(N, 8): the oracle's own trajectory from x0 under taus (N-1, 4), interval by interval."""
    xs = [np.asarray(x0, dtype=float)]
    for tau in taus:
        xs.append(oracle_interval(plant, xs[-1], tau, dt)[-1])
    return np.array(xs)
