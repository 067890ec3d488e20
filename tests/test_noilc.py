"""Norm-optimal ILC, the lifted-model floor of the other laws, and the error between
samples. Oracles: a stacked least-squares solve (scipy), the nonlinear runs themselves
for the dense fixed-point solve, and the B-spline path evaluated between the samples."""

import dataclasses

import numpy as np
import pytest
from _sim_helpers import short_reference
from scipy.linalg import lstsq

from scara_control import engine
from scara_control.config import load_experiment
from scara_control.controllers import make_controller, nominal_model
from scara_control.lifted import NonMonotoneError, learning_floor, norm_optimal_gain

def paper_plant_exact(law: str, iterations: int) -> engine.Setup:
    """The paper's model structure as the plant (point-mass bars, no end-effector inertia,
    no friction), the controller's masses exact: the study's 'paper plant'."""
    from scara_control.diagnosis import plant_overrides

    overrides = plant_overrides("paper")
    assert overrides["model.bar_inertia"] == "lumped" and overrides["friction.coulomb"] == 0.0
    cfg = load_experiment(iterations=iterations,
                          overrides={"controller.name": law, **overrides})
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
    cfg = dataclasses.replace(exp.controller, name="noilc", noilc=dataclasses.replace(
        exp.controller.noilc, weights=[1.0, 1.0, 1.0, 1e-6]))
    model = nominal_model("noilc", exp.nominal, exp.nominal_extras)
    with pytest.raises(NonMonotoneError, match=r"noilc: the nominal lifted loop is not "
                       r"monotone: \|\|I - G L\|\|_2 = \d\.\d{4} > 1 \(controller\.noilc\."
                       r"weights \[1\.0, 1\.0, 1\.0, 1e-06\], w = "):
        make_controller(cfg, ref, model)
    ok = make_controller(dataclasses.replace(cfg, noilc=exp.controller.noilc), ref, model)
    assert ok.gain.contraction <= 1.0


def test_noilc_reaches_the_exact_model_limit_on_the_paper_plant():
    setup = paper_plant_exact("noilc", 5)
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
    gamma = gain_direction(c.ilc.pd_gamma_p, c.ilc.pd_gamma_d, e0.shape[0])
    floor = np.degrees(np.max(np.abs(learning_floor(g, e0, gamma)[:, :4]), axis=0))
    np.testing.assert_allclose(res.errors[-1].e_max_deg, floor, rtol=3e-3)
    assert np.all(floor > 4e-4)  # the floor is far from zero at 1 ms
    # at the fixed point the learning target is zero at the samples, the error is not
    last = res.iterations[-1]
    target = np.array(c.ilc.pd_gamma_p) * last.e + np.array(c.ilc.pd_gamma_d) * last.de
    ratio = np.max(np.abs(target[1:])) / np.max(np.abs(np.array(c.ilc.pd_gamma_p) * last.e))
    assert ratio < 0.03  # measured 0.012 after 40 iterations


def test_between_samples_against_the_path():
    from scara_control.intersample import inter_sample_errors
    from scara_sim.kinematics import Kinematics

    def record(substeps):  # noqa: ANN001, ANN202
        cfg = load_experiment(iterations=1, overrides={"controller.name": "pd_ilc",
                                                       "integrator.substeps": substeps})
        setup = engine.build_setup(cfg)
        return cfg, setup, engine.run(setup).iterations[0]

    cfg, setup, rec = record(1)
    kin = Kinematics(cfg.robot)
    one = inter_sample_errors(rec, setup.plant, cfg.path, kin, substeps=1)
    # one sub-step: the sub-step times are the samples, so the sampled E_max comes back
    np.testing.assert_allclose(one.e_max_deg, rec.errors.e_max_deg, rtol=1e-9)
    assert one.end_mismatch < 1e-9
    cfg, setup, rec = record(4)
    four = inter_sample_errors(rec, setup.plant, cfg.path, kin, substeps=4)
    assert four.end_mismatch < 1e-9  # the plant's own 4 sub-steps, re-integrated
    assert np.all(np.array(four.e_max_deg) >= np.array(rec.errors.e_max_deg) * (1 - 1e-9))
    with pytest.raises(ValueError, match="substeps must be at least 1, got 0"):
        inter_sample_errors(rec, setup.plant, cfg.path, kin, substeps=0)
