"""Plant: the step (adaptive Cash-Karp 5(4) and RK4; tree and reduced methods), dense output,
work counters, energy drift, friction, limits, errors. Accuracy against an independent
integrator: test_sim_accuracy.py."""

import numpy as np
import pytest

from scara_sim.dynamics import ClosedChainDynamics, ModelConfig
from scara_sim.lumped import LumpedDynamics
from scara_sim.model_api import StateError
from scara_sim.params import load_robot_params
from scara_sim.plant import (FrictionConfig, IntegratorConfig, LimitsConfig, Plant,
                             PlantConfig, compiled_extension, dynamics, free_motion,
                             friction_torque)

POSE = np.array([0.02, -0.03, -0.55, 0.3])
DTH0 = np.array([0.5, -0.3, 0.2, 0.4])


@pytest.fixture(scope="module")
def params():  # noqa: ANN201
    return load_robot_params()


def _plant(params, method: str = "tree", **kw) -> Plant:  # noqa: ANN001
    cfg = PlantConfig(integrator=IntegratorConfig(method=method, **kw))
    return Plant(config=cfg, params=params)


def _free_motion(plant: Plant, steps: int) -> tuple[np.ndarray, float]:
    res = free_motion(plant, np.concatenate([plant.model.kin.inverse(POSE), DTH0]), steps)
    return res.states, res.drift


@pytest.mark.parametrize("method", ["tree", "reduced"])
def test_energy_drift_over_one_second(params, method: str) -> None:  # noqa: ANN001
    xs, drift = _free_motion(_plant(params, method), 1000)
    assert drift < 1e-9  # the issue asks 1e-6; measured ~1e-11 (tree), ~1e-15 (reduced)
    assert np.ptp(xs[:, 0]) > 0.05  # it did move


def test_tree_and_reduced_methods_agree(params) -> None:  # noqa: ANN001
    a, _ = _free_motion(_plant(params, "tree"), 200)
    b, _ = _free_motion(_plant(params, "reduced"), 200)
    assert np.max(np.abs(a - b)) < 1e-9


@pytest.mark.parametrize("viscous, coulomb", [(0.05, 0.0), (0.0, 0.25), (0.05, 0.25)])
def test_tree_friction_matches_reduced(params, viscous, coulomb) -> None:  # noqa: ANN001
    """The tree method inlines the friction per RK4 stage; the reduced method calls
    friction_torque. 100 steps under gravity torque from a moving state agree (measured
    5e-12; dropping either friction term moves the result by 1e-2 or more)."""
    fric = FrictionConfig(viscous=viscous, coulomb=coulomb, smoothing_velocity=0.01)
    out = []
    for method in ("tree", "reduced"):
        plant = Plant(config=PlantConfig(friction=fric, integrator=IntegratorConfig(
            method=method)), params=params)
        th = plant.model.kin.inverse(POSE)
        x, tau = np.concatenate([th, DTH0]), plant.model.gravity(th)
        data = plant.new_data()
        for _ in range(100):
            x = plant.step(data, x, tau, 1e-3)
        out.append(x)
    assert np.max(np.abs(out[0] - out[1])) < 1e-9


def test_rk4_is_fourth_order(params) -> None:  # noqa: ANN001
    plant = _plant(params, "reduced", scheme="rk4")
    th = plant.model.kin.inverse(POSE)
    x0, tau = np.concatenate([th, 3 * DTH0]), np.array([3.0, -2.0, 1.0, 0.5])
    fine = Plant(plant.model, PlantConfig(integrator=IntegratorConfig(
        method="reduced", scheme="rk4", substeps=16)))
    fine = fine.step(fine.new_data(), x0, tau, 0.02)
    e1 = np.max(np.abs(plant.step(plant.new_data(), x0, tau, 0.02) - fine))
    two = Plant(plant.model, PlantConfig(integrator=IntegratorConfig(method="reduced",
                                                                     scheme="rk4", substeps=2)))
    e2 = np.max(np.abs(two.step(two.new_data(), x0, tau, 0.02) - fine))
    assert 10.0 < e1 / e2 < 22.0


def test_friction_dissipates(params) -> None:  # noqa: ANN001
    cfg = PlantConfig(friction=FrictionConfig(viscous=0.05, coulomb=0.1,
                                              smoothing_velocity=0.01))
    plant = Plant(config=cfg, params=params)
    model = plant.model
    th = model.kin.inverse(POSE)
    tau0 = model.gravity(th)
    x = np.concatenate([th, DTH0])
    energies, data = [], plant.new_data()
    for _ in range(200):
        x = plant.step(data, x, tau0, 1e-3)
        energies.append(model.energy(x[:4], x[4:]).total - float(tau0 @ x[:4]))
    assert np.all(np.diff(energies) < 0.0)


def test_friction_torque_formula() -> None:
    cfg = FrictionConfig(viscous=0.2, coulomb=0.5, smoothing_velocity=0.1)
    dth = np.array([-1.0, 0.0, 0.05, 3.0])
    assert np.allclose(friction_torque(dth, cfg), 0.2 * dth + 0.5 * np.tanh(dth / 0.1))


def test_one_friction_law_for_arrays_and_scalars() -> None:
    """friction_law on python floats (math.tanh, the fast step's) and on arrays (np.tanh)
    against the formula; coulomb 0 gives viscous w exactly, the sign of zero included."""
    import math

    from scara_sim.friction import friction_law

    w = [-1.0, -1e-3, 0.0, 2e-3, 3.0]
    ref = [0.05 * x + 0.25 * math.tanh(x / 0.01) for x in w]
    assert [friction_law(x, 0.05, 0.25, 0.01, math.tanh) for x in w] == ref
    np.testing.assert_allclose(friction_law(np.array(w), 0.05, 0.25, 0.01), ref,
                               rtol=1e-15, atol=0)
    for x in (-0.0, 0.0, -2.0):
        assert math.copysign(1, friction_law(x, 0.05, 0.0, 0.01, math.tanh)) == math.copysign(
            1, 0.05 * x + 0.0 * math.tanh(x / 0.01))


def test_torque_limit_clips(params) -> None:  # noqa: ANN001
    cfg = PlantConfig(limits=LimitsConfig(torque=5.0))
    plant = Plant(config=cfg, params=params)
    assert np.allclose(plant.applied_torque(np.array([9.0, -9.0, 1.0, -5.5])),
                       [5.0, -5.0, 1.0, -5.0])
    th = plant.model.kin.inverse(POSE)
    x = np.concatenate([th, np.zeros(4)])
    a = plant.step(plant.new_data(), x, np.array([50.0, -50.0, 1.0, 2.0]), 1e-3)
    b = plant.step(plant.new_data(), x, np.array([5.0, -5.0, 1.0, 2.0]), 1e-3)
    assert np.array_equal(a, b)


def test_step_from_another_state_rebuilds_the_tree(params) -> None:  # noqa: ANN001
    plant, fresh = _plant(params), _plant(params)
    th = plant.model.kin.inverse(POSE)
    x = np.concatenate([th, DTH0])
    tau = plant.model.gravity(th)
    data = plant.new_data()
    plant.step(data, plant.step(data, x, tau, 1e-3), tau, 1e-3)
    assert np.array_equal(plant.step(data, x, tau, 1e-3),
                          fresh.step(fresh.new_data(), x, tau, 1e-3))


def test_python_control_style_dynamics_and_other_models(params) -> None:  # noqa: ANN001
    lumped = LumpedDynamics(params)
    plant = Plant(lumped, PlantConfig())
    assert plant.stepper is None  # generic path for a non-Pinocchio model
    th = lumped.kin.inverse(POSE)
    x = np.concatenate([th, DTH0])
    u = np.array([1.0, 2.0, 3.0, 4.0])
    xdot = dynamics(0.0, x, u, plant.params)
    assert np.allclose(xdot[:4], DTH0)
    assert np.allclose(xdot[4:], lumped.forward(th, DTH0, u))
    assert np.all(np.isfinite(plant.step(plant.new_data(), x, u, 1e-3)))


def test_bad_input_is_refused(params) -> None:  # noqa: ANN001
    plant = _plant(params)
    with pytest.raises(StateError, match=r"x must be a finite array of shape \(8,\)"):
        plant.step(plant.new_data(), np.zeros(4), np.zeros(4), 1e-3)
    with pytest.raises(StateError, match="dt must be positive and finite, got 0.0"):
        plant.step(plant.new_data(), np.zeros(8), np.zeros(4), 0.0)
    with pytest.raises(TypeError, match="config must be a PlantConfig, got dict"):
        Plant(config={}, params=params)  # type: ignore[arg-type]
    with pytest.raises(TypeError, match="Plant needs a model or RobotParams"):
        Plant()
    with pytest.raises(ValueError, match="'integrator.method' = 'euler' is not one of"):
        IntegratorConfig(method="euler")
    with pytest.raises(ValueError, match="'friction.viscous' = -0.1 is below its minimum 0.0"):
        FrictionConfig(viscous=-0.1)


def test_leaving_the_workspace_raises(params) -> None:  # noqa: ANN001
    plant = Plant(ClosedChainDynamics(params, ModelConfig()), PlantConfig())
    th = plant.model.kin.inverse(POSE)
    x, data = np.concatenate([th, np.zeros(4)]), plant.new_data()
    with pytest.raises(ValueError, match="singularity|assembly mode|forward kinematics"):
        for _ in range(2000):
            x = plant.step(data, x, np.array([-60.0, -60.0, -60.0, -60.0]), 1e-3)


def test_published_torque_is_the_clipped_one(params) -> None:  # noqa: ANN001
    """/joint_states effort is PlantSimulator.last_torque: the torque the plant applied over
    the step (clipped at limits.torque), not the command."""
    from scara_sim.simulator import PlantSimulator

    plant = Plant(config=PlantConfig(limits=LimitsConfig(torque=5.0)), params=params)
    sim = PlantSimulator(plant, None, None, 1e-3)
    sim.reset(np.concatenate([plant.model.kin.inverse(POSE), np.zeros(4)]), 1)
    assert np.array_equal(sim.last_torque, np.zeros(4))
    sim.step(np.array([50.0, -50.0, 1.0, 2.0]))
    assert np.array_equal(sim.last_torque, [5.0, -5.0, 1.0, 2.0])


_EXT, _WHY = compiled_extension()
_ITERATIONS: dict = {}  # (implementation, changes) -> the iteration record (the fast one twice)


def _iteration(impl: str, changes: dict):  # noqa: ANN202
    key = (impl, tuple(sorted(changes.items())))
    if key not in _ITERATIONS:
        from scara_control import engine
        from scara_control.config import load_experiment

        cfg = load_experiment(iterations=1, overrides={
            "controller.name": "pd_ilc", "integrator.implementation": impl, **changes})
        _ITERATIONS[key] = engine.run(engine.build_setup(cfg)).iterations[0]
    return _ITERATIONS[key]


_IMPLS = ["reference", pytest.param("compiled", marks=pytest.mark.skipif(
    _EXT is None, reason=f"compiled step not available: {_WHY}"))]


@pytest.mark.parametrize("impl", _IMPLS)
@pytest.mark.parametrize("changes", [{}, {"limits.torque": 30.0, "integrator.substeps": 2},
                                     {"friction.coulomb": 0.0, "friction.viscous": 0.0},
                                     {"integrator.scheme": "rk4"},
                                     {"integrator.scheme": "rk4", "integrator.substeps": 2}])
def test_fast_step_equals_the_reference_step_over_an_iteration(changes, impl) -> None:  # noqa: ANN001
    """The Python 'fast' tree step against the numpy step ('reference'), and the compiled
    step (scara_step) against the fast one, the same closed-loop iteration (PD-type ILC,
    the default mismatch), both schemes: states to 1e-12."""
    fast, other = _iteration("fast", changes), _iteration(impl, changes)
    # measured: reference 5e-14 (adaptive), 2e-14 (rk4); compiled 0 (bit for bit)
    assert np.max(np.abs(other.x - fast.x)) < 1e-12
    np.testing.assert_allclose(other.tau_applied, fast.tau_applied, rtol=0, atol=1e-9)
    assert np.ptp(fast.x[:, 0]) > 0.5  # it moved along the path
    if "limits.torque" in changes:  # the limit acted
        assert np.max(np.abs(other.tau_applied)) == pytest.approx(30.0, rel=1e-12)


def _dense_along(impl: str, changes: dict, m: int) -> tuple[np.ndarray, object]:
    """step_dense under the fast step's recorded torques from its x[0], each plant on its
    own states (the fast one's equal the record bit for bit)."""
    from scara_control.config import load_experiment
    from scara_sim.plant import make_plant

    rec = _iteration("fast", changes)
    cfg = load_experiment(iterations=1, overrides={"integrator.implementation": impl,
                                                   **changes})
    plant = make_plant(cfg.plant, cfg.robot)
    out, x, data = [], rec.x[0], plant.new_data()
    for n in range(len(rec.tau_applied)):
        x, xs = plant.step_dense(data, x, rec.tau_applied[n], 1e-3, m)
        if impl == "fast":
            assert np.array_equal(x, rec.x[n + 1])
        out.append(xs)
    assert np.max(np.abs(x - rec.x[-1])) < 1e-12
    return np.array(out), data


@pytest.mark.parametrize("impl", _IMPLS)
@pytest.mark.parametrize("changes", [{}, {"integrator.scheme": "rk4", "integrator.substeps": 2}])
def test_dense_output_of_the_implementations_agrees(changes, impl) -> None:  # noqa: ANN001
    """The dense output (m = 5) of the reference and compiled steps against the fast one's
    over an iteration: measured reference 1.4e-12 (the velocity of a micro-step), compiled 0."""
    fast, pf = _dense_along("fast", changes, 5)
    other, po = _dense_along(impl, changes, 5)
    assert fast.shape == (250, 4, 8)
    assert np.max(np.abs(other - fast)) < 1e-11
    assert po.work == pf.work  # (their data's) the same steps, rejections and evaluations


def test_scalar_check_decides_as_the_reference_check(params) -> None:  # noqa: ANN001
    """passes_check (the fast step's) against check (numpy, kinematics.check_singularity):
    random poses, the same pushed towards singular and into the upper assembly mode."""
    from scara_sim.kinematics import ForwardKinematicsError, SingularConfigurationError
    from scara_sim.stepper import ConstraintStepper, _det4

    st = ConstraintStepper(params, ModelConfig(), 20.0)
    kin = st.primary.kin
    rng = np.random.default_rng(11)
    outcomes = set()
    for _ in range(300):
        pose = np.array([rng.uniform(-0.3, 0.3), rng.uniform(-0.3, 0.3),
                         rng.uniform(-0.75, -0.35), rng.uniform(-1.0, 1.0)])
        try:
            q, _ = st.tree(kin.inverse(pose), np.zeros(4))
        except ValueError:
            continue
        for scale in (0.0, 0.3, 1.0, 2.0):  # bend the elbows towards / past singular
            qq = q.copy()
            qq[st.q2_list] += scale * rng.normal(size=4)
            try:
                st.check(qq)
                ok = True
            except (SingularConfigurationError, ForwardKinematicsError):
                ok = False
            assert st.passes_check(qq) == ok
            outcomes.add(ok)
    assert outcomes == {True, False}
    a = rng.normal(size=(4, 4))
    assert _det4([tuple(r) for r in a.tolist()]) == pytest.approx(np.linalg.det(a), rel=1e-12)


def test_simulator_refuses_bad_torques(params) -> None:  # noqa: ANN001
    """PlantSimulator.step's own check (scalar since the fast step): NaN, inf, shape."""
    from scara_sim.simulator import PlantSimulator, SimulatorError

    plant = _plant(params)
    sim = PlantSimulator(plant, None, None, 1e-3)
    sim.reset(np.concatenate([plant.model.kin.inverse(POSE), np.zeros(4)]), 1)
    for bad in ([0.0, np.nan, 0.0, 0.0], [np.inf, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0]):
        with pytest.raises(SimulatorError, match=r"^sample 0: torque must be 4 finite values"):
            sim.step(np.array(bad))
    x = sim.step(np.zeros(4))
    assert sim.n == 1 and np.all(np.isfinite(x))
    np.testing.assert_array_equal(sim.last_torque, np.zeros(4))


FRICTION = FrictionConfig(viscous=0.05, coulomb=0.25, smoothing_velocity=0.01)  # plant.yaml


def _fric_plant(params, method: str = "tree", **kw) -> Plant:  # noqa: ANN001
    return Plant(config=PlantConfig(friction=FRICTION, integrator=IntegratorConfig(
        method=method, **kw)), params=params)


def _near_reversal(plant: Plant) -> tuple[np.ndarray, np.ndarray]:
    """A state whose joints reverse in the next ms under gravity torque - 60 N m, one after
    another (the adaptive step sub-steps)."""
    th = plant.model.kin.inverse(POSE)
    return np.concatenate([th, [0.02, -0.3, 0.2, 0.4]]), plant.model.gravity(th) - 60.0


def test_step_dense_leaves_the_plant_as_step(params) -> None:  # noqa: ANN001
    """x_next and the kept tree state bit for bit as step's, over steps with and without
    sub-steps; X starts and ends next to x and x_next; m = 1 gives no interior point."""
    plant = _fric_plant(params)  # one plant, two datas: the state is the data's
    a, b = plant.new_data(), plant.new_data()
    x, tau = _near_reversal(plant)
    xa = xb = x
    for k in range(20):
        xa = plant.step(a, xa, tau, 1e-3)
        xb, xs = plant.step_dense(b, xb, tau, 1e-3, 1 if k % 2 else 6)
        assert np.array_equal(xa, xb)
        assert a.x == b.x == xa.tolist()
        assert np.array_equal(a.q, b.q)
        assert np.array_equal(a.v, b.v)
        assert xs.shape == ((0, 8) if k % 2 else (5, 8))
    assert a.work.rejected > 0 and a.work.worst > 6  # it did sub-step
    with pytest.raises(StateError, match=r"^m must be an int >= 1, got 0$"):
        plant.step_dense(b, xb, tau, 1e-3, 0)
    with pytest.raises(StateError, match=r"^m must be an int >= 1, got 2.0$"):
        plant.step_dense(b, xb, tau, 1e-3, 2.0)  # type: ignore[arg-type]


@pytest.mark.parametrize("method", ["tree", "reduced"])
def test_work_counters(params, method) -> None:  # noqa: ANN001
    """RK4: 4 evaluations per sub-step. Cash-Karp: 6 per accepted step (5 stages and the
    next step's first), 5 per rejected one, one more per dense interval."""
    plant = _fric_plant(params, method, scheme="rk4", substeps=2)
    rk4 = plant.new_data()
    x, tau = _near_reversal(plant)
    for _ in range(3):
        x = plant.step(rk4, x, tau, 1e-3)
    assert (rk4.work.intervals, rk4.work.accepted, rk4.work.rejected, rk4.work.evaluations,
            rk4.work.worst) == (3, 6, 0, 24, 8)
    rk4.reset_work()
    assert rk4.work.intervals == rk4.work.evaluations == rk4.work.worst == 0
    plant = _fric_plant(params, method)
    ad = plant.new_data()
    x, tau = _near_reversal(plant)
    for _ in range(4):
        x = plant.step(ad, x, tau, 1e-3)
    w = ad.work
    assert w.intervals == 4 and w.accepted > 4 and w.rejected > 0
    assert w.evaluations == 6 * w.accepted + 5 * w.rejected
    assert w.evaluations_per_interval == w.evaluations / 4
    plant.step_dense(ad, x, tau, 1e-3, 3)
    assert ad.work.intervals == 5 and ad.work.evaluations == (
        6 * ad.work.accepted + 5 * ad.work.rejected + 1)


def test_adaptive_step_too_small_raises(params, monkeypatch) -> None:  # noqa: ANN001
    """A tolerance the step cannot meet above MIN_STEP of the interval: StepSizeError."""
    from scara_sim import integrator

    monkeypatch.setattr(integrator, "MIN_STEP", 0.5)  # (the compiled step keeps 1e-10)
    plant = _fric_plant(params, implementation="fast")
    x, tau = _near_reversal(plant)
    with pytest.raises(integrator.StepSizeError, match=(
            r"^integrator: the adaptive step fell below 0.5 of the 0.001 s interval "
            r"\(integrator.tolerance too tight\?\)$")):
        plant.step(plant.new_data(), x, tau, 1e-3)
