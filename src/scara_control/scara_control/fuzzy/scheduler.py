"""Fuzzy gain scheduler of Section 3.2 (Eq. 8): Kp = Kp0 + dKp, Kd = Kd0 + dKd.

Per joint the inputs are the errors e = q_d - q and de = dq_d - dq, mapped onto the fuzzy
domain [-3, 3] (rules.py); the outputs come from the exact inference (inference.py) or
from the precomputed surface (surface.py), per `FuzzyConfig.evaluation`, and are mapped
back to the physical gain ranges.
"""

from __future__ import annotations

from math import isfinite

import numpy as np

from scara_control.fuzzy.inference import MamdaniInference
from scara_control.fuzzy.rules import (HALF_WIDTH, N_JOINTS, Array, DomainMapping, Evaluation,
                                       FuzzyConfig, FuzzyInputError, FuzzySets, GainCorrection,
                                       OutsidePolicy, RuleBase, from_fuzzy, to_fuzzy)
from scara_control.fuzzy.surface import SurfaceTable, surface_table


class FuzzyScheduler:
    """Evaluator of a RuleBase on FuzzySets with the domains of a FuzzyConfig.

    Holds no state that changes after construction: the shared surface table is read-only.
    """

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
        self.inference = MamdaniInference(self.rules, self.sets, cfg.output_points)
        self.evaluation = Evaluation(cfg.evaluation)
        self.table: SurfaceTable | None = None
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
        y = self.inference.evaluate(uu, vv, table)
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
            if self.table is not None:
                y = self.table.at(u, v)[:, t]
            else:  # in chunks: evaluate's temporaries are (R, 4, output_points)
                y = np.concatenate([self.inference.evaluate(u[c:c + 2048], v[c:c + 2048],
                                                            np.full(u[c:c + 2048].size, t))
                                    for c in range(0, max(n, 1), 2048)])
            res.append(from_fuzzy(y, lo, hi, self.mapping).reshape(shape))
        return res[0], res[1]

    # -- surface evaluation ---------------------------------------------------------------
    def _setup_surface(self) -> None:
        """Per-joint affine maps physical input -> grid units and output maps, as floats."""
        cfg = self.config
        res = cfg.surface_resolution
        self._cells = int(2 * HALF_WIDTH) * res  # grid intervals per axis
        lo = np.concatenate((self._e_lo, self._de_lo))
        hi = np.concatenate((self._e_hi, self._de_hi))
        if self.mapping is DomainMapping.LINEAR:  # grid units g = (to_fuzzy(x) + 3) res
            in_neg = in_pos = 2.0 * HALF_WIDTH * res / (hi - lo)
            in_off = -lo * in_neg
        else:
            in_neg = HALF_WIDTH * res / -lo
            in_pos = HALF_WIDTH * res / hi
            in_off = np.full(2 * N_JOINTS, HALF_WIDTH * res)
        out_lo = np.array([cfg.kp_min, cfg.kd_min])
        out_hi = np.array([cfg.kp_max, cfg.kd_max])
        if self.mapping is DomainMapping.LINEAR:  # from_fuzzy as out = y s + c
            out_neg = out_pos = (out_hi - out_lo) / (2.0 * HALF_WIDTH)
            out_off = 0.5 * (out_lo + out_hi)
        else:
            out_neg = -out_lo / HALF_WIDTH
            out_pos = out_hi / HALF_WIDTH
            out_off = np.zeros_like(out_lo)
        # plain floats: (slope below 0, slope above 0, offset) per output (dKp, dKd)
        self._py_maps = (in_neg.tolist(), in_pos.tolist(), in_off.tolist(),
                         tuple((float(out_neg[t]), float(out_pos[t]), float(out_off[t]))
                               for t in (0, 1)))
        if self.evaluation is Evaluation.SURFACE:
            self.table = surface_table(self.inference, res)
            self._py_tables = (memoryview(self.table.planes.ravel()),
                               memoryview(self.table.main))

    def _surface_gains(self, e: Array, de: Array) -> GainCorrection:
        """`gains` by the surface (checks, then `surface_lists`)."""
        xe = np.asarray(e, dtype=np.float64)
        xd = np.asarray(de, dtype=np.float64)
        if xe.shape != (N_JOINTS,) or xd.shape != (N_JOINTS,):
            self._check(e, "e")
            self._check(de, "de")
        kp, kd = self.surface_lists(xe.tolist(), xd.tolist())
        return GainCorrection(d_kp=np.array(kp), d_kd=np.array(kd))

    def surface_lists(self, le: list[float], ld: list[float]) -> tuple[list[float],
                                                                          list[float]]:
        """dKp, dKd of 4 joints by the surface, in plain floats from plain floats (four
        joints are too few for numpy's per-call overhead; the same interpolation as
        `SurfaceTable.at`, which the tests compare it with). Needs evaluation 'surface';
        refuses non-finite input, and input outside the domain under outside 'raise'."""
        if not all(map(isfinite, le + ld)):
            self._check(np.array(le), "e")
            self._check(np.array(ld), "de")
        if self.outside is OutsidePolicy.RAISE:
            self._fuzzify(np.array(le), self._e_lo, self._e_hi, "e")
            self._fuzzify(np.array(ld), self._de_lo, self._de_hi, "de")
        neg, pos, off, ((kp_neg, kp_pos, kp_off), (kd_neg, kd_pos, kd_off)) = self._py_maps
        planes, main = self._py_tables
        n_cells = self._cells
        cells = float(n_cells)
        top = n_cells - 1
        kp, kd = [0.0] * N_JOINTS, [0.0] * N_JOINTS
        for j in range(N_JOINTS):
            x, w = le[j], ld[j]
            gu = x * (neg[j] if x < 0.0 else pos[j]) + off[j]
            gv = w * (neg[j + 4] if w < 0.0 else pos[j + 4]) + off[j + 4]
            gu = 0.0 if gu < 0.0 else (cells if gu > cells else gu)  # saturate
            gv = 0.0 if gv < 0.0 else (cells if gv > cells else gv)
            iu, iv = int(gu), int(gv)
            iu, iv = (top if iu > top else iu), (top if iv > top else iv)
            a, b = gu - iu, gv - iv
            c = iu * n_cells + iv
            k = 6 * (2 * c + ((b > a) if main[c] else (a + b > 1.0)))
            yp = planes[k] + a * planes[k + 2] + b * planes[k + 4]
            yd = planes[k + 1] + a * planes[k + 3] + b * planes[k + 5]
            kp[j] = yp * (kp_neg if yp < 0.0 else kp_pos) + kp_off
            kd[j] = yd * (kd_neg if yd < 0.0 else kd_pos) + kd_off
        return kp, kd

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
