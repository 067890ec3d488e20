"""scikit-fuzzy construction of the Section 3.2 scheduler: the oracle for tests and bench.

Built independently of `fuzzy.FuzzyScheduler`'s evaluator from the same data (RuleBase
tables, set shapes, domains): with the 'linear' mapping the sets are placed directly on
the physical universes (as a MATLAB FIS on the paper's ranges would be); with
'zero_centred' the system lives on [-3, 3] and the inputs/outputs are scaled here.
Not used on the 1 kHz path.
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
        self.sims = [self._build(j, cache) for j in range(4)]

    def _build(self, j: int, cache: bool) -> ctrl.ControlSystemSimulation:
        cfg = self.config
        if self.linear:
            lims = [(cfg.e_min[j], cfg.e_max[j]), (cfg.de_min[j], cfg.de_max[j]),
                    (cfg.kp_min, cfg.kp_max), (cfg.kd_min, cfg.kd_max)]
        else:
            lims = [(-3.0, 3.0)] * 4
        e = _input("e", *lims[0])
        de = _input("de", *lims[1])
        kp = _output("dkp", *lims[2], cfg.output_points)
        kd = _output("dkd", *lims[3], cfg.output_points)
        rules = []
        kp_rows = [r.split() for r in self.rules.kp]
        kd_rows = [r.split() for r in self.rules.kd]
        for i, a in enumerate(LABELS):
            for k, b in enumerate(LABELS):
                rules.append(ctrl.Rule(e[a] & de[b], kp[kp_rows[i][k]]))
                rules.append(ctrl.Rule(e[a] & de[b], kd[kd_rows[i][k]]))
        return ctrl.ControlSystemSimulation(ctrl.ControlSystem(rules), cache=cache)

    @staticmethod
    def _scale_in(x: float, lo: float, hi: float) -> float:
        x = min(max(x, lo), hi)
        return 3.0 * x / -lo if x < 0.0 else 3.0 * x / hi

    @staticmethod
    def _scale_out(y: float, lo: float, hi: float) -> float:
        return -lo * y / 3.0 if y < 0.0 else hi * y / 3.0

    def joint(self, j: int, e: float, de: float) -> tuple[float, float]:
        """(dKp, dKd) of joint j (0-based)."""
        cfg = self.config
        sim = self.sims[j]
        if not self.linear:
            e = self._scale_in(e, cfg.e_min[j], cfg.e_max[j])
            de = self._scale_in(de, cfg.de_min[j], cfg.de_max[j])
        sim.input["e"] = float(e)
        sim.input["de"] = float(de)
        sim.compute()
        kp, kd = float(sim.output["dkp"]), float(sim.output["dkd"])
        if not self.linear:
            kp = self._scale_out(kp, cfg.kp_min, cfg.kp_max)
            kd = self._scale_out(kd, cfg.kd_min, cfg.kd_max)
        return kp, kd

    def gains(self, e: np.ndarray, de: np.ndarray) -> GainCorrection:
        out = np.array([self.joint(j, e[j], de[j]) for j in range(4)])
        return GainCorrection(d_kp=out[:, 0], d_kd=out[:, 1])
