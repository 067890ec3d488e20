"""Fuzzy gain scheduler of Section 3.2 (Eq. 8): Kp = Kp0 + dKp, Kd = Kd0 + dKd.

Per joint the inputs are the errors e = q_d - q and de = dq_d - dq; seven sets NB..PB on
the fuzzy domain [-3, 3]; Mamdani inference (AND = min, rule aggregation = max, clipping
implication); centroid defuzzification. The rule base (Tables 2 and 3) is data
(`RuleBase`, `FuzzySets`); `FuzzyScheduler` evaluates it, vectorised over joints and
outputs. Readings of the paper (domain mapping, set shapes, Table 3) are in
src/scara_control/docs/fuzzy.md.

Centroid discretisation: the aggregated output set is represented as piecewise linear on
the output universe (`output_points` samples of [-3, 3]) refined by the points where each
clipped set meets its clipping level, and its centroid is integrated exactly for that
piecewise-linear function. This is the discretisation scikit-fuzzy's ControlSystem uses,
so the test oracle (`fuzzy_oracle`) agrees to rounding; it converges to the continuous
centroid as `output_points` grows.

Evaluation (`FuzzyConfig.evaluation`): 'exact' runs the inference above on every call;
'surface' (default, the 1 kHz path) precomputes it once on a grid of the fuzzy input domain
and interpolates linearly on triangles whose edges follow the surface's kinks (docs/fuzzy.md).
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum
from math import isfinite
from typing import Any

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
        "linear", "physical <-> fuzzy domain map: 'linear' (interval ends to -3, 3) or "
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


class FuzzyScheduler:
    """Evaluator of a RuleBase on FuzzySets with the domains of a FuzzyConfig."""

    def __init__(self, config: FuzzyConfig | None = None, rules: RuleBase | None = None,
                 sets: FuzzySets | None = None) -> None:
        self.config = FuzzyConfig() if config is None else config
        self.rules = RuleBase() if rules is None else rules
        self.sets = FuzzySets() if sets is None else sets
        cfg = self.config
        self.mapping = DomainMapping(cfg.mapping)
        self.outside = OutsidePolicy(cfg.outside)
        self._e_lo, self._e_hi = np.array(cfg.e_min), np.array(cfg.e_max)
        self._de_lo, self._de_hi = np.array(cfg.de_min), np.array(cfg.de_max)
        # Row r of the 8-row evaluation: r < 4 -> dKp of joint r, r >= 4 -> dKd of joint r-4.
        self._out_lo = np.array([cfg.kp_min] * N_JOINTS + [cfg.kd_min] * N_JOINTS)
        self._out_hi = np.array([cfg.kp_max] * N_JOINTS + [cfg.kd_max] * N_JOINTS)
        tables = self.rules.index_tables()  # (2, 7, 7)
        self._grid = np.linspace(-HALF_WIDTH, HALF_WIDTH, cfg.output_points)
        self._grid_mf = self.sets.output_memberships(self._grid).T.copy()  # (7, M)
        m_edge = (cfg.output_points - 1) // 6 + 1  # samples on [-3, -2] and on [2, 3]
        self._z_x = self._grid[:m_edge][::-1].copy()  # Z set: increasing values on reverse
        self._z_mf = self._grid_mf[0, :m_edge][::-1].copy()
        self._s_x = self._grid[-m_edge:].copy()
        self._s_mf = self._grid_mf[-1, -m_edge:].copy()
        self._tables = tables
        self._di = np.array([0, 0, 1, 1])
        self._dj = np.array([0, 1, 0, 1])
        self._block = 4.0 * HALF_WIDTH  # separates the sets' samples in one interp table
        self._cat_x = np.concatenate([self._grid + self._block * q for q in range(N_SETS)])
        self._cat_mf = self._grid_mf.ravel()
        self._step = 2.0 * HALF_WIDTH / (cfg.output_points - 1)
        # Trapezoid weights: area = agg @ w_area, first moment = agg @ w_moment.
        x, dx = self._grid, np.diff(self._grid)
        self._w_area = np.zeros_like(x)
        self._w_area[:-1] += 0.5 * dx
        self._w_area[1:] += 0.5 * dx
        self._w_moment = np.zeros_like(x)
        self._w_moment[:-1] += dx * (2.0 * x[:-1] + x[1:]) / 6.0
        self._w_moment[1:] += dx * (x[:-1] + 2.0 * x[1:]) / 6.0
        self.evaluation = Evaluation(cfg.evaluation)
        self._setup_surface()

    # -- public API -----------------------------------------------------------------------
    def gains(self, e: Array, de: Array) -> GainCorrection:
        """dKp, dKd (4,) for joint errors e, de (4,) (rad, rad/s), Eq. 8."""
        if self.evaluation is Evaluation.SURFACE:
            return self._surface_gains(e, de)
        return self.exact_gains(e, de)

    def exact_gains(self, e: Array, de: Array) -> GainCorrection:
        """`gains` by full inference, whatever `evaluation` says."""
        e = self._check(e, "e")
        de = self._check(de, "de")
        u = self._fuzzify(e, self._e_lo, self._e_hi, "e")
        v = self._fuzzify(de, self._de_lo, self._de_hi, "de")
        uu = np.concatenate([u, u])
        vv = np.concatenate([v, v])
        table = np.repeat([0, 1], N_JOINTS)
        y = self._evaluate(uu, vv, table)
        out = from_fuzzy(y, self._out_lo, self._out_hi, self.mapping)
        return GainCorrection(d_kp=out[:N_JOINTS], d_kd=out[N_JOINTS:])

    def surface(self, joint: int, e: Array, de: Array) -> tuple[Array, Array]:
        """dKp, dKd of one joint (0-based) on arrays e, de of equal shape (for plots)."""
        if joint not in range(N_JOINTS):
            raise FuzzyInputError(f"joint must be 0..{N_JOINTS - 1}, got {joint!r}")
        e, de = np.broadcast_arrays(np.asarray(e, dtype=np.float64),
                                    np.asarray(de, dtype=np.float64))
        shape = e.shape
        u = self._fuzzify(e.ravel(), self._e_lo[joint], self._e_hi[joint], "e")
        v = self._fuzzify(de.ravel(), self._de_lo[joint], self._de_hi[joint], "de")
        n = u.size
        res = []
        for t, (lo, hi) in enumerate(((self.config.kp_min, self.config.kp_max),
                                      (self.config.kd_min, self.config.kd_max))):
            if self.evaluation is Evaluation.SURFACE:
                y = self._surface_fuzzy(u, v)[:, t]
            else:  # in chunks: _evaluate's temporaries are (R, 4, output_points)
                y = np.concatenate([self._evaluate(u[c:c + 2048], v[c:c + 2048],
                                                   np.full(u[c:c + 2048].size, t))
                                    for c in range(0, max(n, 1), 2048)])
            res.append(from_fuzzy(y, lo, hi, self.mapping).reshape(shape))
        return res[0], res[1]

    # -- surface evaluation ---------------------------------------------------------------
    def _setup_surface(self) -> None:
        """Per-joint affine maps physical input -> grid units and the triangle planes."""
        cfg = self.config
        res = cfg.surface_resolution
        self._res = res
        self._cells = int(2 * HALF_WIDTH) * res  # grid intervals per axis
        lo = np.concatenate((self._e_lo, self._de_lo))
        hi = np.concatenate((self._e_hi, self._de_hi))
        if self.mapping is DomainMapping.LINEAR:  # grid units g = (to_fuzzy(x) + 3) res
            self._in_neg = self._in_pos = 2.0 * HALF_WIDTH * res / (hi - lo)
            self._in_off = -lo * self._in_neg
        else:
            self._in_neg = HALF_WIDTH * res / -lo
            self._in_pos = HALF_WIDTH * res / hi
            self._in_off = np.full(2 * N_JOINTS, HALF_WIDTH * res)
        out_lo = np.array([[cfg.kp_min, cfg.kd_min]] * N_JOINTS)
        out_hi = np.array([[cfg.kp_max, cfg.kd_max]] * N_JOINTS)
        if self.mapping is DomainMapping.LINEAR:  # from_fuzzy as out = y s + c
            self._out_neg = self._out_pos = (out_hi - out_lo) / (2.0 * HALF_WIDTH)
            self._out_off = 0.5 * (out_lo + out_hi)
        else:
            self._out_neg = -out_lo / HALF_WIDTH
            self._out_pos = out_hi / HALF_WIDTH
            self._out_off = np.zeros_like(out_lo)
        self._planes: Array = np.zeros((0, 6))  # filled for evaluation 'surface'
        self._main: NDArray[np.bool_] = np.zeros(0, dtype=bool)
        self._py_maps = (self._in_neg.tolist(), self._in_pos.tolist(), self._in_off.tolist(),
                         tuple(float(a[0, t]) for a in (self._out_neg, self._out_pos,
                                                         self._out_off) for t in (0, 1)))
        if self.evaluation is Evaluation.SURFACE:
            self._planes, self._main = _surface_planes(self)
            self._py_tables = (memoryview(self._planes.ravel()), memoryview(self._main))

    def _surface_fuzzy(self, u: Array, v: Array) -> Array:
        """Interpolated fuzzy-domain outputs (R, 2) (dKp, dKd) at fuzzy inputs u, v (R,)."""
        gu = (np.asarray(u) + HALF_WIDTH) * self._res
        gv = (np.asarray(v) + HALF_WIDTH) * self._res
        return self._planes_at(gu, gv)

    def _planes_at(self, gu: Array, gv: Array) -> Array:
        """Outputs (R, 2) at grid coordinates gu, gv (R,) in [0, cells]."""
        top = self._cells - 1
        iu = np.minimum(gu.astype(np.int64), top)
        iv = np.minimum(gv.astype(np.int64), top)
        a, b = gu - iu, gv - iv
        cell = iu * self._cells + iv
        upper = np.where(self._main[cell], b > a, a + b > 1.0)
        p = self._planes[2 * cell + upper]  # (R, 6)
        return p[:, 0:2] + a[:, None] * p[:, 2:4] + b[:, None] * p[:, 4:6]

    def _surface_gains(self, e: Array, de: Array) -> GainCorrection:
        """`gains` by the surface, in plain floats: four joints are too few for numpy's
        per-call overhead (same interpolation as `_planes_at`; tests compare the two)."""
        xe = np.asarray(e, dtype=np.float64)
        xd = np.asarray(de, dtype=np.float64)
        if xe.shape != (N_JOINTS,) or xd.shape != (N_JOINTS,):
            self._check(e, "e")
            self._check(de, "de")
        le, ld = xe.tolist(), xd.tolist()
        if not all(map(isfinite, le + ld)):
            self._check(e, "e")
            self._check(de, "de")
        if self.outside is OutsidePolicy.RAISE:
            self._fuzzify(xe, self._e_lo, self._e_hi, "e")
            self._fuzzify(xd, self._de_lo, self._de_hi, "de")
        neg, pos, off, (on_p, on_d, op_p, op_d, oo_p, oo_d) = self._py_maps
        planes, main = self._py_tables
        cells = float(self._cells)
        top = self._cells - 1
        kp, kd = [0.0] * N_JOINTS, [0.0] * N_JOINTS
        for j in range(N_JOINTS):
            x, w = le[j], ld[j]
            gu = x * (neg[j] if x < 0.0 else pos[j]) + off[j]
            gv = w * (neg[j + 4] if w < 0.0 else pos[j + 4]) + off[j + 4]
            gu = 0.0 if gu < 0.0 else (cells if gu > cells else gu)  # saturate
            gv = 0.0 if gv < 0.0 else (cells if gv > cells else gv)
            iu, iv = min(int(gu), top), min(int(gv), top)
            a, b = gu - iu, gv - iv
            c = iu * self._cells + iv
            k = 6 * (2 * c + ((b > a) if main[c] else (a + b > 1.0)))
            yp = planes[k] + a * planes[k + 2] + b * planes[k + 4]
            yd = planes[k + 1] + a * planes[k + 3] + b * planes[k + 5]
            kp[j] = yp * (on_p if yp < 0.0 else op_p) + oo_p
            kd[j] = yd * (on_d if yd < 0.0 else op_d) + oo_d
        return GainCorrection(d_kp=np.array(kp), d_kd=np.array(kd))

    # -- internals ------------------------------------------------------------------------
    @staticmethod
    def _check(x: Array, name: str) -> Array:
        x = np.asarray(x, dtype=np.float64)
        if x.shape != (N_JOINTS,):
            raise FuzzyInputError(f"{name} must have shape ({N_JOINTS},), got {x.shape}")
        if not np.all(np.isfinite(x)):
            raise FuzzyInputError(f"{name} must be finite, got {x.tolist()}")
        return x

    def _fuzzify(self, x: Array, lo: Array, hi: Array, name: str) -> Array:
        if self.outside is OutsidePolicy.RAISE and np.any((x < lo) | (x > hi)):
            raise FuzzyInputError(f"{name} outside its physical domain: {x.tolist()}")
        u = to_fuzzy(np.minimum(np.maximum(x, lo), hi), lo, hi, self.mapping)
        return np.minimum(np.maximum(u, -HALF_WIDTH), HALF_WIDTH)  # saturate, and rounding

    def _evaluate(self, u: Array, v: Array, table: NDArray[np.int64]) -> Array:
        """Crisp fuzzy-domain outputs (R,) for fuzzy inputs u, v (R,), table index (R,).

        Only the four rules around (u, v) fire (triangles of half-width 1), so the
        aggregate max over 49 rules reduces to a max over those four.
        """
        top = N_SETS - 2
        # u, v are saturated to [-3, 3]: truncation is floor, 3 belongs to the last pair
        iu = np.minimum((u + HALF_WIDTH).astype(np.int64), top)
        iv = np.minimum((v + HALF_WIDTH).astype(np.int64), top)
        tu, tv = u + HALF_WIDTH - iu, v + HALF_WIDTH - iv
        mu = np.stack([1.0 - tu, tu], axis=1)  # (R, 2) memberships of sets iu, iu + 1
        mv = np.stack([1.0 - tv, tv], axis=1)
        fire = np.minimum(mu[:, :, None], mv[:, None, :]).reshape(-1, 4)  # AND = min
        ii = iu[:, None] + self._di  # (R, 4) rule (ii, jj)
        jj = iv[:, None] + self._dj
        k = self._tables[table[:, None], ii, jj]  # consequent set of each rule
        same = k[:, :, None] == k[:, None, :]
        cut = np.max(np.where(same, fire[:, None, :], 0.0), axis=2)  # aggregated level
        # Aggregated set sampled on the output universe; its piecewise-linear centroid sums.
        agg = np.max(np.minimum(self._grid_mf[k], cut[:, :, None]), axis=1)  # (R, M)
        area = agg @ self._w_area
        moment = agg @ self._w_moment
        # Refine at the points where each clipped set meets its level (triangle edges are
        # exact; the Z and S sets by inverse interpolation of their samples).
        c = k - HALF_WIDTH
        rise = np.where(k == N_SETS - 1, np.interp(cut, self._s_mf, self._s_x), c - 1.0 + cut)
        fall = np.where(k == 0, np.interp(cut, self._z_mf, self._z_x), c + 1.0 - cut)
        p = np.concatenate([rise, fall], axis=1)  # Z's rise, S's fall: clipped to the ends
        p = np.sort(np.minimum(np.maximum(p, -HALF_WIDTH), HALF_WIDTH), axis=1)  # (R, 8)
        shift = self._block * k[:, None, :]  # set k's samples live at grid + block * k
        mf = np.interp(p[:, :, None] + shift, self._cat_x, self._cat_mf)  # (R, 8, 4)
        a = np.max(np.minimum(mf, cut[:, None, :]), axis=2)  # aggregated value at p
        m = self._grid.size
        seg = np.minimum(((p + HALF_WIDTH) / self._step).astype(np.int64), m - 2)
        xl, xr = self._grid[seg], self._grid[seg + 1]
        rows = np.arange(u.shape[0])[:, None]
        yl, yr = agg[rows, seg], agg[rows, seg + 1]
        first = np.ones_like(seg, dtype=bool)
        first[:, 1:] = seg[:, 1:] != seg[:, :-1]
        last = np.ones_like(seg, dtype=bool)
        last[:, :-1] = first[:, 1:]
        prev_x = np.where(first, xl, np.concatenate([xl[:, :1], p[:, :-1]], axis=1))
        prev_y = np.where(first, yl, np.concatenate([yl[:, :1], a[:, :-1]], axis=1))
        d_area, d_moment = _trapezoid(prev_x, prev_y, p, a)
        t_area, t_moment = _trapezoid(p, a, xr, yr)
        b_area, b_moment = _trapezoid(xl, yl, xr, yr)
        area = area + np.sum(d_area + last * t_area - first * b_area, axis=1)
        moment = moment + np.sum(d_moment + last * t_moment - first * b_moment, axis=1)
        return moment / np.maximum(area, np.finfo(float).eps)


_SURFACES: dict[tuple[Any, ...], tuple[Array, NDArray[np.bool_]]] = {}


def _surface_planes(sched: FuzzyScheduler) -> tuple[Array, NDArray[np.bool_]]:
    """Triangle planes of the exact fuzzy-domain surface of `sched` (cached per process).

    Nodes: u, v = -3 + i / res. Each grid cell is cut along the diagonal that follows the
    surface's kinks (lines tu = tv in the unit cell's lower-left and upper-right quarters,
    tu + tv = 1 in the others, tu, tv = fractional parts), so the interpolation is linear
    on the pieces where the surface is smooth. Rows 2 c + t (cell c, triangle t) hold
    [c0 (2), ca (2), cb (2)] with y = c0 + ca a + cb b, (a, b) the position in the cell.
    """
    cfg = sched.config
    key = (sched.rules, sched.sets, cfg.output_points, cfg.surface_resolution)
    hit = _SURFACES.get(key)
    if hit is not None:
        return hit
    res = cfg.surface_resolution
    cells = int(2 * HALF_WIDTH) * res
    nodes = np.linspace(-HALF_WIDTH, HALF_WIDTH, cells + 1)
    uu, vv = (g.ravel() for g in np.meshgrid(nodes, nodes, indexing="ij"))
    f = np.empty((uu.size, 2))
    chunk = 2048  # bounds the (R, 4, output_points) temporaries of _evaluate
    for t in range(2):
        for c in range(0, uu.size, chunk):
            s = slice(c, c + chunk)
            f[s, t] = sched._evaluate(uu[s], vv[s], np.full(uu[s].size, t))
    f = f.reshape(cells + 1, cells + 1, 2)
    f00, f10, f01, f11 = f[:-1, :-1], f[1:, :-1], f[:-1, 1:], f[1:, 1:]
    idx = np.arange(cells)
    low = (idx % res) < res // 2
    main = (low[:, None] == low[None, :])  # (cells, cells): cut along a = b
    planes = np.empty((cells, cells, 2, 3, 2))
    # main cut: lower triangle a >= b, upper a < b
    m0 = (f00, f10 - f00, f11 - f10)
    m1 = (f00, f11 - f01, f01 - f00)
    # anti cut: lower triangle a + b <= 1, upper a + b > 1
    a0 = (f00, f10 - f00, f01 - f00)
    a1 = (f01 + f10 - f11, f11 - f01, f11 - f10)
    for t, (pm, pa) in enumerate(((m0, a0), (m1, a1))):
        for c in range(3):
            planes[:, :, t, c] = np.where(main[:, :, None], pm[c], pa[c])
    out = (planes.reshape(2 * cells * cells, 6), main.ravel())
    _SURFACES[key] = out
    return out


def _trapezoid(x1: Array, y1: Array, x2: Array, y2: Array) -> tuple[Array, Array]:
    """Area and first moment of the linear segment (x1, y1)-(x2, y2) over the x axis."""
    dx = x2 - x1
    area = 0.5 * dx * (y1 + y2)
    moment = dx * (y1 * (2.0 * x1 + x2) + y2 * (x1 + 2.0 * x2)) / 6.0
    return area, moment
