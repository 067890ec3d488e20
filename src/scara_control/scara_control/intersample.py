"""The error between samples: what the sampled E_max does not see.

Each interval [t_n, t_n+1] of a recorded iteration is integrated again from the true state
x_n under the torque that acted over it, in `substeps` RK4 steps of dt / substeps, and the
joint positions at the sub-step times are compared with the path evaluated there (the
B-spline and the inverse kinematics, not an interpolation of the samples).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]


@dataclass(frozen=True)
class InterSampleErrors:
    """Worst |e| per joint over the sub-step times (samples included) [rad], and how far
    the sub-stepped state ends from the plant's own next sample (integration check)."""

    e_max: Array  # (4,)
    end_mismatch: float  # max |x(t_n+1) by sub-steps - x_n+1 of the run| [rad, rad/s]

    @property
    def e_max_deg(self) -> list[float]:
        return [float(v) for v in np.degrees(self.e_max)]


def inter_sample_errors(record: Any, plant: Any, path_config: Any, kinematics: Any,
                        substeps: int = 8) -> InterSampleErrors:
    """Worst position error between the samples of `record` (engine.IterationRecord with
    true states x and applied torques), re-integrated on a copy of `plant`'s model."""
    from scara_sim.plant import Plant
    from scara_traj.path import PickPath

    if substeps < 1:
        raise ValueError(f"substeps must be at least 1, got {substeps}")
    if record.x is None or record.tau_applied is None:
        raise ValueError("the record has no true states (run it with engine.run_iteration)")
    cfg = plant.config
    one = dataclasses.replace(cfg, integrator=dataclasses.replace(cfg.integrator,
                                                                   substeps=1))
    fine = Plant(plant.model, one)
    dt = path_config.dt
    n_s = record.x.shape[0]
    h = dt / substeps
    times = (np.arange(n_s - 1)[:, None] * dt + np.arange(1, substeps + 1) * h).ravel()
    pose = PickPath(path_config).evaluate(times / path_config.duration)[0]
    q_d = np.array([kinematics.inverse(p) for p in pose]).reshape(n_s - 1, substeps, 4)
    worst = np.zeros(4)
    mismatch = 0.0
    for n in range(n_s - 1):
        x = record.x[n]
        fine.reset()
        for j in range(substeps):
            x = fine.step(x, record.tau_applied[n], h)
            worst = np.maximum(worst, np.abs(q_d[n, j] - x[:4]))
        mismatch = max(mismatch, float(np.max(np.abs(x - record.x[n + 1]))))
    return InterSampleErrors(worst, mismatch)
