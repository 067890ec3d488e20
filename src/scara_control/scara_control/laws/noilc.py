"""Norm-optimal ILC (`noilc`, model-based, beyond the paper): u_k+1 = u_k + L e_k,
L = (G^T W G + w I)^-1 G^T W on the nominal model's lifted closed loop
(src/scara_control/README.md, 'Norm-optimal ILC'); parameters 'noilc.*'."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from scara_common.config import param
from scara_control.law_api import LawContext, LawSpec
from scara_control.laws.base import Array, ControllerError, LearnedTorqueLaw, check_lengths


@dataclass(frozen=True)
class NoilcConfig:
    """Norm-optimal ILC (`noilc`): u_k+1 = u_k + L e_k, L = (G^T W G + w I)^-1 G^T W on the
    nominal model's lifted closed loop (src/scara_control/README.md, 'Norm-optimal ILC')."""

    weights: list[float] = param([1.0] * 4, "W: weight of each joint's position error", "",
                                 0.0)
    w_rel: float = param(1.0e-4, "input weight w = w_rel * ||W^1/2 G||_2^2 (the rule for w)",
                         "", 1e-12, 1e6)
    subsamples: int = param(
        1, "m: the cost weights the nominal model's positions at t_n + j dt / m, j = 1..m "
        "(1 = the sampled-only law)", "", 1, 32)
    sample_weight: float = param(
        4.0, "weight of the sample rows (j = m) relative to the between-sample rows", "",
        1e-6, 1e6)
    supervisor: bool = param(True, "watch the run: roll back, raise w, stop learning")
    rise_factor: float = param(
        1.1, "supervisor: an iteration whose error score exceeds rise_factor x the best so "
        "far rolls the memory back to the best iteration's", "", 1.0, 100.0)
    w_raise: float = param(10.0, "supervisor: factor on w_rel at each rollback", "", 1.0,
                           1e6)
    max_raises: int = param(3, "supervisor: raises of w before learning stops", "", 0, 20)
    averaging: bool = param(
        True, "once the error score stops falling, learn with gain 1 / (j + 1) at the j-th "
        "iteration since: u becomes the iteration-domain mean of the one-shot updates, which "
        "averages out measurement noise")
    stall_ratio: float = param(
        0.99, "averaging starts at the first iteration whose error score exceeds "
        "stall_ratio x the previous iteration's", "", 0.0, 10.0)
    min_gain: float = param(0.05, "averaging: the learning gain's floor", "", 0.0, 1.0)

    def __post_init__(self) -> None:
        check_lengths("noilc", self, {"weights": 4})


class NormOptimalIlc(LearnedTorqueLaw):
    """Norm-optimal ILC on the PD loop: u_k+1(0..N-2) = u_k + L e_k(1..N-1) (+ c), with
    L = (G^T W G + w I)^-1 G^T W from the NOMINAL model's lifted loop (lifted.py), built
    once at construction; the update is one matrix-vector product per iteration.
    noilc.subsamples = m > 1: G has the positions at m times per interval and the cost
    weights the error between samples too (lifted.ContinuousDesign; needs reference.config).
    A supervisor (noilc.supervisor) watches the run: `events` lists what it did.
    noilc.averaging: once the error score stops falling, u_k+1 = u_k + beta_j (L e_k + c),
    beta_j = max(1 / (j + 1), min_gain): u is then the running mean over iterations of the
    one-shot updates u_k + L e_k + c, so non-repeating measurement noise in e_k averages
    out (variance / (j + 1)) instead of being copied into the next input."""

    name = "noilc"
    model_based = True

    def __init__(self, ctx: LawContext) -> None:
        import time

        from scara_control.gain_design import lifted_dense_positions, lifted_response
        from scara_control.lifted import (ContinuousDesign, SampledDesign, dense_weights,
                                          position_rows)

        super().__init__(ctx)
        nc, nominal, reference = self.config, ctx.nominal, ctx.reference
        t0 = time.perf_counter()
        if nc.subsamples == 1:
            g = position_rows(lifted_response(nominal, self.q_d, self.dq_d, self.ddq_d,
                                              self.kp0, self.kd0, self.dt))
            lifted_seconds = time.perf_counter() - t0
            self.design: Any = SampledDesign(g, np.array(nc.weights))
        else:
            g = lifted_dense_positions(nominal, self.q_d, self.dq_d, self.ddq_d, self.kp0,
                                       self.kd0, self.dt, nc.subsamples)
            z = self._between_sample_offset(reference, g, nc.subsamples)
            lifted_seconds = time.perf_counter() - t0
            self.design = ContinuousDesign(g, z, dense_weights(
                nc.weights, nc.sample_weight, nc.subsamples, self.samples - 1), nc.subsamples)
        self.w_rel = nc.w_rel
        self.gain = self.design.gain(self.w_rel)
        self.build_seconds = {"lifted_model": lifted_seconds,
                              "learning_gain": self.gain.build_seconds}
        self.events: list[dict[str, Any]] = []  # the supervisor's actions
        self.scores: list[float] = []  # error score of each finished iteration
        self.learning = True
        self._best: tuple[int, float, Array, Array] | None = None  # iteration, score, u, e
        self._raises = 0
        self.averaged = 0  # j: iterations learnt with the averaging gain (0: not started)
        self.learning_scale = 1.0  # beta of the last update

    def _between_sample_offset(self, reference: Any, g: Array, points: int) -> Array:
        """z: the nominal closed loop's error at the dense times minus the model's image
        of its sampled error (lifted.ContinuousDesign), from one dense run of the nominal
        model (no friction: smooth, one RK4 step per point) under tau_ff + PD."""
        from scara_control.hold_floor import dense_path, dense_run
        from scara_sim.plant import FrictionConfig, IntegratorConfig, Plant, PlantConfig

        path = getattr(reference, "config", None)
        if path is None:
            raise ControllerError("noilc.subsamples > 1 needs the reference's PathConfig "
                                  "(reference.config)")
        s = self.samples - 1
        qd = dense_path(path, self.nominal.kin, s, points)
        gap = float(np.max(np.abs(qd[:, -1] - self.q_d[1:])))
        if gap > 1e-9:
            raise ControllerError(f"noilc: the path evaluated at the samples is {gap:.3g} "
                                  "rad from the reference (another path or kinematics?)")
        plant = Plant(self.nominal, PlantConfig(
            friction=FrictionConfig(viscous=0.0, coulomb=0.0),
            integrator=IntegratorConfig(substeps=1, method="reduced")))
        xd = np.hstack([self.q_d, self.dq_d])
        kp, kd, ff = self.kp0, self.kd0, self.tau_ff
        run = dense_run(plant, xd[0], lambda n, x: ff[n] + kp * (xd[n, :4] - x[:4])
                        + kd * (xd[n, 4:] - x[4:]), s, self.dt, points)
        e0 = (qd - run.q).reshape(-1)
        e0_s = (qd[:, -1] - run.q[:, -1]).reshape(-1)
        n = 4 * s
        g_s = g.reshape(s, points, 4, n)[:, -1].reshape(n, n)
        z = e0 - g @ np.linalg.solve(g_s, e0_s)
        z.reshape(s, points, 4)[:, -1] = 0.0
        return z

    def _learn(self) -> None:
        e = np.where(self.observed[1:, None], self.e[1:], 0.0).reshape(-1)
        u = self.memory.get("u")
        k = self.memory.iterations + 1
        score = self.design.score(e)
        self.scores.append(score)
        self._average(k)
        if self.config.supervisor and not self._supervise(k, score, u, e):
            return
        if self.learning:
            self._step(u, e)

    def _average(self, k: int) -> None:
        """Sets learning_scale: 1 until the score stops falling, then 1 / (j + 1)."""
        nc = self.config
        if not nc.averaging:
            return
        if self.averaged == 0:
            if len(self.scores) < 2 or self.scores[-1] <= nc.stall_ratio * self.scores[-2]:
                return
            self.events.append({
                "iteration": k, "action": "average", "w": self.gain.w,
                "reason": (f"error score {np.degrees(self.scores[-1]):.3g} deg > "
                           f"{nc.stall_ratio:g} x the previous "
                           f"{np.degrees(self.scores[-2]):.3g} deg: learning gain "
                           f"1 / (j + 1) from here (floor {nc.min_gain:g})")})
        self.averaged += 1
        self.learning_scale = max(1.0 / (self.averaged + 1), nc.min_gain)

    def _step(self, u: Array, e: Array) -> None:
        du = self.gain.learning @ e
        if self.gain.offset is not None:
            du = du + self.gain.offset
        u[:-1] += self.learning_scale * du.reshape(-1, 4)

    def _supervise(self, k: int, score: float, u: Array, e: Array) -> bool:
        """True: learn from this iteration as usual. A score above rise_factor x the best
        rolls u back to the best iteration's and steps from its errors with w x w_raise;
        after max_raises such raises, learning stops on the best memory."""
        nc = self.config
        if not self.learning:
            return False
        best = self._best
        if best is None or score < best[1]:
            self._best = (k, score, u.copy(), e.copy())
            return True
        if score <= nc.rise_factor * best[1]:
            return True
        kb, sb, ub, eb = best
        reason = (f"error score {np.degrees(score):.3g} deg > {nc.rise_factor:g} x the best "
                  f"{np.degrees(sb):.3g} deg (iteration {kb})")
        u[:] = ub
        self.events.append({"iteration": k, "action": "rollback", "reason": reason,
                            "w": self.gain.w, "to_iteration": kb})
        if self._raises >= nc.max_raises:
            self.learning = False
            msg = (f"noilc: learning stopped at iteration {k}: {reason} after "
                   f"{self._raises} raises of w; keeping iteration {kb}'s memory")
            self.events.append({"iteration": k, "action": "stop_learning", "reason": msg,
                                "w": self.gain.w, "to_iteration": kb})
            return False
        self._raises += 1
        self.w_rel *= nc.w_raise
        self.gain = self.design.gain(self.w_rel)
        self.events.append({"iteration": k, "action": "raise_w", "reason": reason,
                            "w": self.gain.w, "w_rel": self.w_rel, "to_iteration": kb})
        self._step(u, eb)
        return False


SPEC = LawSpec("noilc", NoilcConfig, "noilc", NormOptimalIlc,
               "norm-optimal ILC on the nominal lifted loop (model-based)", model_based=True)
