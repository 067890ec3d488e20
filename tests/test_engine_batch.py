"""Batch engine on a shortened grid with the Pinocchio plant: learning, resume, outputs."""

import json

import numpy as np
import pytest
from _sim_helpers import short_reference

from scara_control import engine
from scara_control.config import load_experiment
from scara_control.memory import ILCMemory
from scara_control.stability import UnstableLoopError
from scara_sim.kinematics import Kinematics
from scara_sim.params import load_robot_params
from scara_sim.plant import Plant, load_plant_config
from scara_traj.path import load_path_config, make_reference

N = 60


@pytest.fixture(scope="module")
def ref():
    return short_reference(N)


@pytest.fixture(scope="module")
def plant():
    return Plant(None, load_plant_config(), load_robot_params())


def setup_of(ref, plant, iterations=3, **overrides):
    cfg = load_experiment(iterations=iterations, overrides=overrides)
    return engine.build_setup(cfg, reference=ref, plant=plant)


@pytest.fixture(scope="module")
def full_ref():
    return make_reference(load_path_config(), Kinematics(load_robot_params()))


def test_learning_lowers_rms_and_outputs(full_ref, plant, tmp_path):
    s = setup_of(full_ref, plant, 3, **{"fuzzy_adaptive_ilc.fuzzy_enabled": False})
    res = engine.run(s)
    rms = np.array([it.e_rms_deg for it in res.errors])
    assert np.all(rms[1] < rms[0]) and np.all(rms[2] < rms[1])
    assert res.stability is not None and res.stability.radius_nominal < 1.0
    path = engine.write_run(tmp_path, s, res)
    doc = json.loads(path.read_text())
    assert doc["controller"] == "fuzzy_adaptive_ilc" and doc["engine"] == "batch"
    assert doc["samples"] == 251 and doc["dt"] == pytest.approx(1e-3)
    assert [d["iteration"] for d in doc["iterations"]] == [1, 2, 3]
    assert doc["iterations"][2]["e_rms_deg"] == pytest.approx(list(rms[2]), rel=1e-15)
    assert "disturbance" in doc["scenario"] and "nominal" in doc["scenario"]
    assert (tmp_path / "errors.csv").is_file() and (tmp_path / "memory.npz").is_file()


def test_feedforward_pd_repeats_and_ilc_differs(ref, plant):
    s = setup_of(ref, plant, 2, **{"controller.name": "feedforward_pd"})
    e = s.controller and engine.run(s).errors
    assert e[0].e_rms_deg == e[1].e_rms_deg  # no learning, deterministic plant
    d = engine.run(setup_of(ref, plant, 2, **{"controller.name": "d_ilc"})).errors
    assert d[0].e_rms_deg == e[0].e_rms_deg  # same first iteration (empty memory)
    assert d[1].e_rms_deg != d[0].e_rms_deg


def test_resume_from_saved_memory_is_exact(ref, plant, tmp_path):
    over = {"fuzzy_adaptive_ilc.fuzzy_enabled": False, "disturbance.random_phase.enabled": True,
            "sensor.noise_enabled": True}
    straight = engine.run(setup_of(ref, plant, 3, **over)).errors
    s = setup_of(ref, plant, 2, **over)
    engine.run(s)
    s.controller.memory.save(tmp_path / "mem.npz")
    s2 = setup_of(ref, plant, 3, **over)
    mem = ILCMemory.load(tmp_path / "mem.npz", controller="fuzzy_adaptive_ilc", samples=N)
    s2.controller.memory = mem
    rec = engine.run_iteration(s2.controller, s2.simulator, s2.reference, 3, s2.dense_q_d)
    assert rec.errors == straight[2]


def test_unstable_configuration_is_refused(ref, plant):
    s = setup_of(ref, plant, 1, **{"fuzzy_adaptive_ilc.fuzzy_enabled": False,
                                   "fuzzy_adaptive_ilc.adaptive.normalize": False,
                                   "fuzzy_adaptive_ilc.adaptive.current_iteration": True})
    with pytest.raises(UnstableLoopError, match="discrete PD loop unstable: spectral radius"):
        engine.run(s)


def test_cli_unknown_controller(capsys, tmp_path):
    assert engine.main(["--controller", "nope", "--iterations", "1", "--out",
                        str(tmp_path)]) == 2
    assert "unknown controller 'nope'; installed laws: d_ilc, " in capsys.readouterr().err


def test_divergence_is_a_clear_error(ref, plant):
    s = setup_of(ref, plant, 1, **{"fuzzy_adaptive_ilc.fuzzy_enabled": False,
                                   "controller.stability.divergence_limit": 1e-9})
    with pytest.raises(engine.DivergenceError, match=r"iteration 1, sample \d+: \|e\| = "):
        engine.run(s)


def test_default_law_cuts_error_over_three_iterations(full_ref, plant):
    # the default fuzzy adaptive ILC (Eq. 6 backbone, deferred Eq. 10) on the full path:
    # E_rms of iterations 2 and 3 over iteration 1, every joint. Measured: 0.360-0.495 and
    # 0.201-0.278; bounds about 6 % outside the measured range either side
    rms = np.array([it.e_rms_deg for it in engine.run(setup_of(full_ref, plant, 3)).errors])
    r2, r3 = rms[1] / rms[0], rms[2] / rms[0]
    assert np.all(r2 <= 0.525) and np.all(r2 >= 0.34)
    assert np.all(r3 <= 0.295) and np.all(r3 >= 0.19)


def test_cli_set_takes_every_nodes_parameters(tmp_path, capsys):
    """One override path: the engine's --set takes plant (friction, model), path and
    controller names, as the scripts do, and they change the run."""
    import json

    from scara_control import engine

    def run_with(*sets):
        out = tmp_path / f"r{len(list(tmp_path.iterdir()))}"
        args = ["--iterations", "1", "--out", str(out)]
        for s in sets:
            args += ["--set", s]
        assert engine.main(args) == 0
        return json.loads((out / "summary.json").read_text())

    base = run_with()
    fric = run_with("friction.viscous=0.06")
    slow = run_with("path.duration=0.3", "model.bar_inertia=lumped")
    assert fric["scenario"]["overrides"] == {"friction.viscous": 0.06}
    assert fric["iterations"][0]["e_max_deg"] != base["iterations"][0]["e_max_deg"]
    assert base["samples"] == 251 and slow["samples"] == 301
    assert engine.main(["--iterations", "1", "--out", str(tmp_path / "x"), "--set",
                        "nope.x=1"]) == 2
    assert "unknown parameter 'nope.x' (no node of the cell has 'nope' parameters)" in \
        capsys.readouterr().err


def test_set_reads_exponent_floats_as_numbers():
    """'1e-3' is a string to YAML 1.1 (PyYAML) but a float to YAML 1.2 and to users."""
    from scara_control.overrides import parse_sets

    got = parse_sets(["a.x=1e-3", "a.y=-2.5E+4", "a.z=1.0e-3", "a.s=e5", "a.t='1e-3x'"])
    assert got == {"a.x": 1e-3, "a.y": -2.5e4, "a.z": 1e-3, "a.s": "e5", "a.t": "1e-3x"}
    assert isinstance(got["a.x"], float)


def test_measured_sampled_and_continuous_readings(full_ref, plant):
    """Without the sensor model the measured error is the true state's at the samples; with
    quantisation the two differ by at most half a count; the continuous reading covers the
    samples and the motion between them."""
    cfg = load_experiment(iterations=1)
    rec = engine.run(engine.build_setup(cfg, reference=full_ref, plant=plant)).iterations[0]
    np.testing.assert_array_equal(rec.e, rec.e_true)
    np.testing.assert_array_equal(rec.e_cont[::8], rec.e_true)
    assert rec.x_dense.shape == (full_ref.n_samples - 1, 7, 8)
    it = rec.errors
    assert it.e_true_max_deg == it.e_max_deg and it.dense_points == 8
    assert all(c >= s for c, s in zip(it.e_cont_max_deg, it.e_true_max_deg))
    assert any(c > s for c, s in zip(it.e_cont_max_deg, it.e_true_max_deg))
    q_cfg = load_experiment(iterations=1, overrides={"sensor.quantization_enabled": True})
    q_rec = engine.run(engine.build_setup(q_cfg, reference=full_ref,
                                          plant=plant)).iterations[0]
    count = 2 * np.pi / q_cfg.scenario.sensor.counts_per_rev
    gap = np.abs(q_rec.e - q_rec.e_true)
    assert 0.3 * count < gap.max() <= 0.5 * count + 1e-15


def test_continuous_error_against_an_independent_integration():
    """The record's continuous error, interval by interval, against SciPy's DOP853 on the
    reduced ODE from the record's own true state under the torque that acted (the plant's
    oracle, _sim_helpers) and the path at the same times: the whole reading, not only the
    plant."""
    from _sim_helpers import oracle_interval

    cfg = load_experiment(iterations=1, overrides={"controller.name": "pd_ilc"})
    setup = engine.build_setup(cfg)
    rec = engine.run(setup).iterations[0]
    m, dt = rec.errors.dense_points, setup.reference.dt
    worst = 0.0
    for n in range(0, rec.tau_applied.shape[0], 5):  # every 5th interval (time)
        q = oracle_interval(setup.plant, rec.x[n], rec.tau_applied[n], dt, m)[1:m, :4]
        e = setup.dense_q_d[n * m + 1:(n + 1) * m] - q
        worst = max(worst, float(np.abs(e - rec.e_cont[n * m + 1:(n + 1) * m]).max()))
    assert worst < 2e-12  # rad, measured 5.4e-13
