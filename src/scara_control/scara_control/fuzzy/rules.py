"""Rule base and configuration of the fuzzy gain scheduler (Section 3.2, Eq. 8).

Tables 2 and 3 (dKp, dKd) as data, the seven sets on the fuzzy domain [-3, 3], the
physical <-> fuzzy domain maps and `FuzzyConfig` (the controller's `fuzzy.*` parameters).
Readings of the paper (domain mapping, set shapes, Table 3): src/scara_control/docs/fuzzy.md.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum

import numpy as np
from numpy.typing import NDArray

from scara_common.config import ParameterError, param

Array = NDArray[np.float64]

LABELS: tuple[str, ...] = ("NB", "NM", "NS", "ZO", "PS", "PM", "PB")
N_SETS = 7
HALF_WIDTH = 3.0  # fuzzy domain [-3, 3]; set k (0..6) is centred at k - 3
N_JOINTS = 4

# Table 2 (dKp): rows e = NB..PB, columns de = NB..PB.
TABLE_KP: tuple[str, ...] = (
    "PB PB PM PM PS PS ZO",
    "PB PB PM PM PS ZO ZO",
    "PM PM PM PS ZO NS NM",
    "PM PS PS ZO NS NM NM",
    "PS PS ZO NS NS NM NM",
    "ZO ZO NS NM NM NM NB",
    "ZO NS NS NM NM NB NB",
)

# Table 3 (dKd) as printed: eight entries in each row for seven columns.
TABLE_KD_PRINTED: tuple[str, ...] = (
    "NB NB NM NM NS ZO ZO ZO",
    "NB NB NM NM NS ZO ZO ZO",
    "NM NM NM NS ZO PS PM PM",
    "NM NS NS ZO PS PM PM PM",
    "NS NS ZO PS PS PM PM PM",
    "ZO ZO PS PM PM PM PM PB",
    "ZO ZO PS PM PM PB PB PB",
)

# Table 3 reconstructed (docs/fuzzy.md): one copy of a repeated label is dropped from each
# row, the run chosen so the row is closest to the sign-mirrored Table 2 (exact for rows
# NM..PM; rows NB and PB keep one difference each). Rows e, columns de.
TABLE_KD: tuple[str, ...] = (
    "NB NB NM NM NS ZO ZO",
    "NB NB NM NM NS ZO ZO",
    "NM NM NM NS ZO PS PM",
    "NM NS NS ZO PS PM PM",
    "NS NS ZO PS PS PM PM",
    "ZO ZO PS PM PM PM PB",
    "ZO ZO PS PM PM PB PB",
)


class FuzzyError(ValueError):
    """Invalid fuzzy rule base, configuration or scheduler input."""


class FuzzyConfigError(FuzzyError, ParameterError):
    """A FuzzyConfig value is inconsistent (also a scara_sim ParameterError)."""


class FuzzyInputError(FuzzyError):
    """Scheduler inputs of the wrong shape, non-finite, or outside the domain (mode raise)."""


class DomainMapping(Enum):
    """How a physical interval [lo, hi] maps onto the fuzzy domain [-3, 3]."""

    LINEAR = "linear"  # affine map of the interval ends (lo -> -3, hi -> 3)
    ZERO_CENTRED = "zero_centred"  # separate factors 3/|lo| below and 3/hi above zero


class OutsidePolicy(Enum):
    """What the scheduler does with an input outside its physical domain."""

    SATURATE = "saturate"  # clip to the domain edge (the outer set keeps membership 1)
    RAISE = "raise"  # FuzzyInputError


class Evaluation(Enum):
    """How `FuzzyScheduler.gains` evaluates the rule base."""

    EXACT = "exact"  # Mamdani inference and centroid on every call
    SURFACE = "surface"  # interpolation of the exact surface precomputed on a grid


def parse_table(rows: tuple[str, ...]) -> NDArray[np.int64]:
    """A 7x7 rule table of set labels -> indices 0..6 (NB..PB)."""
    if len(rows) != N_SETS:
        raise FuzzyError(f"a rule table needs {N_SETS} rows, got {len(rows)}")
    out = np.empty((N_SETS, N_SETS), dtype=np.int64)
    for i, row in enumerate(rows):
        cells = row.split()
        if len(cells) != N_SETS:
            raise FuzzyError(f"rule table row {i} has {len(cells)} entries, expected {N_SETS}")
        for j, cell in enumerate(cells):
            if cell not in LABELS:
                raise FuzzyError(f"rule table row {i} entry {j}: unknown label {cell!r}")
            out[i, j] = LABELS.index(cell)
    return out


@dataclass(frozen=True)
class RuleBase:
    """Mamdani rule tables: `kp[i, j]` / `kd[i, j]` = consequent set for e in i, de in j."""

    kp: tuple[str, ...] = TABLE_KP
    kd: tuple[str, ...] = TABLE_KD

    def index_tables(self) -> NDArray[np.int64]:
        """(2, 7, 7) consequent indices, [0] for dKp and [1] for dKd."""
        return np.stack([parse_table(self.kp), parse_table(self.kd)])


@dataclass(frozen=True)
class FuzzySets:
    """Shapes of the seven sets on the fuzzy domain [-3, 3] (centres -3, -2, ..., 3).

    Inputs: triangles of half-width 1 at every centre (NB and PB are half triangles on
    the domain). Outputs: the same triangles inside, a Z-shaped set zmf(-3, -2) for NB and
    an S-shaped set smf(2, 3) for PB (the quadratic-spline shapes of MATLAB and skfuzzy).
    """

    centres: tuple[float, ...] = (-3.0, -2.0, -1.0, 0.0, 1.0, 2.0, 3.0)

    def input_memberships(self, u: Array) -> Array:
        """Membership of fuzzy inputs u (...,) in the seven triangles -> (..., 7)."""
        c = np.asarray(self.centres)
        return np.maximum(0.0, 1.0 - np.abs(np.asarray(u)[..., None] - c))

    def output_memberships(self, y: Array) -> Array:
        """Membership of fuzzy outputs y (...,) in the seven output sets -> (..., 7)."""
        y = np.asarray(y, dtype=np.float64)
        out = self.input_memberships(y)
        out[..., 0] = zmf(y, -3.0, -2.0)
        out[..., -1] = smf(y, 2.0, 3.0)
        return out


def zmf(x: Array, a: float, b: float) -> Array:
    """Z-shaped spline: 1 below a, 0 above b, quadratic pieces meeting at (a + b) / 2."""
    x = np.asarray(x, dtype=np.float64)
    t = (x - a) / (b - a)
    y = np.where(t <= 0.5, 1.0 - 2.0 * t**2, 2.0 * (1.0 - t) ** 2)
    return np.where(t <= 0.0, 1.0, np.where(t >= 1.0, 0.0, y))


def smf(x: Array, a: float, b: float) -> Array:
    """S-shaped spline: 0 below a, 1 above b (1 - zmf)."""
    x = np.asarray(x, dtype=np.float64)
    t = (x - a) / (b - a)
    y = np.where(t <= 0.5, 2.0 * t**2, 1.0 - 2.0 * (1.0 - t) ** 2)
    return np.where(t <= 0.0, 0.0, np.where(t >= 1.0, 1.0, y))


@dataclass(frozen=True)
class FuzzyConfig:
    """Domains and evaluation choices of the fuzzy scheduler (defaults: the paper's values).

    Embedded by the controller under `fuzzy.` (keys `fuzzy.e_min`, ...). Joint order 1..4.
    """

    e_min: tuple[float, ...] = param(
        (-0.05, -0.01, -0.05, -0.01), "lower end of the physical domain of e per joint", "rad")
    e_max: tuple[float, ...] = param(
        (0.05, 0.01, 0.05, 0.01), "upper end of the physical domain of e per joint", "rad")
    de_min: tuple[float, ...] = param(
        (-0.01, -0.01, -0.01, -0.01), "lower end of the physical domain of de per joint",
        "rad/s")
    de_max: tuple[float, ...] = param(
        (0.05, 0.05, 0.05, 0.05), "upper end of the physical domain of de per joint", "rad/s")
    kp_min: float = param(-500.0, "lower end of the dKp output range", "N m/rad")
    kp_max: float = param(2000.0, "upper end of the dKp output range", "N m/rad")
    kd_min: float = param(-80.0, "lower end of the dKd output range", "N m s/rad")
    kd_max: float = param(120.0, "upper end of the dKd output range", "N m s/rad")
    mapping: str = param(
        "zero_centred", "physical <-> fuzzy domain map: 'linear' (interval ends to -3, 3) or "
        "'zero_centred' (0 -> 0, separate factors either side)", "",
        choices=("linear", "zero_centred"))
    outside: str = param(
        "saturate", "inputs outside the physical domain: 'saturate' at the edge or 'raise'",
        "", choices=("saturate", "raise"))
    output_points: int = param(
        601, "samples of the output universe [-3, 3]; (output_points - 1) % 6 == 0", "",
        13, 100001)
    evaluation: str = param(
        "surface", "'surface': interpolate the exact surface precomputed on a grid (fast); "
        "'exact': full Mamdani inference on every call", "", choices=("surface", "exact"))
    surface_resolution: int = param(
        32, "grid intervals per unit of the fuzzy domain [-3, 3] for evaluation 'surface'; "
        "even", "", 2, 256)

    def __post_init__(self) -> None:
        for lo_name, hi_name in (("e_min", "e_max"), ("de_min", "de_max")):
            lo, hi = getattr(self, lo_name), getattr(self, hi_name)
            for name, v in ((lo_name, lo), (hi_name, hi)):
                if len(v) != N_JOINTS:
                    raise FuzzyConfigError(
                        f"{name} must have {N_JOINTS} entries, got {len(v)}")
            for j in range(N_JOINTS):
                if not lo[j] < hi[j]:
                    raise FuzzyConfigError(
                        f"{lo_name}[{j}] = {lo[j]} must be below {hi_name}[{j}] = {hi[j]}")
                if self.mapping == "zero_centred" and not lo[j] < 0.0 < hi[j]:
                    raise FuzzyConfigError(
                        f"mapping 'zero_centred' needs {lo_name}[{j}] < 0 < {hi_name}[{j}],"
                        f" got [{lo[j]}, {hi[j]}]")
        for lo_name, hi_name in (("kp_min", "kp_max"), ("kd_min", "kd_max")):
            lo, hi = getattr(self, lo_name), getattr(self, hi_name)
            if not lo < hi:
                raise FuzzyConfigError(f"{lo_name} = {lo} must be below {hi_name} = {hi}")
            if self.mapping == "zero_centred" and not lo < 0.0 < hi:
                raise FuzzyConfigError(
                    f"mapping 'zero_centred' needs {lo_name} < 0 < {hi_name},"
                    f" got [{lo}, {hi}]")
        if self.mapping not in ("linear", "zero_centred"):
            raise FuzzyConfigError(
                f"mapping = {self.mapping!r} is not one of: linear, zero_centred")
        if self.outside not in ("saturate", "raise"):
            raise FuzzyConfigError(f"outside = {self.outside!r} is not one of: saturate, raise")
        if self.output_points < 13 or (self.output_points - 1) % 6 != 0:
            raise FuzzyConfigError(
                f"output_points = {self.output_points} must be at least 13 with "
                "(output_points - 1) a multiple of 6, so every set breakpoint is a sample")
        if self.evaluation not in ("surface", "exact"):
            raise FuzzyConfigError(
                f"evaluation = {self.evaluation!r} is not one of: surface, exact")
        if self.surface_resolution < 2 or self.surface_resolution % 2 != 0:
            raise FuzzyConfigError(
                f"surface_resolution = {self.surface_resolution} must be even and at least 2,"
                " so the grid contains the lines where the surface has kinks")


def to_fuzzy(x: Array, lo: Array, hi: Array, mapping: DomainMapping) -> Array:
    """Physical values x in [lo, hi] -> fuzzy domain [-3, 3] (no clipping)."""
    x, lo, hi = (np.asarray(a, dtype=np.float64) for a in (x, lo, hi))
    if mapping is DomainMapping.LINEAR:
        return -HALF_WIDTH + 2.0 * HALF_WIDTH * (x - lo) / (hi - lo)
    return np.where(x < 0.0, HALF_WIDTH * x / -lo, HALF_WIDTH * x / hi)


def from_fuzzy(u: Array, lo: Array, hi: Array, mapping: DomainMapping) -> Array:
    """Fuzzy values u in [-3, 3] -> physical [lo, hi] (inverse of `to_fuzzy`)."""
    u, lo, hi = (np.asarray(a, dtype=np.float64) for a in (u, lo, hi))
    if mapping is DomainMapping.LINEAR:
        return lo + (hi - lo) * (u + HALF_WIDTH) / (2.0 * HALF_WIDTH)
    return np.where(u < 0.0, -lo * u / HALF_WIDTH, hi * u / HALF_WIDTH)


@dataclass(frozen=True)
class GainCorrection:
    """Fuzzy gain corrections of Eq. 8 for joints 1..4."""

    d_kp: Array  # (4,) N m/rad
    d_kd: Array  # (4,) N m s/rad
