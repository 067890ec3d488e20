"""Exact Mamdani inference of the rule base on the fuzzy domain (Section 3.2).

AND = min, rule aggregation = max, clipping implication, centroid defuzzification. The
aggregated output set is represented as piecewise linear on the output universe
(`output_points` samples of [-3, 3]) refined by the points where each clipped set meets
its clipping level, and its centroid is integrated exactly for that piecewise-linear
function. This is the discretisation scikit-fuzzy's ControlSystem uses, so the test oracle
(tests/fuzzy_oracle.py) agrees to rounding; it converges to the continuous centroid as
`output_points` grows.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from scara_control.fuzzy.rules import HALF_WIDTH, N_SETS, FuzzySets, RuleBase

Array = NDArray[np.float64]


class MamdaniInference:
    """Crisp fuzzy-domain outputs of a RuleBase on FuzzySets (immutable after construction)."""

    def __init__(self, rules: RuleBase, sets: FuzzySets, output_points: int) -> None:
        self.rules, self.sets, self.output_points = rules, sets, output_points
        self._tables = rules.index_tables()  # (2, 7, 7)
        self._grid = np.linspace(-HALF_WIDTH, HALF_WIDTH, output_points)
        self._grid_mf = sets.output_memberships(self._grid).T.copy()  # (7, M)
        m_edge = (output_points - 1) // 6 + 1  # samples on [-3, -2] and on [2, 3]
        self._z_x = self._grid[:m_edge][::-1].copy()  # Z set: increasing values on reverse
        self._z_mf = self._grid_mf[0, :m_edge][::-1].copy()
        self._s_x = self._grid[-m_edge:].copy()
        self._s_mf = self._grid_mf[-1, -m_edge:].copy()
        self._di = np.array([0, 0, 1, 1])
        self._dj = np.array([0, 1, 0, 1])
        self._block = 4.0 * HALF_WIDTH  # separates the sets' samples in one interp table
        self._cat_x = np.concatenate([self._grid + self._block * q for q in range(N_SETS)])
        self._cat_mf = self._grid_mf.ravel()
        self._step = 2.0 * HALF_WIDTH / (output_points - 1)
        # Trapezoid weights: area = agg @ w_area, first moment = agg @ w_moment.
        x, dx = self._grid, np.diff(self._grid)
        self._w_area = np.zeros_like(x)
        self._w_area[:-1] += 0.5 * dx
        self._w_area[1:] += 0.5 * dx
        self._w_moment = np.zeros_like(x)
        self._w_moment[:-1] += dx * (2.0 * x[:-1] + x[1:]) / 6.0
        self._w_moment[1:] += dx * (x[:-1] + 2.0 * x[1:]) / 6.0

    def evaluate(self, u: Array, v: Array, table: NDArray[np.int64]) -> Array:
        """Crisp fuzzy-domain outputs (R,) for fuzzy inputs u, v (R,) in [-3, 3] and the
        table index (R,) (0: dKp, 1: dKd).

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


def _trapezoid(x1: Array, y1: Array, x2: Array, y2: Array) -> tuple[Array, Array]:
    """Area and first moment of the linear segment (x1, y1)-(x2, y2) over the x axis."""
    dx = x2 - x1
    area = 0.5 * dx * (y1 + y2)
    moment = dx * (y1 * (2.0 * x1 + x2) + y2 * (x1 + 2.0 * x2)) / 6.0
    return area, moment
