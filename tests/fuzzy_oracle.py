"""scikit-fuzzy construction of the Section 3.2 scheduler: the oracle for tests and bench.

Built independently of `fuzzy.FuzzyScheduler`'s evaluator from the same data (RuleBase
tables, set shapes, domains): with the 'linear' mapping the sets are placed directly on
the physical universes (as a MATLAB FIS on the paper's ranges would be); with
'zero_centred' the system lives on [-3, 3] and the inputs/outputs are scaled here.
Test support only (tests/, scripts/bench_fuzzy.py): not part of the runtime package.
"""

from __future__ import annotations

import numpy as np
import skfuzzy as fuzz
from skfuzzy import control as ctrl

from scara_control.fuzzy import LABELS, FuzzyConfig, GainCorrection, RuleBase

INPUT_POINTS_PER_SET = 100  # antecedent universe: 6 * 100 + 1 samples (breakpoints on it)


def _points(lo: float, hi: float) -> tuple[np.ndarray, float]:
    return np.linspace(lo, hi, 6 * INPUT_POINTS_PER_SET + 1), (hi - lo) / 6.0


def _input(name: str, lo: float, hi: float) -> ctrl.Antecedent:
    universe, s = _points(lo, hi)
    var = ctrl.Antecedent(universe, name)
    for k, label in enumerate(LABELS):
        c = lo + k * s
        var[label] = fuzz.trimf(universe, [c - s, c, c + s])
    return var


def _output(name: str, lo: float, hi: float, points: int) -> ctrl.Consequent:
    universe = np.linspace(lo, hi, points)
    s = (hi - lo) / 6.0
    var = ctrl.Consequent(universe, name, defuzzify_method="centroid")
    for k, label in enumerate(LABELS):
        c = lo + k * s
        if k == 0:
            var[label] = fuzz.zmf(universe, lo, lo + s)
        elif k == 6:
            var[label] = fuzz.smf(universe, hi - s, hi)
        else:
            var[label] = fuzz.trimf(universe, [c - s, c, c + s])
    return var


class OracleScheduler:
    """Same interface as FuzzyScheduler.gains, evaluated by ControlSystemSimulation."""

    def __init__(self, config: FuzzyConfig | None = None, rules: RuleBase | None = None,
                 cache: bool = False) -> None:
        self.config = FuzzyConfig() if config is None else config
        self.rules = RuleBase() if rules is None else rules
        self.linear = self.config.mapping == "linear"
        self.cache = cache
        self._systems: dict[tuple, ctrl.ControlSystem] = {}  # shared by equal domains
        self.sims = [self._build(j, cache) for j in range(4)]  # scalar inputs
        self._array_sims: dict[int, ctrl.ControlSystemSimulation] = {}

    def _build(self, j: int, cache: bool) -> ctrl.ControlSystemSimulation:
        cfg = self.config
        if self.linear:
            lims = [(cfg.e_min[j], cfg.e_max[j]), (cfg.de_min[j], cfg.de_max[j]),
                    (cfg.kp_min, cfg.kp_max), (cfg.kd_min, cfg.kd_max)]
        else:
            lims = [(-3.0, 3.0)] * 4
        key = tuple(lims)
        if key not in self._systems:
            e = _input("e", *lims[0])
            de = _input("de", *lims[1])
            kp = _output("dkp", *lims[2], cfg.output_points)
            kd = _output("dkd", *lims[3], cfg.output_points)
            rules = []
            kp_rows = [r.split() for r in self.rules.kp]
            kd_rows = [r.split() for r in self.rules.kd]
            for i, a in enumerate(LABELS):
                for k, b in enumerate(LABELS):  # one rule, two consequents (Tables 2 and 3)
                    rules.append(ctrl.Rule(e[a] & de[b], [kp[kp_rows[i][k]],
                                                          kd[kd_rows[i][k]]]))
            self._systems[key] = ctrl.ControlSystem(rules)
        return ctrl.ControlSystemSimulation(self._systems[key], cache=cache)

    @staticmethod
    def _scale_in(x: np.ndarray, lo: float, hi: float) -> np.ndarray:
        x = np.clip(np.asarray(x, dtype=np.float64), lo, hi)
        return np.where(x < 0.0, 3.0 * x / -lo, 3.0 * x / hi)

    @staticmethod
    def _scale_out(y: np.ndarray, lo: float, hi: float) -> np.ndarray:
        y = np.asarray(y, dtype=np.float64)
        return np.where(y < 0.0, -lo * y / 3.0, hi * y / 3.0)

    def joint(self, j: int, e: float | np.ndarray,
              de: float | np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(dKp, dKd) of joint j (0-based) for scalar or same-shape array inputs."""
        cfg = self.config
        sim = self.sims[j]
        e = np.asarray(e, dtype=np.float64)
        de = np.asarray(de, dtype=np.float64)
        shape = np.broadcast_shapes(e.shape, de.shape)
        e, de = np.broadcast_to(e, shape).ravel(), np.broadcast_to(de, shape).ravel()
        if not self.linear:
            e = self._scale_in(e, cfg.e_min[j], cfg.e_max[j])
            de = self._scale_in(de, cfg.de_min[j], cfg.de_max[j])
        if e.size == 1:
            sim.input["e"], sim.input["de"] = float(e[0]), float(de[0])
        else:  # skfuzzy resets a simulation that switches between array and scalar inputs
            if j not in self._array_sims:
                self._array_sims[j] = self._build(j, False)
            sim = self._array_sims[j]
            sim.input["e"], sim.input["de"] = e, de
        sim.compute()
        kp = np.asarray(sim.output["dkp"], dtype=np.float64)
        kd = np.asarray(sim.output["dkd"], dtype=np.float64)
        if not self.linear:
            kp = self._scale_out(kp, cfg.kp_min, cfg.kp_max)
            kd = self._scale_out(kd, cfg.kd_min, cfg.kd_max)
        return kp.reshape(shape), kd.reshape(shape)

    def gains(self, e: np.ndarray, de: np.ndarray) -> GainCorrection:
        """dKp, dKd (4,) as FuzzyScheduler.gains, one ControlSystemSimulation per joint."""
        out = np.array([[float(v) for v in self.joint(j, e[j], de[j])] for j in range(4)])
        return GainCorrection(d_kp=out[:, 0], d_kd=out[:, 1])
