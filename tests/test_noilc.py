"""Norm-optimal ILC, the lifted-model floor of the other laws, and the error between
samples. Oracles: a stacked least-squares solve (scipy), the nonlinear runs themselves
for the dense fixed-point solve, and the B-spline path evaluated between the samples."""

import dataclasses
import re

import numpy as np
import pytest
from _sim_helpers import short_reference
from scipy.linalg import lstsq

from scara_control import engine
from scara_control.config import load_experiment
from scara_control.controllers import make_controller, nominal_model
from scara_control.lifted import NonMonotoneError, learning_floor, norm_optimal_gain

def paper_plant_exact(law: str, iterations: int, **extra: object) -> engine.Setup:
    """The paper's model structure as the plant (point-mass bars, no end-effector inertia,
    no friction), the controller's masses exact: the study's 'paper plant'."""
    from scara_study.diagnosis import plant_overrides

    overrides = plant_overrides("paper")
    assert overrides["model.bar_inertia"] == "lumped" and overrides["friction.coulomb"] == 0.0
    cfg = load_experiment(iterations=iterations,
                          overrides={"controller.name": law, **overrides, **extra})
    assert cfg.nominal.m_1 == cfg.robot.m_1 and cfg.nominal_extras.ee_inertia == 0.0
    return engine.build_setup(cfg)


def test_gain_is_the_regularised_least_squares_step():
    rng = np.random.default_rng(3)
    g = np.tril(rng.normal(size=(24, 24)))  # causal, like the lifted loop
    weights = np.full(4, 2.0)
    gain = norm_optimal_gain(g, weights, 1e-2)
    assert gain.w == pytest.approx(1e-2 * np.linalg.norm(
        np.sqrt(np.tile(weights, 6))[:, None] * g, 2) ** 2, rel=1e-12)
    e = rng.normal(size=24)
    root = np.sqrt(np.tile(weights, 6))
    stacked = np.vstack([root[:, None] * g, np.sqrt(gain.w) * np.eye(24)])
    du, *_ = lstsq(stacked, np.concatenate([root * e, np.zeros(24)]))
    np.testing.assert_allclose(gain.learning @ e, du, rtol=1e-9, atol=1e-12)
    assert 0.0 < gain.margin < 1.0


def test_noilc_refuses_a_non_monotone_nominal_loop():
    """Joint weights so uneven that joint 4's error is barely weighted: on the nominal
    model the update then makes the error grow in the 2-norm."""
    exp = load_experiment(iterations=1)
    ref = short_reference(60)
    sampled = dataclasses.replace(exp.sections["noilc"], subsamples=1)
    cfg = dataclasses.replace(exp.controller, name="noilc")
    uneven = dataclasses.replace(sampled, weights=[1.0, 1.0, 1.0, 1e-6])
    model = nominal_model("noilc", exp.nominal, exp.nominal_extras)
    with pytest.raises(NonMonotoneError, match=r"noilc: the nominal lifted loop is not "
                       r"monotone: \|\|I - G L\|\|_2 = \d\.\d{4} > 1 \(noilc\."
                       r"weights \[1\.0, 1\.0, 1\.0, 1e-06\], w = "):
        make_controller(cfg, uneven, ref, model)
    ok = make_controller(cfg, sampled, ref, model)
    assert ok.gain.contraction <= 1.0


def test_noilc_reaches_the_exact_model_limit_on_the_paper_plant():
    setup = paper_plant_exact("noilc", 5, **{"noilc.subsamples": 1})
    errs = engine.run(setup).errors
    assert max(errs[-1].e_max_deg) <= 1e-8  # measured 2.3e-9 deg after 5 iterations
    assert max(errs[0].e_max_deg) > 5e-4  # 7.2e-4: the feedforward alone, exact model
    rms = np.array([i.e_rms_deg for i in errs])
    assert np.all(np.diff(rms, axis=0) < 0.0)


def test_noilc_learns_with_the_default_mismatch():
    """Masses 12-15 % off, end-effector inertia 20 % off: still far below the fuzzy law."""
    cfg = load_experiment(iterations=4, overrides={"controller.name": "noilc"})
    errs = engine.run(engine.build_setup(cfg)).errors
    assert max(errs[-1].e_max_deg) < 2e-5 < 1e-2 < max(errs[0].e_max_deg)  # 8.4e-6 at it. 4


def test_pd_run_lands_on_the_lifted_fixed_point():
    """The dense solve of Gamma (E0 - G u) = 0 on the plant's own lifted loop against 40
    nonlinear iterations of PD-type ILC (measured 0.03 % apart)."""
    from scara_control.gain_design import gain_direction, lifted_response

    setup = paper_plant_exact("pd_ilc", 40)
    res = engine.run(setup)
    ref, c = setup.reference, setup.config.controller
    g = lifted_response(setup.plant.model, ref.q, ref.dq, ref.ddq, c.kp0, c.kd0, ref.dt)
    first = res.iterations[0]
    e0 = np.hstack([first.e[1:], first.de[1:]])
    pd = setup.config.sections["pd_ilc"]
    gamma = gain_direction(pd.gamma_p, pd.gamma_d, e0.shape[0])
    floor = np.degrees(np.max(np.abs(learning_floor(g, e0, gamma)[:, :4]), axis=0))
    np.testing.assert_allclose(res.errors[-1].e_max_deg, floor, rtol=3e-3)
    assert np.all(floor > 4e-4)  # the floor is far from zero at 1 ms
    # at the fixed point the learning target is zero at the samples, the error is not
    last = res.iterations[-1]
    target = np.array(pd.gamma_p) * last.e + np.array(pd.gamma_d) * last.de
    ratio = np.max(np.abs(target[1:])) / np.max(np.abs(np.array(pd.gamma_p) * last.e))
    assert ratio < 0.03  # measured 0.012 after 40 iterations


# -- continuous-error weighting, the hold floor, the supervisor ---------------------------

def _nominal_and_reference(n: int):  # noqa: ANN202
    exp = load_experiment(iterations=1, overrides={"controller.name": "noilc"})
    return exp, nominal_model("noilc", exp.nominal, exp.nominal_extras), short_reference(n)


def test_dense_rows_against_the_nominal_model_simulated():
    """G's dense rows against central differences of the nominal closed loop integrated
    (RK4, 16 steps per ms) with one held torque added; the sample rows equal
    lifted_response's position rows."""
    from scara_control.gain_design import lifted_dense_positions, lifted_response
    from scara_control.hold_floor import dense_run
    from scara_control.lifted import position_rows
    from scara_sim.plant import FrictionConfig, IntegratorConfig, Plant, PlantConfig

    exp, model, ref = _nominal_and_reference(6)
    c = exp.controller
    g = lifted_dense_positions(model, ref.q, ref.dq, ref.ddq, c.kp0, c.kd0, ref.dt, 4)
    g1 = position_rows(lifted_response(model, ref.q, ref.dq, ref.ddq, c.kp0, c.kd0, ref.dt))
    np.testing.assert_allclose(g.reshape(5, 4, 4, 20)[:, -1].reshape(20, 20), g1,
                               rtol=1e-9, atol=1e-15)
    plant = Plant(model, PlantConfig(friction=FrictionConfig(viscous=0.0, coulomb=0.0),
                                     integrator=IntegratorConfig(substeps=4,
                                                                 method="reduced")))
    xd = np.hstack([ref.q, ref.dq])
    kp, kd = np.array(c.kp0), np.array(c.kd0)

    def run(col: int, d: float):  # noqa: ANN202
        u = np.zeros(20)
        u[col] = d
        return dense_run(plant, xd[0], lambda n, x: model.inverse(ref.q[n], ref.dq[n],
                                                                  ref.ddq[n])
                         + kp * (xd[n, :4] - x[:4]) + kd * (xd[n, 4:] - x[4:])
                         + u[4 * n:4 * n + 4], 5, ref.dt, 4).q.ravel()
    for col in (1, 6, 14):  # inputs of intervals 0, 1, 3
        fd = (run(col, 1e-2) - run(col, -1e-2)) / 2e-2
        np.testing.assert_allclose(g[:, col], fd, rtol=0, atol=3e-3 * np.abs(fd).max())


def test_continuous_design_is_the_dense_least_squares_step():
    """du = L e_s + c against scipy's lstsq on the stacked dense problem with the dense
    error e_hat = z + G G_s^-1 e_s written out; on a linear plant the law reaches the
    weighted dense least-squares optimum (not e_s = 0)."""
    from scara_control.lifted import ContinuousDesign, dense_weights

    rng = np.random.default_rng(5)
    s, m = 6, 3
    g = np.zeros((4 * m * s, 4 * s))
    for n in range(s):  # causal: interval n's rows see inputs 0..n
        g[4 * m * n:4 * m * (n + 1), :4 * (n + 1)] = rng.normal(size=(4 * m, 4 * (n + 1)))
    e0 = rng.normal(size=4 * m * s)
    g_s = g.reshape(s, m, 4, 4 * s)[:, -1].reshape(4 * s, 4 * s)
    rows = (np.arange(4 * m * s) // 4) % m == m - 1
    z = e0 - g @ np.linalg.solve(g_s, e0[rows])
    wd = dense_weights(np.array([1.0, 2.0, 1.0, 0.5]), 3.0, m, s)
    design = ContinuousDesign(g, z, wd, m)
    gain = design.gain(1e-2)
    e_s = rng.normal(size=4 * s)
    e_hat = z + g @ np.linalg.solve(g_s, e_s)
    root = np.sqrt(wd)
    stacked = np.vstack([root[:, None] * g, np.sqrt(gain.w) * np.eye(4 * s)])
    du, *_ = lstsq(stacked, np.concatenate([root * e_hat, np.zeros(4 * s)]))
    np.testing.assert_allclose(gain.learning @ e_s + gain.offset, du, rtol=1e-8, atol=1e-10)
    assert design.score(e_s) == pytest.approx(np.sqrt(e_hat @ (wd * e_hat) / wd.sum()),
                                              rel=1e-9)
    u = np.zeros(4 * s)
    for _ in range(300):  # the linear plant E(u) = E0 - G u, seen at the samples only
        u += gain.learning @ (e0 - g @ u)[rows] + gain.offset
    best, *_ = lstsq(root[:, None] * g, root * e0)
    np.testing.assert_allclose(u, best, rtol=1e-6, atol=1e-8)
    assert np.max(np.abs((e0 - g @ u)[rows])) > 0.1  # the samples are traded, not zeroed


def test_continuous_law_needs_the_path_config():
    from types import SimpleNamespace

    exp, model, ref = _nominal_and_reference(8)
    bare = SimpleNamespace(**{k: getattr(ref, k) for k in ("t", "q", "dq", "ddq", "dt",
                                                            "n_samples")})
    cfg = dataclasses.replace(exp.controller, name="noilc")
    dense = dataclasses.replace(exp.sections["noilc"], subsamples=8)
    with pytest.raises(ValueError, match=r"^noilc\.subsamples > 1 needs the reference's "
                       r"PathConfig \(reference\.config\)$"):
        make_controller(cfg, dense, bare, model)


def test_hold_floor_against_scipy_least_squares():
    """The floor on a short piece of the path (8 intervals, 4 points each, the 1 ms plant
    with 8 sub-steps): scipy's least_squares on the same plant (its own finite-difference
    Jacobian, no lifted algebra) finds no lower cost, and random held inputs around the
    floor never beat it."""
    from scipy.optimize import least_squares

    from scara_control.hold_floor import dense_path, dense_run, hold_floor, point_plant
    from scara_control.stability import gain_matrix
    from scara_sim.kinematics import Kinematics

    from scara_sim.plant import make_plant

    exp, model, ref = _nominal_and_reference(9)
    true = make_plant(exp.plant, exp.robot)
    kin, c = Kinematics(exp.robot), exp.controller
    tau = np.array([model.inverse(*a) for a in zip(ref.q, ref.dq, ref.ddq)])
    base = 0.5 * (tau[:-1] + tau[1:])  # the controller's averaged feedforward
    fl = hold_floor(true, ref, kin, c.kp0, c.kd0, base, points=4, per_ms=8,
                    jacobian_per_ms=4)
    plant = point_plant(true, 4, 8)
    qd = dense_path(ref.config, kin, 8, 4)
    k = np.hstack([gain_matrix(c.kp0, 4), gain_matrix(c.kd0, 4)])
    xd = np.hstack([ref.q, ref.dq])

    def residual(u: np.ndarray) -> np.ndarray:
        uu = u.reshape(8, 4)
        run = dense_run(plant, xd[0], lambda n, x: base[n] + k @ (xd[n] - x) + uu[n],
                        8, ref.dt, 4)
        return (qd - run.q).ravel() * 1e6  # micro-radians: scipy's default tolerances
    sol = least_squares(residual, np.zeros(32), diff_step=1e-6, xtol=1e-12, ftol=1e-12)
    floor_cost = float(np.mean(fl.error ** 2))
    assert np.mean(residual(fl.u.ravel()) ** 2) * 1e-12 == pytest.approx(floor_cost,
                                                                          rel=1e-9)
    assert floor_cost <= np.mean(sol.fun ** 2) * 1e-12 * (1 + 1e-4)
    assert floor_cost < 1e-3 * fl.costs[0]  # far below the feedforward's own error
    rng = np.random.default_rng(0)
    for scale in (1e-4, 1e-3):  # N m
        for _ in range(3):
            trial = residual(fl.u.ravel() + scale * rng.normal(size=32))
            assert np.mean(trial ** 2) * 1e-12 > floor_cost


def test_supervisor_keeps_a_diverging_run_bounded():
    """MuJoCo's implicitfast mj_step at 1 ms (compliance the nominal model lacks) on the
    path's first 100 samples: today's law diverges 2.5x per iteration from iteration 4;
    the supervisor rolls back and raises w, and E_rms after 40 iterations is its best
    (measured: rises at iterations 5 and 10, then learning at w_rel 1e-2, still falling)."""
    pytest.importorskip("mujoco")
    from scara_sim.plant import make_plant

    ref = short_reference(100)
    base = {"controller.name": "noilc", "engine": "mujoco",
            "mujoco.integrator": "implicitfast", "noilc.subsamples": 1,
            "controller.stability.divergence_limit": 10.0, "dense_points": 1}
    plant = None

    def run(iterations: int, **extra: object):  # noqa: ANN202
        nonlocal plant
        cfg = load_experiment(iterations=iterations, overrides={**base, **extra})
        plant = make_plant(cfg.plant, cfg.robot) if plant is None else plant
        setup = engine.build_setup(cfg, reference=ref, plant=plant, dense_q_d=ref.q)
        res = engine.run(setup)
        return setup.controller, np.array([e.e_rms_deg for e in res.errors])

    _, off = run(9, **{"noilc.supervisor": False,
                       "noilc.averaging": False})
    assert off[-1].max() > 50.0 * off.min(axis=0).max()  # measured 9.8e-3 vs 1.2e-4 deg
    ctrl, on = run(40)
    assert np.all(on[-1] <= 1.1 * on.min(axis=0))
    # with averaging (its gain decays from the first rise) one raise suffices (w_rel 1e-3);
    # without it (averaging off) two (measured)
    sup = [e for e in ctrl.events if e["action"] != "average"]
    assert [e["action"] for e in sup] == ["rollback", "raise_w"]
    assert ctrl.learning and ctrl.w_rel == pytest.approx(1e-3)
    assert sup[1]["w"] == pytest.approx(10.0 * sup[0]["w"])
    ctrl, stop = run(10, **{"noilc.max_raises": 0, "noilc.averaging": False})
    assert [e["action"] for e in ctrl.events] == ["rollback", "stop_learning"]
    assert re.fullmatch(r"noilc: learning stopped at iteration 5: error score \S+ deg > "
                        r"1\.1 x the best \S+ deg \(iteration 3\) after 0 raises of w; "
                        r"keeping iteration 3's memory", ctrl.events[1]["reason"])
    assert not ctrl.learning
    np.testing.assert_allclose(stop[5:], np.tile(stop[2], (5, 1)), rtol=1e-6)  # replays 3


# -- averaging across iterations (sensor noise) ------------------------------------------
def _noisy_short_run(iterations: int, **extra: object):  # noqa: ANN202
    """noilc on the path's first 80 samples with 10x the configured position noise (so the
    noise, not the model mismatch, limits the error after 3 iterations). The supervisor is
    off: on this short path (320 noisy values) its 1.1 x rise test fires on the score's
    noise (measured: a rollback at iteration 7 without averaging, 9 with it)."""
    ref = short_reference(80)
    cfg = load_experiment(iterations=iterations, overrides={
        "controller.name": "noilc", "sensor.noise_enabled": True, "sensor.noise_q": 1e-5,
        "sensor.quantization_enabled": True, "dense_points": 1,
        "noilc.supervisor": False, **extra})
    setup = engine.build_setup(cfg, reference=ref, dense_q_d=ref.q)
    res = engine.run(setup)
    return setup.controller, np.array([np.sqrt(np.mean(r.e_true ** 2)) for r in
                                       res.iterations])


def test_averaging_removes_the_learned_copy_of_the_noise():
    """Without averaging the update copies each iteration's measured noise into the next
    input (true error ~ the noise); with 1 / (j + 1) the copy averages out. Oracle: the
    same run with averaging off, and the 1 / sqrt(j + 1) law of a mean of j + 1 draws."""
    off_ctrl, off = _noisy_short_run(12, **{"noilc.averaging": False})
    on_ctrl, on = _noisy_short_run(12)
    assert off_ctrl.events == [] and off_ctrl.learning_scale == 1.0
    (ev,) = on_ctrl.events
    assert ev["action"] == "average" and ev["iteration"] == 5
    assert re.fullmatch(r"error score \S+ deg > 0\.99 x the previous \S+ deg: learning "
                        r"gain 1 / \(j \+ 1\) from here \(floor 0\.05\)", ev["reason"])
    assert on_ctrl.averaged == 8 and on_ctrl.learning_scale == pytest.approx(1.0 / 9.0)
    np.testing.assert_array_equal(on[:5], off[:5])  # identical up to the stall
    # measured: off 9.4e-6 rad rms over the last 4 iterations, on 4.8e-6 (ratio 0.51): a
    # mean of 5..8 noise copies (<= 1 / sqrt(5) = 0.45 of one) plus the model's residual
    assert np.mean(on[-4:]) < 0.6 * np.mean(off[-4:])


def test_averaging_leaves_a_falling_noise_free_run_unchanged():
    """No noise: the score falls every iteration, averaging never starts, and the memory
    is bit-for-bit that of the law without it."""
    ref = short_reference(80)
    mem = []
    for avg in (True, False):
        cfg = load_experiment(iterations=6, overrides={
            "controller.name": "noilc", "noilc.averaging": avg,
            "dense_points": 1})
        setup = engine.build_setup(cfg, reference=ref, dense_q_d=ref.q)
        engine.run(setup)
        assert setup.controller.events == [] and setup.controller.learning_scale == 1.0
        mem.append(setup.controller.memory.get("u").copy())
    np.testing.assert_array_equal(mem[0], mem[1])
