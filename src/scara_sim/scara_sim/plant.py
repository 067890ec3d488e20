"""The simulated robot: a dynamics model, joint friction, torque limits and the 1 ms step
(integrator.py: Cash-Karp 5(4) with error control, or RK4). Over 350 lines: the configs, the
compiled-step loader and the three tree-step variants share their state with Plant.

State and input (python-control style, `dynamics(t, x, u, params)`):

    states  x = [theta_1..4 [rad], dtheta_1..4 [rad/s]]
    inputs  u = [tau_1..4 [N m]]  motor torque commands (clipped to +-limits.torque)
    output  xdot = [dtheta, ddtheta [rad/s^2]]

    ddtheta = forward(theta, dtheta, sat(u) - tau_f(dtheta)),
    tau_f = viscous dtheta + coulomb tanh(dtheta / smoothing_velocity)
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from types import ModuleType
from typing import TYPE_CHECKING, Any, Mapping, cast

import logging
import math

import numpy as np
import pinocchio as pin

from scara_common.config import (ParameterError, build, check_fields, field_names, load_ros_params,
                              param)
from scara_sim.dynamics import ClosedChainDynamics, ModelConfig
from scara_sim.integrator import (BAND_STEP, FRICTION_BAND, IntegratorWork, StepSizeError,
                                   ck45_second_order, hermite, rk4_second_order,
                                   step_size_message)
from scara_sim.model_api import Array, DynamicsModel, StateError, check_vector
from scara_sim.params import PARAMS_DIR, RobotParams
from scara_sim.stepper import ConstraintStepper

if TYPE_CHECKING:
    from scara_sim.mujoco_plant import MujocoPlant


@dataclass(frozen=True)
class FrictionConfig:
    """Joint friction of the plant (`plant.friction.*`)."""

    viscous: float = param(0.0, "viscous friction coefficient per joint", "N m s/rad", 0.0)
    coulomb: float = param(0.0, "Coulomb friction torque per joint", "N m", 0.0)
    smoothing_velocity: float = param(
        0.01, "velocity scale of the tanh smoothing of the Coulomb term", "rad/s", 1e-9)

    def __post_init__(self) -> None:
        check_fields(self, "friction.")


@dataclass(frozen=True)
class LimitsConfig:
    """Actuator limits (`plant.limits.*`)."""

    torque: float = param(0.0, "symmetric motor torque limit |tau_i|; 0 disables clipping",
                          "N m", 0.0)

    def __post_init__(self) -> None:
        check_fields(self, "limits.")


METHODS = ("tree", "reduced")
SCHEMES = ("adaptive", "rk4")


@dataclass(frozen=True)
class IntegratorConfig:
    """Integration over each hold interval (`plant.integrator.*`; integrator.py)."""

    scheme: str = param(
        "adaptive", "'adaptive': Cash-Karp 5(4) with error control inside each hold "
        "interval (the interval end hit exactly); 'rk4': classical RK4 in `substeps` fixed "
        "sub-steps", "", choices=SCHEMES)
    substeps: int = param(1, "rk4: sub-steps per plant step (the step is dt / substeps); "
                          "adaptive: the largest step is dt / substeps", "", 1, 1000)
    tolerance: float = param(
        3.0e-11, "adaptive: local error per step allowed on each actuated theta", "rad",
        1.0e-15, 1.0)
    velocity_tolerance: float = param(
        3.0e-10, "adaptive: local error per step allowed on each actuated dtheta", "rad/s",
        1.0e-14, 10.0)
    method: str = param(
        "tree", "'tree': the Pinocchio tree state with constraintDynamics (fast); "
        "'reduced': (theta, dtheta) with model.forward", "", choices=METHODS)
    stabilization: float = param(
        20.0, "Baumgarte rate of the tree method's constraint drift correction "
        "(Kp = w^2, Kd = 2 w)", "rad/s", 0.0, 1.0e3)
    implementation: str = param(
        "auto", "tree method's step: 'compiled' (the scara_step C++ extension), 'fast' "
        "(Python, scalar friction and checks), 'reference' (the numpy step 'fast' is tested "
        "against) or 'auto' (compiled if the extension imports, else fast, with one log "
        "line); all give the same state to 1e-12", "",
        choices=("auto", "compiled", "fast", "reference"))

    def __post_init__(self) -> None:
        check_fields(self, "integrator.")


# 'RK4', 'implicitfast', 'Euler': mj_step with MuJoCo's integrator (mjINT_RK4, ...) and
# MuJoCo's own friction (joint damping, frictionloss); the project's RK4 on mj_forward with
# the project's tanh friction per stage only under its own name (mujoco_plant docstring)
PROJECT_RK4 = "project_rk4_on_mj_forward"
MJ_INTEGRATORS = ("RK4", "implicitfast", "Euler", PROJECT_RK4)


@dataclass(frozen=True)
class MujocoConfig:
    """Settings of the MuJoCo engine (`plant.mujoco.*`; used with `engine: mujoco`)."""

    integrator: str = param(
        "RK4", "'RK4', 'implicitfast', 'Euler': mj_step with that MuJoCo integrator, "
        "friction as MuJoCo joint damping + frictionloss; 'project_rk4_on_mj_forward': "
        "the project's RK4 on mj_forward's qacc with its tanh friction per stage (not "
        "MuJoCo stepping)", "", choices=MJ_INTEGRATORS)
    timeconst: float = param(
        0.002, "solref time constant of the loop-closure and screw equalities (MuJoCo "
        "raises it to 2 timesteps)", "s", 1e-6, 1.0)
    dampratio: float = param(1.0, "solref damping ratio of the equalities", "", 0.0, 10.0)
    impedance: float = param(
        0.9999, "solimp dmin of the equalities (1: hard constraint)", "", 0.0001, 0.9999)
    impedance_max: float = param(
        0.9999, "solimp dmax of the equalities (MuJoCo's default 0.95)", "", 0.0001, 0.9999)
    friction_timeconst: float = param(
        0.002, "solreffriction time constant of the frictionloss rows (dry friction; "
        "MuJoCo raises it to 2 timesteps)", "s", 1e-6, 1.0)
    friction_impedance: float = param(
        0.9999, "solimpfriction dmin = dmax of the frictionloss rows (1: ideal stick)", "",
        0.0001, 0.9999)
    solver_iterations: int = param(50, "Newton solver iterations (mjOption.iterations)",
                                   "", 1, 1000)
    solver_tolerance: float = param(1e-12, "Newton solver tolerance (mjOption.tolerance)",
                                    "", 0.0, 1e-2)
    screw: str = param(
        "armature", "'armature': end-effector inertia as armature I/(h/2pi)^2 on the upper "
        "platform's slide (exact, 16 DoF); 'equality': end-effector hinge tied to the slide "
        "by a soft joint equality (polycoef, 17 DoF)", "", choices=("armature", "equality"))

    def __post_init__(self) -> None:
        check_fields(self, "mujoco.")


ENGINES = ("pinocchio", "mujoco")


@dataclass(frozen=True)
class PlantConfig:
    """Everything under the `plant` node's parameters besides `robot.*`."""

    model: ModelConfig = field(default_factory=ModelConfig)
    friction: FrictionConfig = field(default_factory=FrictionConfig)
    limits: LimitsConfig = field(default_factory=LimitsConfig)
    integrator: IntegratorConfig = field(default_factory=IntegratorConfig)
    engine: str = param("pinocchio", "physics engine of the plant: 'pinocchio' (the "
                        "project's closed-chain model) or 'mujoco' (a generated MJCF, "
                        "scara_sim.mujoco_plant)", "", choices=ENGINES)
    mujoco: MujocoConfig = field(default_factory=MujocoConfig)

    def __post_init__(self) -> None:
        check_fields(self)


def load_plant_config(path: str | Path | None = None, node_name: str = "plant",
                      require_all: bool = True) -> PlantConfig:
    """PlantConfig from `params/plant.yaml` (or `path`).

    Names under model./friction./limits./integrator. that PlantConfig lacks are errors, and
    with `require_all` (default) so is any missing field; the message names the parameter.
    """
    path = PARAMS_DIR / "plant.yaml" if path is None else Path(path)
    flat = load_ros_params(path, node_name)
    known = set(field_names(PlantConfig))
    sections = {n.split(".")[0] for n in known}
    sub = {k: v for k, v in flat.items() if k.split(".")[0] in sections}
    unknown = sorted(set(sub) - known)
    if unknown:
        raise ParameterError(f"unknown parameter '{unknown[0]}'")
    return build(PlantConfig, sub, "", require_all=require_all)


_log = logging.getLogger(__name__)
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


def _compiled_step(stepper: ConstraintStepper, config: PlantConfig) -> Any:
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
                idx[stepper.i_theta].tolist(), stepper._q1_list, stepper._q2_list,
                [c for u, w in stepper._uw for c in (*u, *w)], stepper._sigma_list,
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


def friction_torque(dtheta: Array, config: FrictionConfig) -> Array:
    """tau_f = viscous dtheta + coulomb tanh(dtheta / v_s)  [N m] (opposes motion)."""
    tau = config.viscous * dtheta
    if config.coulomb > 0.0:
        tau = tau + config.coulomb * np.tanh(dtheta / config.smoothing_velocity)
    return tau


def saturate(tau: Array, config: LimitsConfig) -> Array:
    """Clip to +-limits.torque (no clipping when it is 0)."""
    if config.torque > 0.0:
        return np.clip(tau, -config.torque, config.torque)
    return tau


def dynamics(t: float, x: Array, u: Array, params: Mapping[str, Any]) -> Array:
    """xdot = f(t, x, u) with params {'model': DynamicsModel, 'config': PlantConfig}."""
    model: DynamicsModel = params["model"]
    config: PlantConfig = params["config"]
    theta, dtheta = x[:4], x[4:]
    tau = saturate(np.asarray(u, dtype=float), config.limits) - friction_torque(
        dtheta, config.friction)
    return np.concatenate([dtheta, model.forward(theta, dtheta, tau)])


class Plant:
    """`step(x, tau, dt)`: x(t + dt) under tau held (ZOH), by the scheme of
    `integrator.scheme` (integrator.py): Cash-Karp 5(4) with error control (default) or RK4
    in `integrator.substeps` sub-steps. `step_dense` also returns the state between.

    With a ClosedChainDynamics model and `integrator.method = 'tree'`, the integration runs
    on the Pinocchio tree's (q, v) with constraintDynamics (Baumgarte-stabilised), kept
    between calls while the x passed in is the x last returned; otherwise on (theta, dtheta)
    with `model.forward`. Both integrate the same ODE (tests compare them). `work` counts
    intervals, steps and acceleration evaluations (integrator.IntegratorWork).
    """

    def __init__(self, model: DynamicsModel | None = None, config: PlantConfig | None = None,
                 params: RobotParams | None = None) -> None:
        self.config = PlantConfig() if config is None else config
        if not isinstance(self.config, PlantConfig):
            raise TypeError(f"config must be a PlantConfig, got {type(self.config).__name__}")
        if model is None:
            if params is None:
                raise TypeError("Plant needs a model or RobotParams")
            model = ClosedChainDynamics(params, self.config.model)
        if not isinstance(model, DynamicsModel):
            raise TypeError(f"model must implement DynamicsModel, got {type(model).__name__}")
        self.model = model
        self.params = {"model": model, "config": self.config}
        integ = self.config.integrator
        self.work = IntegratorWork()
        self._adaptive = integ.scheme == "adaptive"
        fric = self.config.friction
        # the adaptive scheme's band test (integrator.py) acts with Coulomb friction only
        self._band = ((FRICTION_BAND * fric.smoothing_velocity,
                       BAND_STEP * fric.smoothing_velocity) if fric.coulomb > 0.0
                      else (0.0, 1.0))
        self.stepper: ConstraintStepper | None = None
        if integ.method == "tree" and isinstance(model, ClosedChainDynamics):
            self.stepper = ConstraintStepper(model.params, model.config, integ.stabilization)
        self._cache: tuple[list[float], Array, Array] | None = None  # x, q, v of last step
        # the fast tree step (Python or compiled): its substep count, or None for the
        # reference step
        self._fast = (integ.substeps if self.stepper is not None
                      and integ.implementation != "reference" else None)
        self._compiled = None  # scara_step.TreeStep when the compiled step runs
        if self.stepper is not None:
            self._tau_tree = np.zeros(self.stepper.nv)
            if integ.implementation in ("auto", "compiled"):
                self._compiled = _compiled_step(self.stepper, self.config)
        # the tree step that runs: 'compiled', 'fast' or 'reference' (None: no tree step)
        self.implementation = (None if self.stepper is None else "reference"
                               if self._fast is None else "fast" if self._compiled is None
                               else "compiled")

    def applied_torque(self, tau: Array) -> Array:
        """The motor torque that acts (after clipping)  [N m]."""
        return saturate(check_vector(tau, "tau"), self.config.limits)

    def xdot(self, x: Array, tau: Array) -> Array:
        """dynamics(0, x, tau, params)."""
        return dynamics(0.0, x, tau, self.params)

    def reset(self) -> None:
        """Forget the tree state kept between steps."""
        self._cache = None

    def reset_work(self) -> None:
        """Zero the work counters (`work`)."""
        self.work = IntegratorWork()

    def step(self, x: Array, tau: Array, dt: float) -> Array:
        """x(t + dt) from x(t) under constant tau  [rad, rad/s]."""
        if self._fast is not None and type(x) is np.ndarray and type(tau) is np.ndarray:
            cache = self._cache
            tl = tau.tolist()
            if (cache is not None and len(tl) == 4 and math.isfinite(sum(tl))
                    and cache[0] == x.tolist() and 0.0 < dt < math.inf):
                if self._compiled is not None:
                    return self._step_tree_compiled(cache[1], cache[2], tl, dt, 0)[0]
                return self._step_tree_fast(cache[1], cache[2], tl, dt, 0)[0]
        return self._step(x, tau, dt, 0)[0]

    def step_dense(self, x: Array, tau: Array, dt: float, m: int) -> tuple[Array, Array]:
        """(x(t + dt), X): X (m-1, 8) is [theta, dtheta] at t + j dt / m, j = 1..m-1, from
        the scheme's interpolant (quintic Hermite on each step). x(t + dt) and the kept
        tree state are those `step` gives, bit for bit; it costs one more evaluation."""
        if type(m) is not int or m < 1:  # noqa: E721 (bool is no count)
            raise StateError(f"m must be an int >= 1, got {m!r}")
        return self._step(x, tau, dt, m)  # type: ignore[return-value]

    def _step(self, x: Array, tau: Array, dt: float, m: int) -> tuple[Array, Array | None]:
        """step (m = 0) or step_dense (m >= 1) with the checks of the inputs."""
        x = np.asarray(x, dtype=float)
        if x.shape != (8,) or not np.isfinite(x).all():
            raise StateError(f"x must be a finite array of shape (8,), got {x!r}")
        tau = check_vector(tau, "tau")
        if not (dt > 0.0 and np.isfinite(dt)):
            raise StateError(f"dt must be positive and finite, got {dt!r}")
        if self.stepper is not None:
            if self._fast is not None:
                cache = self._cache
                if cache is not None and cache[0] == x.tolist():
                    q, v = cache[1], cache[2]
                else:
                    q, v = self.stepper.tree(x[:4], x[4:])
                if self._compiled is not None:
                    return self._step_tree_compiled(q, v, tau.tolist(), dt, m)
                return self._step_tree_fast(q, v, tau.tolist(), dt, m)
            return self._step_tree(x, tau, dt, m)
        return self._step_reduced(x, tau, dt, m)

    def _integrate(self, f: Any, q: Array, v: Array, dt: float, m: int, it: Any
                   ) -> tuple[Array, Array, Array | None]:
        """The scheme on (q, v) with vdot = f(v, q): (q, v, X or None); counts the work."""
        integ = self.config.integrator
        n = integ.substeps
        segs: list | None = [] if m > 0 else None
        if self._adaptive:
            q, v, acc, rej, ev = ck45_second_order(
                f, q, v, dt, dt / n, integ.tolerance, integ.velocity_tolerance, it,
                self._band[0], self._band[1], segs)
        else:
            q, v = rk4_second_order(f, q, v, dt / n, n, segs, it)
            acc, rej, ev = n, 0, 4 * n
        dense = None
        if segs is not None:
            dense = hermite(segs, f(v, q)[it], dt, m)
            ev += 1
        self.work.add(acc, rej, ev)
        return q, v, dense

    def _step_reduced(self, x: Array, tau: Array, dt: float, m: int
                      ) -> tuple[Array, Array | None]:
        """The generic path: (theta, dtheta) with model.forward (Plant.xdot)."""
        if self._adaptive:
            xdot = self.xdot

            def f(vv: Array, qq: Array) -> Array:
                return xdot(np.concatenate([qq, vv]), tau)[4:]

            q, v, dense = self._integrate(f, x[:4], x[4:], dt, m, slice(None))
            return np.concatenate([q, v]), dense
        n = self.config.integrator.substeps  # today's RK4 on x, kept operation for operation
        h = dt / n
        fx = self.xdot
        segs = []
        for j in range(n):
            k1 = fx(x, tau)
            k2 = fx(x + 0.5 * h * k1, tau)
            k3 = fx(x + 0.5 * h * k2, tau)
            k4 = fx(x + h * k3, tau)
            xn = x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
            if m > 0:
                segs.append((j * h, h, x[:4], x[4:], k1[4:], xn[:4], xn[4:]))
            x = xn
        dense = hermite(segs, fx(x, tau)[4:], dt, m) if m > 0 else None
        self.work.add(n, 0, 4 * n + (m > 0))
        return x, dense

    def _step_tree_fast(self, q: Array, v: Array, tl: list[float], dt: float, m: int
                        ) -> tuple[Array, Array | None]:
        """`_step_tree` with python-float friction and limits, the constraintDynamics call
        inlined and the singularity test in scalar arithmetic (`passes_check`); the same
        operations in the same order otherwise, so the state agrees to round-off."""
        st = cast(ConstraintStepper, self.stepper)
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
            tanh = math.tanh

            def f(vv: Array, qq: Array) -> Array:
                w0, w1, w2, w3 = vv[it].tolist()
                tt[it] = (t0 - (visc * w0 + coul * tanh(w0 / v_s)),
                          t1 - (visc * w1 + coul * tanh(w1 / v_s)),
                          t2 - (visc * w2 + coul * tanh(w2 / v_s)),
                          t3 - (visc * w3 + coul * tanh(w3 / v_s)))
                return cdyn(model, data, qq, vv, tt, cons, cdata, prox)

        q, v, dense = self._integrate(f, q, v, dt, m, it)
        if not st.passes_check(q):
            st.check(q)  # raises with the reference test's message
        out = np.empty(8)
        out[:4], out[4:] = q[it], v[it]
        self._cache = (out.tolist(), q, v)
        return out, dense

    def _step_tree_compiled(self, q: Array, v: Array, tl: list[float], dt: float, m: int
                            ) -> tuple[Array, Array | None]:
        """`_step_tree_fast` as one scara_step call (tests hold the two equal)."""
        integ = self.config.integrator
        n = integ.substeps
        comp = self._compiled
        if self._adaptive:
            out, q, v, status, acc, rej, ev, dense = comp.adaptive(  # type: ignore[union-attr]
                q, v, tl, dt, dt / n, integ.tolerance, integ.velocity_tolerance,
                self._band[0], self._band[1], m)
        else:
            out, q, v, status, dense = comp.step(q, v, tl, dt / n, n, m, dt)  # type: ignore
            acc, rej, ev = n, 0, 4 * n + (m > 0)
        self.work.add(acc, rej, ev)
        if status != 1:
            if status == 2:
                raise StepSizeError(step_size_message(dt))
            cast(ConstraintStepper, self.stepper).check(q)  # raises the reference message
        self._cache = (out.tolist(), q, v)
        return out, (dense if m > 0 else None)

    def _step_tree(self, x: Array, tau: Array, dt: float, m: int
                   ) -> tuple[Array, Array | None]:
        stepper = cast(ConstraintStepper, self.stepper)
        cache = self._cache
        if cache is not None and cache[0] == x.tolist():  # lists: cheaper than array_equal
            q, v = cache[1], cache[2]
        else:
            q, v = stepper.tree(x[:4], x[4:])
        tau = saturate(tau, self.config.limits)
        fric = self.config.friction
        it = stepper.i_theta
        acc = stepper.tree_acceleration
        visc, coul, v_s = fric.viscous, fric.coulomb, fric.smoothing_velocity

        if visc == 0.0 and coul == 0.0:
            def f(vv: Array, qq: Array) -> Array:
                return acc(qq, vv, tau)
        elif coul == 0.0:
            def f(vv: Array, qq: Array) -> Array:
                return acc(qq, vv, tau - visc * vv[it])
        else:  # friction_torque inlined (same operations, no per-stage call)
            def f(vv: Array, qq: Array) -> Array:
                w = vv[it]
                return acc(qq, vv, tau - (visc * w + coul * np.tanh(w / v_s)))

        q, v, dense = self._integrate(f, q, v, dt, m, it)
        stepper.check(q)
        out = np.concatenate([q[it], v[it]])
        self._cache = (out.tolist(), q, v)
        return out, dense


def make_plant(config: PlantConfig, robot: RobotParams) -> Plant | MujocoPlant:
    """The plant of `config.engine`: Plant (Pinocchio) or mujoco_plant.MujocoPlant."""
    if not isinstance(config, PlantConfig):
        raise TypeError(f"config must be a PlantConfig, got {type(config).__name__}")
    if config.engine == "mujoco":
        from scara_sim.mujoco_plant import MujocoPlant  # imports mujoco only when asked
        return MujocoPlant(config, robot)
    return Plant(None, config, robot)


@dataclass(frozen=True)
class FreeMotion:
    """Result of `free_motion`: the visited states and the relative energy drift."""

    states: Array  # (steps + 1, 8): x_0 .. x_steps  [rad, rad/s]
    drift: float  # |E(end) - E(0)| / |E(0)| with E = T + V - tau0 . theta  [-]


def free_motion(plant: Plant, x0: Array, steps: int, dt: float = 1e-3) -> FreeMotion:
    """Integrate under the constant torque tau0 = G(theta_0), a conservative load, so that
    T + V - tau0 . theta is a constant of the motion (the energy check of the plant)."""
    model = plant.model
    x = np.array(x0, dtype=float)
    tau0 = model.gravity(x[:4])

    def total(x: Array) -> float:
        return model.energy(x[:4], x[4:]).total - float(tau0 @ x[:4])

    e0, xs = total(x), [x]
    for _ in range(steps):
        x = plant.step(x, tau0, dt)
        xs.append(x)
    return FreeMotion(np.array(xs), abs(total(x) - e0) / abs(e0))
