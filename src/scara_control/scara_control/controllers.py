"""Control laws on a 1 ms zero-order hold: Figure 8's feedforward PD, D/PD-type ILC, the
open-closed-loop PD-ILC of Eq. 6-7 and the fuzzy adaptive ILC of Eq. 8-10.

Every controller shares one per-step protocol, used alike by the batch engine and the ROS
controller node:
    reset_iteration(); for n in 0..N-2: tau = command(n, q, dq); observe(N-1, q, dq);
    end_iteration()  (the learning update; `memory` carries it to the next iteration).
The reference is fixed at construction; `nominal` is the controller's own (lumped,
mismatched) model, used for the torque feedforward and the regressor Phi.
"""

from __future__ import annotations

import functools
from typing import Any

import numpy as np
from numpy.typing import NDArray

from scara_control.config import ControllerConfig, NominalExtras, check_controller_name
from scara_control.memory import ILCMemory

Array = NDArray[np.float64]


class ControllerError(ValueError):
    """A controller was used out of protocol (sample index, shapes)."""


class Controller:
    """Base: model torque feedforward (Figure 8) + PD feedback with gains Kp0, Kd0."""

    name = "feedforward_pd"
    model_based = False  # True: the nominal model includes nominal.ee_inertia

    def __init__(self, config: ControllerConfig, reference: Any, nominal: Any) -> None:
        self.config = config
        self.q_d = np.asarray(reference.q, dtype=float)
        self.dq_d = np.asarray(reference.dq, dtype=float)
        self.ddq_d = np.asarray(reference.ddq, dtype=float)
        self.samples = self.q_d.shape[0]
        self.dt = float(getattr(reference, "dt", 1e-3))
        if self.q_d.shape != (self.samples, 4) or self.dq_d.shape != self.q_d.shape:
            raise ControllerError(f"reference must have shape (N, 4), got {self.q_d.shape}")
        self.nominal = nominal
        self.kp0 = np.array(config.kp0, dtype=float)
        self.kd0 = np.array(config.kd0, dtype=float)
        if config.feedforward:  # omega_k(t) of Eq. 9 read as Figure 8's model feedforward
            self.tau_ff = np.array([nominal.inverse(q, dq, a) for q, dq, a in
                                    zip(self.q_d, self.dq_d, self.ddq_d)])
            if config.feedforward_sampling == "average":  # mean over [t_n, t_n+1]
                self.tau_ff[:-1] = 0.5 * (self.tau_ff[:-1] + self.tau_ff[1:])
        else:
            self.tau_ff = np.zeros((self.samples, 4))
        self.memory = ILCMemory.zeros(self.name, self.samples, self._memory_shapes())
        self.e = np.zeros((self.samples, 4))
        self.de = np.zeros((self.samples, 4))
        self.observed = np.zeros(self.samples, dtype=bool)

    # -- protocol -------------------------------------------------------------------------
    def _memory_shapes(self) -> dict[str, int]:
        return {}

    def reset_iteration(self) -> None:
        self.e[:] = 0.0
        self.de[:] = 0.0
        self.observed[:] = False

    def observe(self, n: int, q: Array, dq: Array) -> tuple[Array, Array]:
        """Record the errors e = q_d - q, de = dq_d - dq of sample n; returns them."""
        self._check_sample(n)
        e = self.q_d[n] - q
        de = self.dq_d[n] - dq
        self.e[n], self.de[n] = e, de
        self.observed[n] = True
        return e, de

    def _check_sample(self, n: int) -> None:
        if not 0 <= n < self.samples:
            raise ControllerError(f"sample {n} outside 0..{self.samples - 1}")

    def command(self, n: int, q: Array, dq: Array) -> Array:
        """Torque (4,) to hold over [t_n, t_n+1] from the measurement of sample n."""
        e, de = self.observe(n, q, dq)
        return self.tau_ff[n] + self._law(n, e, de)

    def end_iteration(self) -> None:
        self._learn()
        self.memory.iterations += 1

    # -- law ------------------------------------------------------------------------------
    def _law(self, n: int, e: Array, de: Array) -> Array:
        return self.kp0 * e + self.kd0 * de

    def _learn(self) -> None:
        pass

    def loop_gains(self, n: int) -> tuple[Array, Array]:
        """Linear feedback gains (4x4 Kp, Kd) the law applies at sample n (stability)."""
        return np.diag(self.kp0), np.diag(self.kd0)

    def gain_corners(self) -> tuple[tuple[float, float], ...]:
        """Additive (dKp, dKd) extremes of gain scheduling (none here)."""
        return ((0.0, 0.0),)

    def _shifted(self, a: Array) -> tuple[slice, Array]:
        """(target samples, errors at n + shift) for the learning update."""
        s = self.config.ilc.shift
        valid = self.observed[s:] & self.observed[:self.samples - s]
        src = np.where(valid[:, None], a[s:], 0.0)
        return slice(0, self.samples - s), src


class FeedforwardPD(Controller):
    """Figure 8: tau = tau_ff(q_d, dq_d, ddq_d) + Kp0 e + Kd0 de, no learning."""

    name = "feedforward_pd"


class DTypeIlc(Controller):
    """D-type ILC on the feedback loop: u_k+1(n) = u_k(n) + Gd de_k(n + shift)."""

    name = "d_ilc"

    def _memory_shapes(self) -> dict[str, int]:
        return {"u": 4}

    def _law(self, n: int, e: Array, de: Array) -> Array:
        return self.kp0 * e + self.kd0 * de + self.memory.get("u")[n]

    def _learn(self) -> None:
        tgt, de = self._shifted(self.de)
        self.memory.get("u")[tgt] += np.array(self.config.ilc.d_gamma_d) * de


class PDTypeIlc(DTypeIlc):
    """PD-type ILC: u_k+1(n) = u_k(n) + Gp e_k(n + shift) + Gd de_k(n + shift)."""

    name = "pd_ilc"

    def _learn(self) -> None:
        ilc = self.config.ilc
        tgt, e = self._shifted(self.e)
        _, de = self._shifted(self.de)
        self.memory.get("u")[tgt] += np.array(ilc.pd_gamma_p) * e + np.array(ilc.pd_gamma_d) * de


class OpenClosedPDIlc(DTypeIlc):
    """Eq. 6-7: tau_k+1 = u_k+1 + (1-alpha) Kp e_k+1 + (1-beta) Kd de_k+1 (tau_back), with
    u_k+1 = u_k + c (Kp e_k + Kd de_k) (tau_fore, previous iteration's errors, shifted;
    c = ilc.ocl_gain)."""

    name = "ocl_pd_ilc"

    def _law(self, n: int, e: Array, de: Array) -> Array:
        ilc = self.config.ilc
        return ((1.0 - ilc.ocl_alpha) * self.kp0 * e + (1.0 - ilc.ocl_beta) * self.kd0 * de
                + self.memory.get("u")[n])

    def _learn(self) -> None:
        tgt, e = self._shifted(self.e)
        _, de = self._shifted(self.de)
        c = self.config.ilc.ocl_gain  # learning-gain scale (README, 'Learning gains')
        self.memory.get("u")[tgt] += c * (self.kp0 * e + self.kd0 * de)

    def loop_gains(self, n: int) -> tuple[Array, Array]:
        ilc = self.config.ilc
        return (np.diag((1.0 - ilc.ocl_alpha) * self.kp0),
                np.diag((1.0 - ilc.ocl_beta) * self.kd0))


class NormOptimalIlc(DTypeIlc):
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

    def __init__(self, config: ControllerConfig, reference: Any, nominal: Any) -> None:
        import time

        from scara_control.gain_design import lifted_dense_positions, lifted_response
        from scara_control.lifted import (ContinuousDesign, SampledDesign, dense_weights,
                                          position_rows)

        super().__init__(config, reference, nominal)
        nc = config.noilc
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
        if self.config.noilc.supervisor and not self._supervise(k, score, u, e):
            return
        if self.learning:
            self._step(u, e)

    def _average(self, k: int) -> None:
        """Sets learning_scale: 1 until the score stops falling, then 1 / (j + 1)."""
        nc = self.config.noilc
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
        nc = self.config.noilc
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


class FuzzyAdaptiveIlc(Controller):
    """Eq. 8-10: tau = tau_ff + Kp e + Kd de + zeta gamma_k + D sat(y), y = de + Lambda e,
    zeta = [Phi sat(y)] (4x5), gamma_k(t) = gamma_k-1(t) + alpha zeta^T y_k(t)."""

    name = "fuzzy_adaptive_ilc"

    def __init__(self, config: ControllerConfig, reference: Any, nominal: Any,
                 fuzzy: Any = None, fused: bool = True) -> None:
        """`fused` (default): the per-step law in plain floats when Phi is evaluated at the
        reference and gamma learnt at the iteration end (the defaults): the same law,
        summed in another order (tests hold it to the general path to 1e-12)."""
        super().__init__(config, reference, nominal)
        if config.fuzzy_enabled and fuzzy is None:
            raise ControllerError("fuzzy_enabled needs a FuzzyScheduler")
        self.fuzzy = fuzzy if config.fuzzy_enabled else None
        ad, rb = config.adaptive, config.robust
        self.alpha = np.array(ad.alpha, dtype=float)
        self.lam = ad.lam
        self.d = np.array(rb.d, dtype=float)
        self.width = rb.sat_width
        acc = self.ddq_d if ad.regressor == "full" else np.zeros_like(self.ddq_d)
        phi_ref = np.array([nominal.regressor(q, dq, a) for q, dq, a in
                            zip(self.q_d, self.dq_d, acc)])  # (N, 4, 4), Property 3
        self.scale = np.ones(4)
        if ad.normalize:  # unit peak norm per column, then peak lambda_max(Phi Phi^T) = 1
            peak = np.max(np.linalg.norm(phi_ref, axis=1), axis=0)
            self.scale = np.where(peak > 1e-12, peak, 1.0)
            unit = phi_ref / self.scale
            self.scale = self.scale * np.sqrt(np.max(np.linalg.eigvalsh(
                np.einsum("nij,nkj->nik", unit, unit))))
        self.phi = phi_ref / self.scale
        self._acc = acc
        self._zeta = np.zeros((self.samples, 4, 5))  # zeta = [Phi sat(y)] per sample;
        self._zeta[:, :, :4] = self.phi  # the command fills the sat(y) column in place
        self.gamma_new = np.zeros((self.samples, 5))
        self.kp_used = np.tile(self.kp0, (self.samples, 1))  # fuzzy-tuned gains (Eq. 8)
        self.kd_used = np.tile(self.kd0, (self.samples, 1))
        ad = config.adaptive
        self.fused = fused and ad.regressor_at == "reference" and not ad.current_iteration
        self._qd, self._dqd = self.q_d.tolist(), self.dq_d.tolist()
        self._floats = (self.kp0.tolist(), self.kd0.tolist(), float(self.lam),
                        1.0 / float(self.width),
                        self.d.tolist() if config.robust.enabled else [0.0] * 4)
        self._base: list[list[float]] = []
        self._g4: list[float] = []
        self._prepare()
        if config.ilc.backbone and config.ilc.q_cutoff > 0.0:  # scipy.signal's import and
            q_filter(self.tau_ff, config.ilc.q_cutoff, self.dt)  # the coefficients: now,
            # not in the first learning step (0.5-0.9 s between a cell's first two runs)

    def _memory_shapes(self) -> dict[str, int]:
        return {"gamma": 5, "u": 4}

    def reset_iteration(self) -> None:
        super().reset_iteration()
        self.gamma_new[:] = self.memory.get("gamma")
        self._prepare()

    def _prepare(self) -> None:
        """Fused law: what this iteration's memory adds at each sample (Eq. 6, 9)."""
        if self.fused:
            cfg = self.config
            base = self.tau_ff.copy()
            if cfg.ilc.backbone:
                base += self.memory.get("u")
            gamma = self.memory.get("gamma")
            if cfg.adaptive.enabled:  # zeta gamma = Phi gamma[:4] + sat(y) gamma[4]
                base += np.einsum("nij,nj->ni", self.phi, gamma[:, :4])
            self._base = base.tolist()
            self._g4 = (gamma[:, 4] if cfg.adaptive.enabled else np.zeros(self.samples)
                        ).tolist()

    def command(self, n: int, q: Array, dq: Array) -> Array:
        if not self.fused:
            return super().command(n, q, dq)
        self._check_sample(n)
        ql = q.tolist() if isinstance(q, np.ndarray) else [float(v) for v in q]
        dql = dq.tolist() if isinstance(dq, np.ndarray) else [float(v) for v in dq]
        qd, dqd = self._qd[n], self._dqd[n]
        e = [qd[0] - ql[0], qd[1] - ql[1], qd[2] - ql[2], qd[3] - ql[3]]
        de = [dqd[0] - dql[0], dqd[1] - dql[1], dqd[2] - dql[2], dqd[3] - dql[3]]
        self.e[n], self.de[n] = e, de
        self.observed[n] = True
        kp, kd, lam, inv_w, d = self._floats
        if self.fuzzy is not None:  # Eq. 8
            if self.fuzzy.table is not None:
                dkp, dkd = self.fuzzy.surface_lists(e, de)
            else:
                corr = self.fuzzy.gains(np.array(e), np.array(de))
                dkp, dkd = corr.d_kp.tolist(), corr.d_kd.tolist()
            kp = [kp[j] + dkp[j] for j in range(4)]
            kd = [kd[j] + dkd[j] for j in range(4)]
            self.kp_used[n], self.kd_used[n] = kp, kd
        base, g4 = self._base[n], self._g4[n]
        tau = [0.0] * 4
        for j in range(4):  # Eq. 6 + 9: Kp e + Kd de + u + zeta gamma + D sat(y)
            s = (de[j] + lam * e[j]) * inv_w
            s = -1.0 if s < -1.0 else (1.0 if s > 1.0 else s)
            tau[j] = base[j] + kp[j] * e[j] + kd[j] * de[j] + s * (g4 + d[j])
        return np.array(tau)

    def _phi(self, n: int, e: Array, de: Array) -> Array:
        if self.config.adaptive.regressor_at == "reference":
            return self.phi[n]
        q, dq = self.q_d[n] - e, self.dq_d[n] - de
        return self.nominal.regressor(q, dq, self._acc[n]) / self.scale

    def _law(self, n: int, e: Array, de: Array) -> Array:
        cfg = self.config
        if self.fuzzy is not None:  # Eq. 8
            corr = self.fuzzy.gains(e, de)
            kp, kd = self.kp0 + corr.d_kp, self.kd0 + corr.d_kd
            self.kp_used[n], self.kd_used[n] = kp, kd
        else:  # kp_used, kd_used keep Kp0, Kd0 from construction
            kp, kd = self.kp0, self.kd0
        tau = kp * e + kd * de
        if cfg.ilc.backbone:  # Eq. 6: the learned torque tau_k of the previous iteration
            tau += self.memory.get("u")[n]
        y = de + self.lam * e
        sat = np.minimum(np.maximum(y / self.width, -1.0), 1.0)
        if cfg.adaptive.enabled:
            zeta = self._zeta[n]
            if cfg.adaptive.regressor_at != "reference":
                zeta[:, :4] = self._phi(n, e, de)
            zeta[:, 4] = sat
            if cfg.adaptive.current_iteration:  # Eq. 10 in the same step
                g = self.memory.get("gamma")[n] + self.alpha * (zeta.T @ y)
                self.gamma_new[n] = g
            else:  # gamma_k-1; Eq. 10's update at the iteration end (_learn)
                g = self.memory.get("gamma")[n]
            tau += zeta @ g
        if cfg.robust.enabled:
            tau += self.d * sat
        return tau

    def _learn(self) -> None:
        ilc = self.config.ilc
        if ilc.backbone:  # Eq. 6-7a: u_k+1(n) = u_k(n) + c (Kp e_k + Kd de_k)(n + shift)
            tgt, e = self._shifted(self.e)
            _, de = self._shifted(self.de)
            s = ilc.shift
            kp, kd = self.kp_used[s:], self.kd_used[s:]
            u = self.memory.get("u")
            u[tgt] += ilc.backbone_gain * (kp * e + kd * de)
            if ilc.q_cutoff > 0.0:
                u[:] = q_filter(u, ilc.q_cutoff, self.dt)
        if not self.config.adaptive.enabled:
            return
        gamma = self.memory.get("gamma")
        if self.config.adaptive.current_iteration:
            gamma[:] = self.gamma_new
            return
        # deferred: gamma_k(n) = gamma_k-1(n) + alpha zeta(n)^T y(n + shift); the shift is
        # applied to y, zeta stays at the sample whose command it multiplies
        s = self.config.ilc.shift
        y = self.de + self.lam * self.e
        tgt, y_s = self._shifted(y)
        m = self.samples - s
        commanded = self.observed[:m]
        zeta = self._zeta[:m].copy()
        zeta[:, :, 4] = np.minimum(np.maximum(y[:m] / self.width, -1.0), 1.0)
        if self.config.adaptive.regressor_at != "reference":
            for i in np.flatnonzero(commanded):
                zeta[i, :, :4] = self._phi(i, self.e[i], self.de[i])
        zeta_y = np.where(commanded[:, None],
                          np.matmul(zeta.transpose(0, 2, 1), y_s[:, :, None])[:, :, 0], 0.0)
        gamma[tgt] += self.alpha * zeta_y

    def loop_gains(self, n: int) -> tuple[Array, Array]:
        """PD gains plus the linear parts of the current-iteration adaptive term
        (alpha Phi Phi^T on y) and of the robust term (D / width on y)."""
        extra = np.zeros((4, 4))
        ad = self.config.adaptive
        if ad.enabled and ad.current_iteration:
            p = self.phi[n]
            extra += p @ np.diag(self.alpha[:4]) @ p.T
        if self.config.robust.enabled:
            extra += np.diag(self.d / self.width)
        return np.diag(self.kp0) + self.lam * extra, np.diag(self.kd0) + extra

    def gain_corners(self) -> tuple[tuple[float, float], ...]:
        if self.fuzzy is None:
            return ((0.0, 0.0),)
        f = self.fuzzy.config
        return tuple((p, d) for p in (f.kp_min, f.kp_max) for d in (f.kd_min, f.kd_max))


def q_filter(u: Array, cutoff: float, dt: float) -> Array:
    """Zero-phase low-pass (2nd-order Butterworth, forward-backward) along time."""
    from scipy.signal import sosfiltfilt
    return sosfiltfilt(_butter_sos(float(cutoff), float(dt)), u, axis=0, padtype="odd")


@functools.lru_cache(maxsize=16)
def _butter_sos(cutoff: float, dt: float) -> Array:
    """The Q filter's coefficients, computed once per (cutoff, dt)."""
    from scipy.signal import butter
    return butter(2, cutoff, fs=1.0 / dt, output="sos")  # (sosfiltfilt needs it writable)


CONTROLLERS: dict[str, type[Controller]] = {
    c.name: c for c in (FuzzyAdaptiveIlc, DTypeIlc, PDTypeIlc, OpenClosedPDIlc,
                        NormOptimalIlc, FeedforwardPD)}


def nominal_model(name: str, params: Any, extras: NominalExtras | None = None) -> Any:
    """The controller's own model for law `name`: Eq. 2-3 (LumpedDynamics) with the
    paper's parameters; a model-based law (noilc) adds nominal.ee_inertia."""
    from scara_sim.lumped import LumpedDynamics

    cls = CONTROLLERS[check_controller_name(name)]
    inertia = (extras or NominalExtras()).ee_inertia if cls.model_based else 0.0
    return LumpedDynamics(params, ee_inertia=inertia)


def make_controller(config: ControllerConfig, reference: Any, nominal: Any,
                    fuzzy_config: Any = None) -> Controller:
    """The controller named by config.name (an unknown name lists the valid ones)."""
    cls = CONTROLLERS[check_controller_name(config.name)]
    if cls is FuzzyAdaptiveIlc:
        scheduler = None
        if config.fuzzy_enabled:
            from scara_control.fuzzy import FuzzyScheduler
            scheduler = FuzzyScheduler(fuzzy_config)
        return FuzzyAdaptiveIlc(config, reference, nominal, scheduler)
    return cls(config, reference, nominal)
