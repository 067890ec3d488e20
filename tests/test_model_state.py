"""Model state: no result depends on call history (issue 10, item 8).

Fresh object against a heavily used one, compared bit for bit (np.array_equal): the FK of
both dynamics models starts from the home pose every call, Pinocchio's Data is scratch,
the fuzzy surface table is shared read-only, and the plant rebuilds its tree state from x
unless x is the state it returned last (the continuation of its own trajectory, which a
fresh plant reproduces when driven through the same steps)."""

import numpy as np
import pytest
from _sim_helpers import random_poses

from scara_control.fuzzy import (FuzzyConfig, FuzzyScheduler, MamdaniInference,
                                 build_surface_table, surface_table)
from scara_sim.dynamics import ClosedChainDynamics
from scara_sim.lumped import LumpedDynamics
from scara_sim.params import load_robot_params
from scara_sim.plant import Plant, PlantData, load_plant_config


@pytest.fixture(scope="module")
def params():  # noqa: ANN201
    return load_robot_params()


def _states(model, n, seed):  # noqa: ANN001, ANN202
    rng = np.random.default_rng(seed)
    return [(model.kin.inverse(p), 3.0 * rng.normal(size=4), 20.0 * rng.normal(size=4))
            for p in random_poses(n, seed)]


@pytest.mark.parametrize("cls", [ClosedChainDynamics, LumpedDynamics])
def test_dynamics_outputs_do_not_depend_on_history(params, cls) -> None:  # noqa: ANN001
    used = cls(params)
    for th, dth, tau in _states(used, 200, 1):  # use it everywhere in the box
        used.forward(th, dth, tau)
    for th, dth, tau in _states(used, 20, 2):
        fresh = cls(params)
        assert np.array_equal(fresh.forward(th, dth, tau), used.forward(th, dth, tau))
        assert np.array_equal(cls(params).inverse(th, dth, tau), used.inverse(th, dth, tau))
        assert np.array_equal(cls(params).mass_matrix(th), used.mass_matrix(th))
        assert np.array_equal(cls(params).pose(th), used.pose(th))
    if cls is LumpedDynamics:
        th, dth, acc = _states(used, 1, 3)[0]
        assert np.array_equal(cls(params).regressor(th, dth, acc), used.regressor(th, dth, acc))


@pytest.mark.parametrize("evaluation", ["surface", "exact"])
def test_fuzzy_gains_do_not_depend_on_history(evaluation) -> None:  # noqa: ANN001
    cfg = FuzzyConfig(evaluation=evaluation)
    used = FuzzyScheduler(cfg)
    rng = np.random.default_rng(4)
    for _ in range(300):
        used.gains(rng.uniform(-0.06, 0.06, 4), rng.uniform(-0.02, 0.06, 4))
    e, de = rng.uniform(-0.05, 0.05, 4), rng.uniform(-0.01, 0.05, 4)
    a, b = FuzzyScheduler(cfg).gains(e, de), used.gains(e, de)
    assert np.array_equal(a.d_kp, b.d_kp) and np.array_equal(a.d_kd, b.d_kd)


def test_cached_surface_table_is_a_fresh_build() -> None:
    sched = FuzzyScheduler(FuzzyConfig(surface_resolution=4))
    cached = surface_table(sched.inference, 4)
    fresh = build_surface_table(MamdaniInference(sched.rules, sched.sets,
                                                 sched.config.output_points), 4)
    assert np.array_equal(cached.planes, fresh.planes)
    assert np.array_equal(cached.main, fresh.main)
    with pytest.raises(ValueError, match="read-only"):
        cached.planes[0, 0] = 1.0


def test_plant_step_depends_only_on_its_data(params) -> None:  # noqa: ANN001
    """The plant keeps no state: a used plant with a fresh data steps as a fresh plant, two
    datas interleaved on one plant as two plants, and data.forget() rebuilds from x."""
    cfg = load_plant_config()
    kin = ClosedChainDynamics(params).kin
    x0 = np.concatenate([kin.inverse(np.array([0.05, 0.02, -0.55, 0.3])), np.zeros(4)])
    tau = np.array([5.0, -3.0, 2.0, 1.0])
    used = Plant(None, cfg, params)
    x, d = x0, used.new_data()
    for _ in range(50):  # elsewhere, with a different torque
        x = used.step(d, x, -tau, 1e-3)
    fresh = Plant(None, cfg, params)
    assert np.array_equal(fresh.step(fresh.new_data(), x0, tau, 1e-3),
                          used.step(used.new_data(), x0, tau, 1e-3))
    assert np.array_equal(fresh.step(fresh.new_data(), x0, tau, 1e-3),
                          used.step(d, x0, tau, 1e-3))  # d's x is not x0: rebuilt
    one, two = Plant(None, cfg, params), Plant(None, cfg, params)
    a, b = one.new_data(), one.new_data()  # interleaved on one plant
    c = two.new_data()
    xa = xb = xc = x0
    for k in range(30):  # same steps, same continuation of the tree state
        xa = one.step(a, xa, tau, 1e-3)
        xb = one.step(b, xb, (1 + k) * tau, 1e-3)  # (b elsewhere)
        xc = two.step(c, xc, tau, 1e-3)
    assert np.array_equal(xa, xc) and not np.array_equal(xa, xb)
    c.forget()  # forgets the tree state: the step from xc is then rebuilt from x
    assert np.array_equal(two.step(c, xc, tau, 1e-3),
                          Plant(None, cfg, params).step(PlantData(), xc, tau, 1e-3))
    assert not np.array_equal(two.step(c, xc, tau, 1e-3), one.step(a, xa, tau, 1e-3))


def test_surface_table_disk_cache_is_a_fresh_build(tmp_path, monkeypatch) -> None:
    """The on-disk cache (one file per key) gives the fresh build bit for bit, is read
    without rebuilding, and a damaged file is rebuilt, not trusted."""
    from scara_control.fuzzy import surface

    monkeypatch.setenv("SCARA_CACHE_DIR", str(tmp_path))
    monkeypatch.setattr(surface, "_TABLES", {})
    sched = FuzzyScheduler(FuzzyConfig(surface_resolution=4))
    fresh = build_surface_table(MamdaniInference(sched.rules, sched.sets,
                                                 sched.config.output_points), 4)
    first = surface_table(sched.inference, 4)
    (f,) = tmp_path.glob("surface_*.npz")
    monkeypatch.setattr(surface, "_TABLES", {})
    monkeypatch.setattr(surface, "build_surface_table", lambda *a: pytest.fail("rebuilt"))
    loaded = surface_table(sched.inference, 4)
    for t in (first, loaded):
        assert np.array_equal(t.planes, fresh.planes) and np.array_equal(t.main, fresh.main)
    assert not loaded.planes.flags.writeable
    f.write_bytes(f.read_bytes()[:100])  # damaged
    monkeypatch.setattr(surface, "_TABLES", {})
    monkeypatch.setattr(surface, "build_surface_table", build_surface_table)
    again = surface_table(sched.inference, 4)
    assert np.array_equal(again.planes, fresh.planes)
    other = surface_table(sched.inference, 5)  # another key, another file
    assert other.planes.shape != fresh.planes.shape and len(list(tmp_path.glob("*.npz"))) == 2
