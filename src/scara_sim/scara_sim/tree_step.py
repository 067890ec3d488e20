"""The tree method's hold-interval step (`integrator.method = 'tree'`): the Pinocchio
constraint tree's (q, v) (stepper.ConstraintStepper) under constraintDynamics, in one of
three implementations of the same operations (`integrator.implementation`):

- 'compiled': one call of the scara_step C++ extension (src/scara_step);
- 'fast': Python with scalar friction and limits, the constraintDynamics call inlined and
  the singularity test in scalar arithmetic (ConstraintStepper.passes_check);
- 'reference': the numpy step 'fast' is tested against.

`TreeStep` holds no state between calls: (q, v) come in and go out (the caller, Plant,
keeps them in its PlantData); its buffers are scratch, overwritten at every evaluation.
"""

from __future__ import annotations

import logging
import math
from types import ModuleType
from typing import Any

import numpy as np
import pinocchio as pin

from scara_common.config import ParameterError
from scara_sim.friction import friction_law, saturate
from scara_sim.integrator import (IntegratorWork, StepSizeError, friction_band, hold_interval,
                                  step_size_message)
from scara_sim.model_api import Array
from scara_sim.plant_config import PlantConfig
from scara_sim.stepper import ConstraintStepper

_log = logging.getLogger("scara_sim.plant")  # the plant's log (its 'auto' line)
SCARA_STEP_API = 2  # scara_step.API_VERSION this module calls (2: adaptive, dense output)
_compiled: tuple[ModuleType | None, str] | None = None  # (scara_step or None, why), cached
_told = False  # the 'auto' choice is logged once per process


def compiled_extension() -> tuple[ModuleType | None, str]:
    """(the scara_step module, '') when the compiled step can be used, else (None, why)."""
    global _compiled
    if _compiled is None:
        try:
            import scara_step  # optional: src/scara_step, built by scripts/setup.sh
        except ImportError as e:
            _compiled = (None, f"the scara_step extension does not import ({e}); "
                         "scripts/setup.sh builds it where a C++17 compiler is present")
        else:
            built = getattr(scara_step, "PINOCCHIO_VERSION", "?")
            api = getattr(scara_step, "API_VERSION", 1)
            _compiled = ((None, (
                f"scara_step was built against pinocchio {built}, {pin.__version__} is "
                "installed; re-run scripts/setup.sh")) if built != pin.__version__ else (None, (
                    f"scara_step has API {api}, this plant needs {SCARA_STEP_API} (the "
                    "adaptive step); re-run scripts/setup.sh")) if api != SCARA_STEP_API
                else (scara_step, ""))
    return _compiled


def compiled_step(stepper: ConstraintStepper, config: PlantConfig) -> Any:
    """scara_step.TreeStep for the plant, or None ('auto' without the extension); the
    choice is logged once per process. Raises ParameterError for 'compiled' without it."""
    global _told
    impl = config.integrator.implementation
    mod, why = compiled_extension()
    step = None
    if mod is not None:
        idx = np.arange(stepper.nv)
        fric = config.friction
        try:
            step = mod.TreeStep(
                stepper.model, list(stepper.constraints), stepper.prox,
                idx[stepper.i_theta].tolist(), stepper.q1_list, stepper.q2_list,
                [c for u, w in stepper.uw for c in (*u, *w)], stepper.sigma_list,
                stepper.primary.max_cond, fric.viscous, fric.coulomb,
                fric.smoothing_velocity, config.limits.torque)
        except TypeError as e:  # the bindings' types do not match the extension's
            why = f"scara_step refuses this pinocchio's objects ({e})"
    if step is None and impl == "compiled":
        raise ParameterError(f"'integrator.implementation' = 'compiled' is not available: {why}")
    if impl == "auto" and not _told:
        _told = True
        if step is None:
            _log.warning("plant: integrator.implementation 'auto' runs the Python step "
                         "('fast'): %s", why)
        else:
            _log.info("plant: integrator.implementation 'auto' runs the compiled step "
                      "(scara_step, pinocchio %s)", pin.__version__)
    return step


class TreeStep:
    """x(t + dt) on the tree's (q, v) under a held torque: `run(q, v, tau, dt, m, work)` ->
    (x_next (8,), q, v, X or None), with `implementation` 'compiled', 'fast' or
    'reference' (module docstring). All three give the same state to 1e-12 (tests)."""

    def __init__(self, stepper: ConstraintStepper, config: PlantConfig) -> None:
        self.stepper, self.config = stepper, config
        self.band = friction_band(config.friction)
        self.compiled = None  # scara_step.TreeStep when the compiled step runs
        impl = config.integrator.implementation
        if impl in ("auto", "compiled"):
            self.compiled = compiled_step(stepper, config)
        self.implementation = ("reference" if impl == "reference" else "fast"
                               if self.compiled is None else "compiled")
        # tau on the tree (scratch: the actuated entries are set before every evaluation)
        self._tau_tree = np.zeros(stepper.nv)
        self.run = (self.step_reference if self.implementation == "reference" else
                    self.step_fast if self.compiled is None else self.step_compiled)

    def step_reference(self, q: Array, v: Array, tl: list[float], dt: float, m: int,
                       work: IntegratorWork) -> tuple[Array, Array, Array, Array | None]:
        """The numpy step (tl: the 4 checked torques, clipped here)."""
        stepper = self.stepper
        tau = saturate(np.array(tl), self.config.limits)
        fric = self.config.friction
        it = stepper.i_theta
        acc = stepper.tree_acceleration
        visc, coul, v_s = fric.viscous, fric.coulomb, fric.smoothing_velocity

        if visc == 0.0 and coul == 0.0:
            def f(vv: Array, qq: Array) -> Array:
                return acc(qq, vv, tau)
        else:
            def f(vv: Array, qq: Array) -> Array:
                return acc(qq, vv, tau - friction_law(vv[it], visc, coul, v_s))

        q, v, dense = hold_interval(f, q, v, dt, m, it, self.config.integrator, self.band,
                                    work)
        stepper.check(q)
        return np.concatenate([q[it], v[it]]), q, v, dense

    def step_fast(self, q: Array, v: Array, tl: list[float], dt: float, m: int,
                  work: IntegratorWork) -> tuple[Array, Array, Array, Array | None]:
        """`step_reference` with python-float friction and limits (tl: 4 floats), the
        constraintDynamics call inlined and the singularity test in scalar arithmetic
        (`passes_check`); the same operations in the same order otherwise."""
        st = self.stepper
        lim = self.config.limits.torque
        if lim > 0.0:
            tl = [min(max(t, -lim), lim) for t in tl]
        fric = self.config.friction
        visc, coul, v_s = fric.viscous, fric.coulomb, fric.smoothing_velocity
        it = st.i_theta
        tt = self._tau_tree
        model, data, cons, cdata, prox = st.model, st.data, st.constraints, st.cdata, st.prox
        cdyn = pin.constraintDynamics
        t0, t1, t2, t3 = tl
        if visc == 0.0 and coul == 0.0:
            tt[it] = tl

            def f(vv: Array, qq: Array) -> Array:
                return cdyn(model, data, qq, vv, tt, cons, cdata, prox)
        else:
            tanh, law = math.tanh, friction_law

            def f(vv: Array, qq: Array) -> Array:
                w0, w1, w2, w3 = vv[it].tolist()
                tt[it] = (t0 - law(w0, visc, coul, v_s, tanh),
                          t1 - law(w1, visc, coul, v_s, tanh),
                          t2 - law(w2, visc, coul, v_s, tanh),
                          t3 - law(w3, visc, coul, v_s, tanh))
                return cdyn(model, data, qq, vv, tt, cons, cdata, prox)

        q, v, dense = hold_interval(f, q, v, dt, m, it, self.config.integrator, self.band,
                                    work)
        if not st.passes_check(q):
            st.check(q)  # raises with the reference test's message
        out = np.empty(8)
        out[:4], out[4:] = q[it], v[it]
        return out, q, v, dense

    def step_compiled(self, q: Array, v: Array, tl: list[float], dt: float, m: int,
                      work: IntegratorWork) -> tuple[Array, Array, Array, Array | None]:
        """`step_fast` as one scara_step call (tests hold the two equal)."""
        integ = self.config.integrator
        n = integ.substeps
        comp = self.compiled
        if integ.scheme == "adaptive":
            out, q, v, status, acc, rej, ev, dense = comp.adaptive(  # type: ignore[union-attr]
                q, v, tl, dt, dt / n, integ.tolerance, integ.velocity_tolerance,
                self.band[0], self.band[1], m)
        else:
            out, q, v, status, dense = comp.step(q, v, tl, dt / n, n, m, dt)  # type: ignore
            acc, rej, ev = n, 0, 4 * n + (m > 0)
        work.add(acc, rej, ev)
        if status != 1:
            if status == 2:
                raise StepSizeError(step_size_message(dt))
            self.stepper.check(q)  # raises the reference message
        return out, q, v, (dense if m > 0 else None)
