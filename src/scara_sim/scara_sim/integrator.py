"""The plant's integrators over one zero-order-hold interval, on a second-order state
(q, v) with qdot = v, vdot = f(v, q): classical RK4 in fixed sub-steps, and the Cash-Karp
5(4) embedded pair with step-size control (the default), with their dense output.

Why Cash-Karp 5(4): the torque changes at every hold interval, so a first-same-as-last pair
(Dormand-Prince, Tsitouras: 7 stages) cannot reuse its last stage in the next interval and
costs 7 evaluations per interval; Cash-Karp's 6 stages cost 6 (measured on the default path:
8.1 against 9.0 evaluations per interval at the same error). The error norm is the max over
the actuated joints of |e_theta| / tol_theta and |e_dtheta| / tol_dtheta (the plant's target
is stated in those). A step whose stage velocities touch the Coulomb term's transition band
(|dtheta| < FRICTION_BAND v_s) must also move the velocity by at most BAND_STEP v_s: a
step across the tanh there can fool the embedded estimate (both orders miss the same
transient; seen as 5e-9 rad/s errors under an estimate of 1e-10).

The C++ step (src/scara_step/scara_step.cpp) repeats `ck45_second_order` and `hermite`
operation for operation; tests hold them equal.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Callable

import numpy as np

from scara_sim.model_api import Array, StateError

if TYPE_CHECKING:
    from scara_sim.plant_config import FrictionConfig, IntegratorConfig

# Cash-Karp 5(4) (Cash & Karp 1990): stage coefficients, 5th-order weights B (the solution
# advanced), E = B - B_hat (the 4th-order weights' difference: the error estimate)
A21 = 1 / 5
A31, A32 = 3 / 40, 9 / 40
A41, A42, A43 = 3 / 10, -9 / 10, 6 / 5
A51, A52, A53, A54 = -11 / 54, 5 / 2, -70 / 27, 35 / 27
A61, A62, A63, A64, A65 = 1631 / 55296, 175 / 512, 575 / 13824, 44275 / 110592, 253 / 4096
B1, B3, B4, B6 = 37 / 378, 250 / 621, 125 / 594, 512 / 1771
E1 = 37 / 378 - 2825 / 27648
E3 = 250 / 621 - 18575 / 48384
E4 = 125 / 594 - 13525 / 55296
E5 = -277 / 14336
E6 = 512 / 1771 - 1 / 4
SAFETY, FAC_MIN, FAC_MAX = 0.9, 0.2, 5.0  # step-size controller (Hairer et al., II.4)
FRICTION_BAND = 8.0  # |dtheta| < 8 v_s: the tanh's transition (sech^2(8) = 4.5e-7)
BAND_STEP = 4.0  # most velocity change [v_s] of a step touching that band
MIN_STEP = 1e-10  # smallest step, relative to the interval: below it the step fails


class StepSizeError(StateError):
    """The error-controlled step fell below MIN_STEP of the interval."""


def step_size_message(dt: float) -> str:
    return (f"integrator: the adaptive step fell below {MIN_STEP:g} of the {dt:g} s "
            "interval (integrator.tolerance too tight?)")


@dataclass
class IntegratorWork:
    """Work counters of a plant's steps (`PlantData.work`; `PlantData.reset_work()`).

    intervals: hold intervals integrated (step and step_dense calls); accepted, rejected:
    steps of the scheme (RK4: its sub-steps, never rejected); evaluations: calls of the
    acceleration (constraintDynamics or model.forward), including step_dense's one extra
    at the interval end; worst: most evaluations in one interval."""

    intervals: int = 0
    accepted: int = 0
    rejected: int = 0
    evaluations: int = 0
    worst: int = 0

    def add(self, accepted: int, rejected: int, evaluations: int) -> None:
        self.intervals += 1
        self.accepted += accepted
        self.rejected += rejected
        self.evaluations += evaluations
        if evaluations > self.worst:
            self.worst = evaluations

    @property
    def evaluations_per_interval(self) -> float:
        return self.evaluations / self.intervals if self.intervals else 0.0


# one accepted step for the dense output: (t0, h, q0, v0, a0, q1, v1) on the actuated
# entries; a1 is the next segment's a0 (or the extra evaluation at the interval end)
Segment = tuple[float, float, Array, Array, Array, Array, Array]


def ck45_second_order(f: Callable[[Array, Array], Array], q: Array, v: Array, dt: float,
                      h_max: float, tol_q: float, tol_v: float, it: Any, band: float,
                      band_step: float, segs: list[Segment] | None = None
                      ) -> tuple[Array, Array, int, int, int]:
    """Cash-Karp 5(4) with step-size control over [0, dt] (the end hit exactly); the first
    trial step is min(h_max, dt). Returns (q, v, accepted, rejected, evaluations).

    it: the actuated entries (the error norm, the band test); band, band_step: the band
    half-width and the most velocity change per step in it [rad/s] (band 0: no band test).
    segs: when a list, each accepted step is appended (for `hermite`). Raises
    StepSizeError when the step falls below MIN_STEP dt."""
    t, h = 0.0, min(h_max, dt)
    a1 = f(v, q)
    evals, acc, rej = 1, 0, 0
    facmax = FAC_MAX
    h_min = MIN_STEP * dt
    while True:
        rem = dt - t
        last = h >= rem
        if last:
            h = rem
        v2 = v + h * (A21 * a1)
        a2 = f(v2, q + h * (A21 * v))
        v3 = v + h * (A31 * a1 + A32 * a2)
        a3 = f(v3, q + h * (A31 * v + A32 * v2))
        v4 = v + h * (A41 * a1 + A42 * a2 + A43 * a3)
        a4 = f(v4, q + h * (A41 * v + A42 * v2 + A43 * v3))
        v5 = v + h * (A51 * a1 + A52 * a2 + A53 * a3 + A54 * a4)
        a5 = f(v5, q + h * (A51 * v + A52 * v2 + A53 * v3 + A54 * v4))
        v6 = v + h * (A61 * a1 + A62 * a2 + A63 * a3 + A64 * a4 + A65 * a5)
        a6 = f(v6, q + h * (A61 * v + A62 * v2 + A63 * v3 + A64 * v4 + A65 * v5))
        evals += 5
        vn = v + h * (B1 * a1 + B3 * a3 + B4 * a4 + B6 * a6)
        qn = q + h * (B1 * v + B3 * v3 + B4 * v4 + B6 * v6)
        ev = (h * (E1 * a1 + E3 * a3 + E4 * a4 + E5 * a5 + E6 * a6))[it].tolist()
        eq = (h * (E1 * v + E3 * v3 + E4 * v4 + E5 * v5 + E6 * v6))[it].tolist()
        err = max(max(abs(e) for e in eq) / tol_q, max(abs(e) for e in ev) / tol_v)
        fac = SAFETY * err ** -0.2 if err > 0.0 else FAC_MAX
        r = 0.0  # the step's velocity change in band_step units, on joints in the band
        if band > 0.0:
            for w in zip(v[it].tolist(), v2[it].tolist(), v3[it].tolist(), v4[it].tolist(),
                         v5[it].tolist(), v6[it].tolist(), vn[it].tolist()):
                lo, hi = min(w), max(w)
                if lo < band and hi > -band:
                    r = max(r, (hi - lo) / band_step)
            if r > 0.0:
                fac = min(fac, SAFETY / r)
        if err <= 1.0 and r <= 1.0:
            acc += 1
            if segs is not None:
                segs.append((t, h, q[it], v[it], a1[it], qn[it], vn[it]))
            q, v = qn, vn
            if last:
                return q, v, acc, rej, evals
            t = t + h
            a1 = f(v, q)
            evals += 1
            h = min(h * min(facmax, max(FAC_MIN, fac)), h_max)
            facmax = FAC_MAX
        else:
            rej += 1
            h = h * min(1.0, max(FAC_MIN, fac))
            facmax = 1.0
        if h < h_min:
            raise StepSizeError(step_size_message(dt))


def rk4_second_order(f: Any, q: Array, v: Array, h: float, n: int,
                     segs: list[Segment] | None = None, it: Any = slice(None)
                     ) -> tuple[Array, Array]:
    """n classical RK4 steps of h on (q, v) with qdot = v, vdot = f(v, q): the q stages
    are q + c h v_stage (the tree steps and MujocoPlant; the C++ step in src/scara_step
    repeats these operations). segs: as in ck45_second_order."""
    h2, h6, hh6 = 0.5 * h, h / 6.0, h * h / 6.0
    t = 0.0
    for _ in range(n):
        a1 = f(v, q)
        v2 = v + h2 * a1
        a2 = f(v2, q + h2 * v)
        v3 = v + h2 * a2
        a3 = f(v3, q + h2 * v2)
        a4 = f(v + h * a3, q + h * v3)
        s23 = a2 + a3
        qn = q + h * v + hh6 * (a1 + s23)  # = q + h/6 (v1 + 2 v2 + 2 v3 + v4)
        vn = v + h6 * (a1 + a4 + 2.0 * s23)
        if segs is not None:
            segs.append((t, h, q[it], v[it], a1[it], qn[it], vn[it]))
            t = t + h
        q, v = qn, vn
    return q, v


def hermite(segs: list[Segment], a_end: Array, dt: float, m: int) -> Array:
    """(m-1, 2k): [q, v] at j dt / m, j = 1..m-1, from the quintic Hermite interpolant of
    each accepted step (q, v, a at both ends; v from its derivative): O(h^6) in q."""
    k = segs[0][2].shape[0] if segs else 0
    out = np.empty((max(m - 1, 0), 2 * k))
    i = 0
    for j in range(1, m):
        tj = j * dt / m
        while i + 1 < len(segs) and tj > segs[i][0] + segs[i][1]:
            i += 1
        t0, h, q0, v0, a0, q1, v1 = segs[i]
        a1 = segs[i + 1][4] if i + 1 < len(segs) else a_end
        s = (tj - t0) / h
        s2 = s * s
        s3 = s2 * s
        s4 = s3 * s
        s5 = s4 * s
        p1 = s - 6.0 * s3 + 8.0 * s4 - 3.0 * s5
        p2 = 0.5 * (s2 - 3.0 * s3 + 3.0 * s4 - s5)
        p3 = 10.0 * s3 - 15.0 * s4 + 6.0 * s5
        p4 = -4.0 * s3 + 7.0 * s4 - 3.0 * s5
        p5 = 0.5 * (s3 - 2.0 * s4 + s5)
        d1 = 1.0 - 18.0 * s2 + 32.0 * s3 - 15.0 * s4
        d2 = 0.5 * (2.0 * s - 9.0 * s2 + 12.0 * s3 - 5.0 * s4)
        d3 = 30.0 * s2 - 60.0 * s3 + 30.0 * s4
        d4 = -12.0 * s2 + 28.0 * s3 - 15.0 * s4
        d5 = 0.5 * (3.0 * s2 - 8.0 * s3 + 5.0 * s4)
        dq = q1 - q0
        out[j - 1, :k] = q0 + p3 * dq + h * (p1 * v0 + p4 * v1) + (h * h) * (p2 * a0 + p5 * a1)
        out[j - 1, k:] = d3 * dq / h + (d1 * v0 + d4 * v1) + h * (d2 * a0 + d5 * a1)
    return out


def friction_band(friction: FrictionConfig) -> tuple[float, float]:
    """(band, band_step) of the adaptive scheme's band test [rad/s]: it acts with Coulomb
    friction only ((0, 1) turns it off)."""
    if friction.coulomb > 0.0:
        return (FRICTION_BAND * friction.smoothing_velocity,
                BAND_STEP * friction.smoothing_velocity)
    return (0.0, 1.0)


def hold_interval(f: Any, q: Array, v: Array, dt: float, m: int, it: Any,
                  integ: IntegratorConfig, band: tuple[float, float], work: IntegratorWork
                  ) -> tuple[Array, Array, Array | None]:
    """The scheme of `integ` over one hold interval on (q, v) with vdot = f(v, q): (q, v,
    X or None); X the dense output at j dt / m on the entries `it` (m = 0: none). Counts
    the work in `work`."""
    n = integ.substeps
    segs: list | None = [] if m > 0 else None
    if integ.scheme == "adaptive":
        q, v, acc, rej, ev = ck45_second_order(
            f, q, v, dt, dt / n, integ.tolerance, integ.velocity_tolerance, it,
            band[0], band[1], segs)
    else:
        q, v = rk4_second_order(f, q, v, dt / n, n, segs, it)
        acc, rej, ev = n, 0, 4 * n
    dense = None
    if segs is not None:
        dense = hermite(segs, f(v, q)[it], dt, m)
        ev += 1
    work.add(acc, rej, ev)
    return q, v, dense
