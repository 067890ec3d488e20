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
