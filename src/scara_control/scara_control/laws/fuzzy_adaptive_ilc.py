"""Fuzzy adaptive ILC, the paper's law (Eq. 6-10): tau = tau_ff + Kp e + Kd de + u_k +
zeta gamma_k + D sat(y), y = de + Lambda e, zeta = [Phi sat(y)] (4x5), gamma_k(t) =
gamma_k-1(t) + alpha zeta^T y_k(t); Kp, Kd tuned by the fuzzy scheduler (Eq. 8, section
'fuzzy.*'); the backbone u_k+1 = u_k + c (Kp e_k + Kd de_k) of Eq. 6-7a. Parameters
'fuzzy_adaptive_ilc.*' (reading: src/scara_control/README.md).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from scara_common.config import param
from scara_control.fuzzy import FuzzyConfig
from scara_control.law_api import LawContext, LawSpec
from scara_control.laws.base import (Array, ControllerError, FeedbackLaw, check_lengths,
                                     q_filter)


@dataclass(frozen=True)
class AdaptiveConfig:
    """Adaptive ILC of Eq. 9-10 (reading in src/scara_control/README.md)."""

    enabled: bool = param(True, "adaptive term zeta gamma_k (Eq. 9-10) on/off")
    alpha: list[float] = param([82.0] * 5, "learning gain diag(alpha), 5 entries (Eq. 27)",
                               "", 0.0)
    lam: float = param(340.0, "Lambda of the generalised error y = de + Lambda e (Eq. 27)",
                       "1/s", 0.0)
    regressor: str = param("full", "Phi: 'bias' = Y(q, dq, 0) (Property 3) or 'full' = "
                           "Y(q, dq, ddq_d)", "", choices=("bias", "full"))
    regressor_at: str = param("reference", "evaluate Phi at the 'reference' (q_d, dq_d) or "
                              "the 'measured' state (slow)", "",
                              choices=("reference", "measured"))
    normalize: bool = param(True, "scale Phi's columns to unit peak norm along the path, "
                            "then Phi so that max lambda_max(Phi Phi^T) = 1")
    current_iteration: bool = param(
        False, "use gamma_k(t) = gamma_k-1(t) + alpha zeta^T y_k(t) in the same step (Eq. 9-10 "
        "literally); false: use gamma_k-1 and update at the iteration end")


@dataclass(frozen=True)
class RobustConfig:
    enabled: bool = param(True, "robust term D sat(y) (Eq. 9) on/off")
    d: list[float] = param([2.0] * 4, "D per joint", "N m", 0.0)
    sat_width: float = param(1.0, "boundary layer of sat(y) = clip(y / width, -1, 1)", "rad/s",
                             1e-9)


@dataclass(frozen=True)
class FuzzyAdaptiveIlcConfig:
    """'fuzzy_adaptive_ilc.*' (the scheduler's domains: 'fuzzy.*', FuzzyConfig)."""

    fuzzy_enabled: bool = param(True, "fuzzy gain tuning Kp = Kp0 + dKp (Eq. 8) on/off")
    shift: int = param(1, "learn u_k+1(n) from errors at sample n + shift (causal ZOH)", "",
                       0, 1)
    backbone: bool = param(True, "also learn u_k+1 = u_k + c (Kp e_k + Kd de_k) (Eq. 6-7a) "
                           "with the fuzzy-tuned Kp, Kd of Eq. 8")
    q_cutoff: float = param(26.6, "zero-phase Butterworth Q filter on the learned torques "
                            "(order 2, forward-backward); 0 = off", "Hz", 0.0)
    backbone_gain: float = param(0.2541, "scale c of the backbone's learning gains", "", 0.0)
    adaptive: AdaptiveConfig = field(default_factory=AdaptiveConfig)
    robust: RobustConfig = field(default_factory=RobustConfig)

    def __post_init__(self) -> None:
        check_lengths("fuzzy_adaptive_ilc", self, {"adaptive.alpha": 5, "robust.d": 4})


class FuzzyAdaptiveIlc(FeedbackLaw):
    """Eq. 8-10: tau = tau_ff + Kp e + Kd de + zeta gamma_k + D sat(y), y = de + Lambda e,
    zeta = [Phi sat(y)] (4x5), gamma_k(t) = gamma_k-1(t) + alpha zeta^T y_k(t)."""

    name = "fuzzy_adaptive_ilc"

    def __init__(self, ctx: LawContext, fuzzy: Any = None, fused: bool = True) -> None:
        """`fused` (default): the per-step law in plain floats when Phi is evaluated at the
        reference and gamma learnt at the iteration end (the defaults): the same law,
        summed in another order (tests hold it to the general path to 1e-12)."""
        super().__init__(ctx)
        config, nominal = self.config, ctx.nominal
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
        if config.backbone and config.q_cutoff > 0.0:  # scipy.signal's import and
            q_filter(self.tau_ff, config.q_cutoff, self.dt)  # the coefficients: now,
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
            if cfg.backbone:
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
        if cfg.backbone:  # Eq. 6: the learned torque tau_k of the previous iteration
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
        ilc = self.config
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
        s = self.config.shift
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


def make(ctx: LawContext) -> FuzzyAdaptiveIlc:
    """The law with its scheduler (section 'fuzzy') when fuzzy_enabled."""
    scheduler = None
    if ctx.config.fuzzy_enabled:
        from scara_control.fuzzy import FuzzyScheduler
        scheduler = FuzzyScheduler(ctx.sections["fuzzy"])
    return FuzzyAdaptiveIlc(ctx, scheduler)


SPEC = LawSpec("fuzzy_adaptive_ilc", FuzzyAdaptiveIlcConfig, "fuzzy_adaptive_ilc", make,
               "fuzzy adaptive ILC (Eq. 6-10), the paper's law", sections={"fuzzy": FuzzyConfig})
