"""Control laws, controller configuration, disturbances and the sensor model."""

import dataclasses

import numpy as np
import pytest
from _sim_helpers import short_reference

from scara_control.config import (UnknownControllerError, build_controller_config,
                                  build_law_configs, controller_names, load_experiment)
from scara_control.controllers import ControllerError, make_controller
from scara_common.config import ParameterError
from scara_sim.disturbance import (Disturbance, DisturbanceConfig, NonPeriodicConfig,
                                   PeriodicConfig, RandomPhaseConfig, Sensor, SensorConfig)
from scara_sim.lumped import LumpedDynamics
from scara_sim.params import load_robot_params

N = 40


@pytest.fixture(scope="module")
def exp():
    return load_experiment(iterations=2)


@pytest.fixture(scope="module")
def ref():
    return short_reference(N)


@pytest.fixture(scope="module")
def nominal(exp):
    return LumpedDynamics(exp.nominal)


SHARED = {f.name for f in dataclasses.fields(build_controller_config({}))}


def ctrl_of(exp, ref, nominal, **changes):
    """The law controller.name (with `changes`: shared fields to ControllerConfig, the
    rest to the law's own config)."""
    cfg = dataclasses.replace(exp.controller, **{k: v for k, v in changes.items()
                                                 if k in SHARED})
    law = dataclasses.replace(exp.sections[cfg.name], **{k: v for k, v in changes.items()
                                                         if k not in SHARED})
    return make_controller(cfg, law, ref, nominal, exp.sections)


def fa(exp):
    return exp.sections["fuzzy_adaptive_ilc"]


def test_unknown_controller_lists_installed_names(exp):
    names = ", ".join(controller_names())
    assert {"fuzzy_adaptive_ilc", "d_ilc", "pd_ilc", "ocl_pd_ilc", "noilc",
            "feedforward_pd"} <= set(controller_names())
    with pytest.raises(UnknownControllerError,
                       match=f"^unknown controller 'no_such_law'; installed laws: {names}$"):
        build_controller_config({"controller.name": "no_such_law"})
    with pytest.raises(UnknownControllerError, match="unknown controller 'x'"):
        load_experiment(overrides={"controller.name": "x"})


def test_config_messages():
    with pytest.raises(ParameterError,
                       match=r"'fuzzy_adaptive_ilc.adaptive.alpha' needs 5 entries"):
        build_law_configs({"fuzzy_adaptive_ilc.adaptive.alpha": [82.0] * 4}, "d_ilc")
    with pytest.raises(ParameterError, match=r"^unknown parameter 'pd_ilc.gamma'$"):
        load_experiment(overrides={"pd_ilc.gamma": [1.0] * 4})
    with pytest.raises(ParameterError, match="unknown parameter 'controller.gain'"):
        build_controller_config({"controller.gain": 1.0})
    with pytest.raises(ParameterError, match=r"unknown parameter 'plant.x' \(no node of the "
                       r"cell has 'plant' parameters\)"):
        load_experiment(overrides={"plant.x": 1})


def test_default_scenario_mismatch(exp):
    robot = load_robot_params()
    for name in ("m_b", "m_l", "m_1", "m_2"):
        off = abs(getattr(exp.nominal, name) / getattr(robot, name) - 1.0)
        assert off >= 0.10 - 1e-9, name
    assert not exp.scenario.disturbance.any_enabled and not exp.scenario.sensor.any_enabled


def test_feedforward_pd_on_reference_is_model_torque(exp, ref, nominal):
    c = ctrl_of(exp, ref, nominal, name="feedforward_pd", feedforward_sampling="start")
    c.reset_iteration()
    n = 17
    tau = c.command(n, ref.q[n], ref.dq[n])
    assert tau == pytest.approx(nominal.inverse(ref.q[n], ref.dq[n], ref.ddq[n]), rel=1e-12)
    e = np.array([1e-3, 0, 0, -2e-3])
    tau2 = c.command(n, ref.q[n] - e, ref.dq[n])
    assert tau2 - tau == pytest.approx(np.array(exp.controller.kp0) * e, rel=1e-9)
    with pytest.raises(ControllerError, match=r"sample 40 outside 0..39"):
        c.command(N, ref.q[0], ref.dq[0])


def _feed(c, ref, e, de):
    c.reset_iteration()
    for n in range(N - 1):
        c.command(n, ref.q[n] - e[n], ref.dq[n] - de[n])
    c.observe(N - 1, ref.q[-1] - e[-1], ref.dq[-1] - de[-1])
    c.end_iteration()


@pytest.mark.parametrize("name", ["d_ilc", "pd_ilc", "ocl_pd_ilc"])
def test_ilc_updates_use_shifted_errors(exp, ref, nominal, name):
    c = ctrl_of(exp, ref, nominal, name=name)
    rng = np.random.default_rng(1)
    e, de = rng.normal(size=(N, 4)) * 1e-4, rng.normal(size=(N, 4)) * 1e-3
    _feed(c, ref, e, de)
    law = exp.sections[name]
    if name == "d_ilc":
        expect = np.array(law.gamma_d) * de[1:]
    elif name == "pd_ilc":
        expect = np.array(law.gamma_p) * e[1:] + np.array(law.gamma_d) * de[1:]
    else:  # Eq. 7a: tau_fore = Kp e_k + Kd de_k
        expect = law.gain * (np.array(exp.controller.kp0) * e[1:]
                                 + np.array(exp.controller.kd0) * de[1:])
    u = c.memory.get("u")
    np.testing.assert_allclose(u[:-1], expect, rtol=1e-8, atol=1e-9)
    assert np.all(u[-1] == 0.0) and c.memory.iterations == 1
    # next iteration applies it: command at n includes u(n)
    c.reset_iteration()
    n = 5
    base = ctrl_of(exp, ref, nominal, name=name)
    base.reset_iteration()
    diff = c.command(n, ref.q[n], ref.dq[n]) - base.command(n, ref.q[n], ref.dq[n])
    np.testing.assert_allclose(diff, u[n], rtol=1e-8, atol=1e-9)


def test_fuzzy_adaptive_eq10_current_iteration(exp, ref, nominal):
    c = ctrl_of(exp, ref, nominal, fuzzy_enabled=False,
                adaptive=dataclasses.replace(fa(exp).adaptive, current_iteration=True),
                backbone=False)
    ad, rb = fa(exp).adaptive, fa(exp).robust
    rng = np.random.default_rng(2)
    e, de = rng.normal(size=(N, 4)) * 1e-4, rng.normal(size=(N, 4)) * 1e-3
    c.reset_iteration()
    n = 9
    tau = c.command(n, ref.q[n] - e[n], ref.dq[n] - de[n])
    y = de[n] + ad.lam * e[n]
    sat = np.clip(y / rb.sat_width, -1, 1)
    zeta = np.column_stack([c.phi[n], sat])
    gamma = np.array(ad.alpha) * (zeta.T @ y)  # gamma_0 = alpha zeta^T y_0 (Eq. 20)
    expect = (c.tau_ff[n] + np.array(exp.controller.kp0) * e[n]
              + np.array(exp.controller.kd0) * de[n] + zeta @ gamma + np.array(rb.d) * sat)
    np.testing.assert_allclose(tau, expect, rtol=1e-9, atol=1e-9)
    c.end_iteration()
    np.testing.assert_allclose(c.memory.get("gamma")[n], gamma, rtol=1e-8, atol=1e-12)
    assert np.all(c.memory.get("gamma")[n + 1] == 0.0)


def test_normalised_regressor_from_the_raw_regressor(exp, ref, nominal):
    """adaptive.normalize: each column of Phi (Property 3's regressor, rebuilt here from the
    nominal model) scaled to unit peak norm, then the whole to peak lambda_max(Phi Phi^T)
    = 1, so alpha is the peak learning gain on y. The peak is attained (equal to 1 to
    rounding), not merely bounded."""
    c = ctrl_of(exp, ref, nominal, fuzzy_enabled=False)
    raw = np.array([nominal.regressor(q, dq, a) for q, dq, a in zip(ref.q, ref.dq, ref.ddq)])
    unit = raw / np.max(np.linalg.norm(raw, axis=1), axis=0)
    lam_unit = np.array([np.linalg.eigvalsh(p @ p.T).max() for p in unit])
    np.testing.assert_allclose(c.phi, unit / np.sqrt(lam_unit.max()), rtol=1e-12, atol=0)
    lam = np.array([np.linalg.eigvalsh(p @ p.T).max() for p in c.phi])
    assert lam.max() == pytest.approx(1.0, abs=1e-12)
    assert lam.min() < 0.9  # varies along the path: the scale is one number, not per sample


def test_fuzzy_adaptive_eq10_deferred(exp, ref, nominal):
    """current_iteration false (default): gamma_k(n) = gamma_k-1(n) + alpha zeta(n)^T
    y(n + 1) applied at the iteration's end; the commands of iteration k use gamma_k-1."""
    ad, rb = fa(exp).adaptive, fa(exp).robust
    assert not ad.current_iteration and fa(exp).shift == 1
    c = ctrl_of(exp, ref, nominal, fuzzy_enabled=False,
                backbone=False)
    rng = np.random.default_rng(7)
    e, de = rng.normal(size=(N, 4)) * 1e-4, rng.normal(size=(N, 4)) * 1e-3
    kp0, kd0, alpha = (np.array(v) for v in (exp.controller.kp0, exp.controller.kd0, ad.alpha))
    y = de + ad.lam * e
    sat = np.clip(y / rb.sat_width, -1, 1)
    c.reset_iteration()
    for n in range(N - 1):
        tau = c.command(n, ref.q[n] - e[n], ref.dq[n] - de[n])
        expect = c.tau_ff[n] + kp0 * e[n] + kd0 * de[n] + np.array(rb.d) * sat[n]  # gamma_0 = 0
        np.testing.assert_allclose(tau, expect, rtol=1e-12, atol=1e-12)
    c.observe(N - 1, ref.q[-1] - e[-1], ref.dq[-1] - de[-1])
    c.end_iteration()
    gamma = np.zeros((N, 5))
    for n in range(N - 1):
        zeta = np.column_stack([c.phi[n], sat[n]])  # zeta at the commanded sample n
        gamma[n] = alpha * (zeta.T @ y[n + 1])  # y one sample later (Eq. 10, shifted)
    # atol: sums of terms ~1 that cancel to small entries (measured 8e-13)
    np.testing.assert_allclose(c.memory.get("gamma"), gamma, rtol=1e-9, atol=1e-11)
    # iteration 2 applies it: the command at n carries zeta(n) gamma_1(n)
    c.reset_iteration()
    n = 12
    tau = c.command(n, ref.q[n] - e[n], ref.dq[n] - de[n])
    zeta = np.column_stack([c.phi[n], sat[n]])
    expect = (c.tau_ff[n] + kp0 * e[n] + kd0 * de[n] + np.array(rb.d) * sat[n]
              + zeta @ gamma[n])
    np.testing.assert_allclose(tau, expect, rtol=1e-12, atol=1e-12)


def test_switches_remove_terms(exp, ref, nominal):
    off = ctrl_of(exp, ref, nominal, fuzzy_enabled=False, feedforward=False,
                  adaptive=dataclasses.replace(fa(exp).adaptive, enabled=False),
                  robust=dataclasses.replace(fa(exp).robust, enabled=False))
    off.reset_iteration()
    e, de = np.full(4, 1e-4), np.full(4, -1e-3)
    tau = off.command(3, ref.q[3] - e, ref.dq[3] - de)
    np.testing.assert_allclose(tau, np.array(exp.controller.kp0) * e
                               + np.array(exp.controller.kd0) * de, rtol=1e-12)


def test_fuzzy_gains_enter_the_law(exp, ref, nominal):
    from scara_control.fuzzy import FuzzyScheduler
    c = ctrl_of(exp, ref, nominal,
                adaptive=dataclasses.replace(fa(exp).adaptive, enabled=False),
                robust=dataclasses.replace(fa(exp).robust, enabled=False))
    c.reset_iteration()
    e, de = np.array([0.01, -0.002, 0.0, 0.004]), np.array([0.02, 0.0, -0.005, 0.01])
    tau = c.command(4, ref.q[4] - e, ref.dq[4] - de)
    g = FuzzyScheduler(exp.fuzzy).gains(e, de)
    expect = c.tau_ff[4] + (np.array(exp.controller.kp0) + g.d_kp) * e + \
        (np.array(exp.controller.kd0) + g.d_kd) * de
    np.testing.assert_allclose(tau, expect, rtol=1e-9, atol=1e-9)


def test_disturbances(ref):
    t, qd, dqd = ref.t, ref.q, ref.dq
    cfg = DisturbanceConfig(PeriodicConfig(True, [1.0, 2.0, 0.0, 0.5], 30.0, 0.3),
                            NonPeriodicConfig(True, 2.0, 1.0))
    d = Disturbance(cfg, t, qd, dqd, seed=3)
    n = 11
    expect = np.array([1.0, 2.0, 0.0, 0.5]) * np.sin(30.0 * t[n] + 0.3) + \
        2.0 * np.sin(qd[n]) - np.sin(dqd[n])
    np.testing.assert_allclose(d.torque(n, 1), expect, rtol=1e-12)
    np.testing.assert_array_equal(d.table(1), d.table(7))  # repeats every iteration
    rp = Disturbance(DisturbanceConfig(random_phase=RandomPhaseConfig(True)), t, qd, dqd, 3)
    assert not np.allclose(rp.table(1), rp.table(2))  # phase changes per iteration
    again = Disturbance(DisturbanceConfig(random_phase=RandomPhaseConfig(True)), t, qd, dqd, 3)
    np.testing.assert_array_equal(rp.table(2), again.table(2))  # but is reproducible
    assert 0.0 <= rp.phase(5) < 2 * np.pi
    with pytest.raises(ParameterError, match="'disturbance.periodic.amplitude' needs 4"):
        DisturbanceConfig(PeriodicConfig(True, [1.0]))


def test_sensor_noise_and_quantization():
    q, dq = np.array([0.1, -0.2, 0.3, 1e-9]), np.zeros(4)
    quant = Sensor(SensorConfig(quantization_enabled=True, counts_per_rev=1000))
    qm, dqm = quant.measure(q, dq, 1)
    step = 2 * np.pi / 1000
    assert np.all(np.abs(qm - q) <= step / 2 + 1e-15)
    np.testing.assert_allclose(qm / step, np.round(qm / step), atol=1e-9)
    assert qm[3] == 0.0
    noisy = Sensor(SensorConfig(noise_enabled=True, noise_q=1e-3, noise_dq=1e-2), seed=4)
    a = [noisy.measure(q, dq, 1, n)[0] for n in range(200)]
    b = Sensor(SensorConfig(noise_enabled=True, noise_q=1e-3, noise_dq=1e-2), seed=4)
    assert np.array_equal(b.measure(q, dq, 1, 57)[0], a[57])  # indexed by (iteration, n)
    assert np.std(np.array(a) - q) == pytest.approx(1e-3, rel=0.15)
    assert not np.array_equal(noisy.measure(q, dq, 2, 57)[0], a[57])
    with pytest.raises(ValueError, match=r"sensor sample 5000 outside 0..4095"):
        noisy.measure(q, dq, 1, 5000)


def test_backbone_learns_eq6_with_fuzzy_gains_and_q_filter(exp, ref, nominal):
    from scara_control.controllers import q_filter
    off = dataclasses.replace(fa(exp).adaptive, enabled=False)
    rob = dataclasses.replace(fa(exp).robust, enabled=False)
    c = ctrl_of(exp, ref, nominal, adaptive=off, robust=rob)
    rng = np.random.default_rng(5)
    e, de = rng.normal(size=(N, 4)) * 1e-4, rng.normal(size=(N, 4)) * 1e-3
    _feed(c, ref, e, de)
    ilc = fa(exp)
    raw = np.zeros((N, 4))  # Eq. 6-7a with the Eq. 8 gains recorded at each sample
    raw[:-1] = ilc.backbone_gain * (c.kp_used[1:] * e[1:] + c.kd_used[1:] * de[1:])
    np.testing.assert_allclose(c.memory.get("u"), q_filter(raw, ilc.q_cutoff, ref.dt),
                               rtol=1e-9, atol=1e-12)
    assert not np.allclose(c.kp_used, exp.controller.kp0)  # fuzzy-tuned gains were used


@pytest.mark.parametrize("f", [5.0, 13.3, 26.6, 40.0, 53.2, 80.0])
def test_q_filter_is_the_zero_phase_butterworth(f):
    """Steady-state gain and phase of q_filter against the analytic Butterworth: order n = 2
    forward-backward gives |H|^2 = 1 / (1 + (w / wc)^(2n)) with zero phase; the digital
    filter (bilinear transform) reads w / wc as tan(w dt / 2) / tan(wc dt / 2). Measured:
    agreement to 2e-15 relative, phase below 1e-15 rad."""
    from scara_control.controllers import q_filter
    dt, fc, order = 1e-3, 26.6, 2
    t = np.arange(4000) * dt
    w = 2 * np.pi * f
    y = q_filter(np.column_stack([np.sin(w * t)] * 4), fc, dt)
    mid = slice(1000, 3000)  # away from the ends (padding transients)
    basis = np.column_stack([np.sin(w * t[mid]), np.cos(w * t[mid])])
    (a_sin, a_cos), *_ = np.linalg.lstsq(basis, y[mid, 0], rcond=None)
    ratio = np.tan(w * dt / 2) / np.tan(2 * np.pi * fc * dt / 2)
    expect = 1.0 / (1.0 + ratio ** (2 * order))
    assert np.hypot(a_sin, a_cos) == pytest.approx(expect, rel=1e-10)
    assert abs(np.arctan2(a_cos, a_sin)) < 1e-10
    np.testing.assert_array_equal(y[:, 0], y[:, 3])  # joints filtered alike, independently


def test_feedforward_average_holds_the_mean_of_the_interval_ends(exp, ref, nominal):
    """feedforward_sampling 'average': tau_ff over [t_n, t_n+1] is the mean of the model
    torques at both ends (trapezoid); 'start' holds the one at t_n."""
    avg = ctrl_of(exp, ref, nominal, name="feedforward_pd")  # the default
    start = ctrl_of(exp, ref, nominal, name="feedforward_pd", feedforward_sampling="start")
    assert exp.controller.feedforward_sampling == "average"
    model = [nominal.inverse(ref.q[n], ref.dq[n], ref.ddq[n]) for n in (16, 17, 18)]
    for c, want in ((avg, 0.5 * (model[1] + model[2])), (start, model[1])):
        c.reset_iteration()
        assert c.command(17, ref.q[17], ref.dq[17]) == pytest.approx(want, rel=1e-12)
    assert not np.allclose(model[1], model[2], rtol=1e-6)
    with pytest.raises(ParameterError, match="feedforward_sampling"):
        build_controller_config({"controller.feedforward_sampling": "middle"})


@pytest.mark.parametrize("changes", [{}, {"fuzzy_enabled": False},
                                     {"robust_off": True, "backbone_off": True},
                                     {"exact_fuzzy": True}])
def test_fused_law_is_the_general_law(exp, changes):
    """The default fuzzy adaptive law runs fused (plain floats, memory terms summed once per
    iteration); three iterations of the plant with both disturbances give the general
    path's torques and errors to rounding (measured: 6e-12 N m of 36, 2e-16 rad)."""
    from scara_control.config import load_experiment
    from scara_control.engine import build_setup, run_iteration

    over = {"disturbance.periodic.enabled": True, "disturbance.non_periodic.enabled": True}
    if changes.get("robust_off"):
        over["fuzzy_adaptive_ilc.robust.enabled"] = False
    if changes.get("backbone_off"):
        over["fuzzy_adaptive_ilc.backbone"] = False
    if "fuzzy_enabled" in changes:
        over["fuzzy_adaptive_ilc.fuzzy_enabled"] = False
    if changes.get("exact_fuzzy"):
        over["fuzzy.evaluation"] = "exact"
    runs = []
    for fused in (True, False):
        s = build_setup(load_experiment(iterations=3, overrides=over))
        assert s.controller.fused
        s.controller.fused = fused
        runs.append([run_iteration(s.controller, s.simulator, s.reference, k)
                     for k in range(1, 4)])
    for a, b in zip(*runs):
        np.testing.assert_allclose(a.tau, b.tau, rtol=0, atol=2e-11)
        np.testing.assert_allclose(a.e, b.e, rtol=0, atol=1e-15)
    assert np.max(np.abs(runs[0][-1].tau)) > 10.0


def test_fused_law_needs_the_reference_regressor_and_deferred_update(exp, ref, nominal):
    for ad in (dataclasses.replace(fa(exp).adaptive, current_iteration=True),
               dataclasses.replace(fa(exp).adaptive, regressor_at="measured")):
        assert not ctrl_of(exp, ref, nominal, adaptive=ad).fused
    assert ctrl_of(exp, ref, nominal).fused
