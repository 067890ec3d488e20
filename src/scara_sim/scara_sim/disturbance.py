"""External joint-torque disturbances (paper Section 4) and the joint sensor model.

Disturbance torques are added to the commanded joint torque and held over each sample
interval (zero-order hold, like the command). Repeating ones (identical every iteration):
  periodic      tau = k sin(lambda t + phi)                       (paper, tau_dis_re)
  non-periodic  tau = a sin(q_d) - c sin(qd_d), a = 2, c = 1       (paper, tau_dis)
Non-repeating ones (differ every iteration, seeded): a sinusoid whose phase is drawn
uniformly per iteration, and the sensor's Gaussian noise and encoder quantisation.
Random streams are pure functions of (seed, iteration), so any process replays them.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from scara_common.config import ParameterError, param

Array = NDArray[np.float64]
_PHASE_STREAM = 1
_NOISE_STREAM = 2


@dataclass(frozen=True)
class PeriodicConfig:
    enabled: bool = param(False, "periodic disturbance k sin(lambda t + phi) on/off")
    amplitude: list[float] = param([1.0, 1.0, 1.0, 1.0], "k per joint", "N m", 0.0)
    frequency: float = param(25.1327412287, "lambda (4 Hz: one period per iteration)",
                             "rad/s", 0.0)
    phase: float = param(0.0, "phi", "rad")


@dataclass(frozen=True)
class NonPeriodicConfig:
    enabled: bool = param(False, "non-periodic disturbance a sin(q_d) - c sin(qd_d) on/off")
    a: float = param(2.0, "coefficient of sin(q_d)", "N m")
    c: float = param(1.0, "coefficient of sin(qd_d)", "N m")


@dataclass(frozen=True)
class RandomPhaseConfig:
    enabled: bool = param(False, "sinusoid with a phase drawn anew every iteration on/off")
    amplitude: list[float] = param([0.2, 0.2, 0.2, 0.2], "amplitude per joint", "N m", 0.0)
    frequency: float = param(25.1327412287, "angular frequency", "rad/s", 0.0)


@dataclass(frozen=True)
class DisturbanceConfig:
    periodic: PeriodicConfig = field(default_factory=PeriodicConfig)
    non_periodic: NonPeriodicConfig = field(default_factory=NonPeriodicConfig)
    random_phase: RandomPhaseConfig = field(default_factory=RandomPhaseConfig)

    def __post_init__(self) -> None:
        for name, v in (("periodic.amplitude", self.periodic.amplitude),
                        ("random_phase.amplitude", self.random_phase.amplitude)):
            if len(v) != 4:
                raise ParameterError(f"parameter 'disturbance.{name}' needs 4 entries")

    @property
    def any_enabled(self) -> bool:
        return self.periodic.enabled or self.non_periodic.enabled or self.random_phase.enabled


@dataclass(frozen=True)
class SensorConfig:
    noise_enabled: bool = param(False, "Gaussian measurement noise on/off")
    noise_q: float = param(1.0e-6, "position noise standard deviation", "rad", 0.0)
    noise_dq: float = param(1.0e-4, "velocity noise standard deviation", "rad/s", 0.0)
    quantization_enabled: bool = param(False, "encoder quantisation of positions on/off")
    counts_per_rev: int = param(8388608, "encoder counts per joint revolution (23 bit)",
                                "", 1)

    @property
    def any_enabled(self) -> bool:
        return self.noise_enabled or self.quantization_enabled


@dataclass(frozen=True)
class ScenarioConfig:
    """params/scenario.yaml: disturbances, sensor and the random seed."""

    disturbance: DisturbanceConfig = field(default_factory=DisturbanceConfig)
    sensor: SensorConfig = field(default_factory=SensorConfig)
    seed: int = param(12345, "seed of every random stream (phase, noise)", "", 0)
    dense_points: int = param(
        8, "points per sample interval at which the true motion is compared with the path "
        "(the continuous error; 1: the samples only)", "", 1, 64)


def _rng(seed: int, iteration: int, stream: int) -> np.random.Generator:
    return np.random.default_rng([int(seed), int(iteration), stream])


class Disturbance:
    """Disturbance torques on the sample grid; `torque(n, iteration)` is pure."""

    def __init__(self, config: DisturbanceConfig, t_grid: Array, q_d: Array, dq_d: Array,
                 seed: int = 0) -> None:
        t = np.asarray(t_grid, dtype=float)
        q_d, dq_d = np.asarray(q_d, dtype=float), np.asarray(dq_d, dtype=float)
        if q_d.shape != (t.size, 4) or dq_d.shape != (t.size, 4):
            raise ValueError(f"q_d and dq_d must have shape ({t.size}, 4)")
        self.config, self.seed, self.t = config, int(seed), t
        rep = np.zeros((t.size, 4))
        p = config.periodic
        if p.enabled:  # tau_dis_re = k sin(lambda t + phi)
            rep += np.outer(np.sin(p.frequency * t + p.phase), p.amplitude)
        npc = config.non_periodic
        if npc.enabled:  # tau_dis = 2 sin(q_d) - sin(qd_d)
            rep += npc.a * np.sin(q_d) - npc.c * np.sin(dq_d)
        self._repeating = rep
        self._cache: tuple[int, Array] | None = None

    def phase(self, iteration: int) -> float:
        """The random phase of `iteration` (uniform on [0, 2 pi))."""
        return float(_rng(self.seed, iteration, _PHASE_STREAM).uniform(0.0, 2.0 * np.pi))

    def table(self, iteration: int) -> Array:
        """All disturbance torques of one iteration, shape (N, 4)."""
        if self._cache is not None and self._cache[0] == iteration:
            return self._cache[1]
        out = self._repeating
        rp = self.config.random_phase
        if rp.enabled:
            wave = np.sin(rp.frequency * self.t + self.phase(iteration))
            out = out + np.outer(wave, rp.amplitude)
        self._cache = (iteration, out)
        return out

    def torque(self, n: int, iteration: int) -> Array:
        """Disturbance torque held over [t_n, t_n+1] in `iteration` (from 1)."""
        return self.table(iteration)[n]


class Sensor:
    """Joint sensor: optional Gaussian noise and encoder quantisation of positions.

    Noise is drawn from a stream fixed by (seed, iteration); with `n` given the sample's
    noise is indexed by n, otherwise samples are taken in call order.
    """

    def __init__(self, config: SensorConfig, seed: int = 0, samples: int = 4096) -> None:
        self.config, self.seed, self.samples = config, int(seed), int(samples)
        self.step = 2.0 * np.pi / config.counts_per_rev
        self._iteration: int | None = None
        self._noise = np.zeros((0, 8))
        self._count = 0

    def _start(self, iteration: int) -> None:
        self._iteration, self._count = iteration, 0
        if self.config.noise_enabled:
            z = _rng(self.seed, iteration, _NOISE_STREAM).standard_normal((self.samples, 8))
            z[:, :4] *= self.config.noise_q
            z[:, 4:] *= self.config.noise_dq
            self._noise = z

    def measure(self, q: Array, dq: Array, iteration: int, n: int | None = None
                ) -> tuple[Array, Array]:
        """(q_meas, dq_meas) as published by the plant."""
        q, dq = np.asarray(q, dtype=float), np.asarray(dq, dtype=float)
        if not self.config.any_enabled:
            return q.copy(), dq.copy()
        if iteration != self._iteration:
            self._start(iteration)
        idx = self._count if n is None else n
        self._count = idx + 1
        if self.config.noise_enabled:
            if not 0 <= idx < self.samples:
                raise ValueError(f"sensor sample {idx} outside 0..{self.samples - 1}")
            q = q + self._noise[idx, :4]
            dq = dq + self._noise[idx, 4:]
        if self.config.quantization_enabled:
            q = np.round(q / self.step) * self.step
        return q, dq
