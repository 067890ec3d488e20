"""The compiled plant step (src/scara_step) against its oracle, the Python fast step: the
refusals (singularity, assembly mode) and the check's decision; the 'auto' choice and its
one log line. The whole-iteration equality is in test_sim_plant.py."""

import logging
import re
import types

import numpy as np
import pytest

from scara_common.config import ParameterError
from scara_sim import tree_step as plant_mod  # the compiled step's loader
from scara_sim.kinematics import ForwardKinematicsError, SingularConfigurationError
from scara_sim.params import load_robot_params
from scara_sim.plant import IntegratorConfig, Plant, PlantConfig, PlantData, compiled_extension

POSE = np.array([0.02, -0.03, -0.55, 0.3])
_EXT, _WHY = compiled_extension()
needs_ext = pytest.mark.skipif(_EXT is None, reason=f"compiled step not available: {_WHY}")


@pytest.fixture(scope="module")
def params():  # noqa: ANN201
    return load_robot_params()


def _plant(params, impl: str, scheme: str = "adaptive") -> Plant:  # noqa: ANN001
    return Plant(config=PlantConfig(integrator=IntegratorConfig(implementation=impl,
                                                                scheme=scheme)),
                 params=params)


def _refusal(plant: Plant, x: np.ndarray, tau: np.ndarray, steps: int
             ) -> tuple[int, type, str] | None:
    """(step index, error type, message) of the first refused step, None if none."""
    data = plant.new_data()
    for k in range(steps):
        try:
            x = plant.step(data, x, tau, 1e-3)
        except ValueError as e:
            return k, type(e), str(e)
    return None


@needs_ext
@pytest.mark.parametrize("scheme", ["adaptive", "rk4"])
def test_compiled_step_leaves_the_workspace_as_the_fast_step(params, scheme) -> None:  # noqa: ANN001
    """Driven out of the workspace, both steps refuse at the same step, same message."""
    out = []
    for impl in ("fast", "compiled"):
        plant = _plant(params, impl, scheme)
        assert plant.implementation == impl
        x = np.concatenate([plant.model.kin.inverse(POSE), np.zeros(4)])
        out.append(_refusal(plant, x, np.full(4, -60.0), 2000))
    assert out[0] is not None and out[0] == out[1]


@needs_ext
def test_compiled_step_refuses_as_the_fast_step(params) -> None:  # noqa: ANN001
    """From tree states the check refuses (elbows bent towards singular or into the upper
    assembly mode): the same error type and message as the fast step, and the same state
    where both pass."""
    fast, comp = _plant(params, "fast"), _plant(params, "compiled")
    st = fast.stepper
    kin = st.primary.kin
    rng = np.random.default_rng(3)
    x = np.concatenate([kin.inverse(POSE), np.zeros(4)])
    tau = np.array([1.0, -2.0, 0.5, 3.0])
    q0, v0 = st.tree(x[:4], x[4:])
    cases = [q0]
    for limb in range(4):  # cos q2 -> 0: the serial measure (SingularConfigurationError)
        for eps in (1e-3, 1e-4):
            q = q0.copy()
            q[st.q2_list[limb]] = np.pi / 2 - eps
            cases.append(q)
    for scale in (0.6, 1.0, 2.0):  # random bends: the upper assembly mode, or pass
        for _ in range(8):
            q = q0.copy()
            q[st.q2_list] += scale * rng.normal(size=4)
            cases.append(q)
    kinds = set()
    for q in cases:
        res = []
        for plant in (fast, comp):
            data = PlantData(x.tolist(), q.copy(), v0.copy())  # step from this tree state
            try:
                res.append(plant.step(data, x, tau, 1e-3))
            except (SingularConfigurationError, ForwardKinematicsError) as e:
                res.append((type(e), str(e)))
        if isinstance(res[0], tuple):
            assert res[1] == res[0]
            kinds.add(res[0][0])
        else:
            assert not isinstance(res[1], tuple)
            assert np.array_equal(res[0], res[1])
            kinds.add(None)
    assert kinds == {None, SingularConfigurationError, ForwardKinematicsError}


@needs_ext
def test_compiled_check_decides_as_the_reference_check(params, monkeypatch) -> None:  # noqa: ANN001
    """TreeStep.passes_check (C++) against ConstraintStepper.check (numpy) on random poses,
    pushed towards singular and into the upper assembly mode; with the plant's max_cond
    (1e3) and tightened ones, where the parallel (Hadamard) measure decides too."""
    comp = _plant(params, "compiled")
    st = comp.stepper
    rng = np.random.default_rng(11)
    outcomes = set()
    for max_cond in (1e3, 3.0, 1.6):
        monkeypatch.setattr(st.primary, "max_cond", max_cond)
        ts = plant_mod.compiled_step(st, comp.config)  # reads max_cond
        for _ in range(50):
            pose = np.array([rng.uniform(-0.3, 0.3), rng.uniform(-0.3, 0.3),
                             rng.uniform(-0.75, -0.35), rng.uniform(-1.0, 1.0)])
            try:
                q, _ = st.tree(st.primary.kin.inverse(pose), np.zeros(4))
            except ValueError:
                continue
            for scale in (0.0, 0.3, 1.0, 2.0):
                qq = q.copy()
                qq[st.q2_list] += scale * rng.normal(size=4)
                try:
                    st.check(qq)
                    ok = "pass"
                except ForwardKinematicsError:
                    ok = "assembly mode"
                except SingularConfigurationError as e:
                    serial, parallel, limit = map(float, re.findall(
                        r"measure ([-0-9.e+]+), parallel measure ([-0-9.e+]+), limit "
                        r"([-0-9.e+]+)", str(e))[0])
                    ok = "parallel" if serial > limit else "serial"
                assert ts.passes_check(qq) == (ok == "pass")
                outcomes.add(ok)
    assert outcomes == {"pass", "assembly mode", "serial", "parallel"}


@needs_ext
def test_auto_runs_the_compiled_step(params, monkeypatch, caplog) -> None:  # noqa: ANN001
    monkeypatch.setattr(plant_mod, "_told", False)
    with caplog.at_level(logging.INFO, logger="scara_sim.plant"):
        plant = _plant(params, "auto")
        assert plant.implementation == "compiled"
        assert _plant(params, "auto").implementation == "compiled"
    monkeypatch.setattr(plant.tree_step, "step_fast", None)  # not called: the compiled runs
    x = np.concatenate([plant.model.kin.inverse(POSE), np.zeros(4)])
    data = plant.new_data()
    for _ in range(3):  # rebuilt from x, then from the kept tree state
        x = plant.step(data, x, np.ones(4), 1e-3)
    assert [r.getMessage() for r in caplog.records] == [
        "plant: integrator.implementation 'auto' runs the compiled step "
        f"(scara_step, pinocchio {plant_mod.pin.__version__})"]


def test_without_the_extension_auto_falls_back_with_one_log_line(params, monkeypatch,  # noqa: ANN001
                                                                  caplog) -> None:
    monkeypatch.setattr(plant_mod, "_compiled", (None, "the reason"))
    monkeypatch.setattr(plant_mod, "_told", False)
    with caplog.at_level(logging.INFO, logger="scara_sim.plant"):
        assert _plant(params, "auto").implementation == "fast"
        assert _plant(params, "auto").implementation == "fast"
        assert _plant(params, "fast").implementation == "fast"
        assert _plant(params, "reference").implementation == "reference"
    assert [(r.levelname, r.getMessage()) for r in caplog.records] == [
        ("WARNING", "plant: integrator.implementation 'auto' runs the Python step ('fast'): "
         "the reason")]
    with pytest.raises(ParameterError, match=r"^'integrator.implementation' = 'compiled' is "
                       r"not available: the reason$"):
        _plant(params, "compiled")
    reduced = Plant(config=PlantConfig(integrator=IntegratorConfig(method="reduced")),
                    params=params)
    assert reduced.implementation is None


def test_a_stale_or_missing_extension_is_not_used(monkeypatch) -> None:  # noqa: ANN001
    monkeypatch.setattr(plant_mod, "_compiled", None)
    fake = types.ModuleType("scara_step")
    fake.PINOCCHIO_VERSION = "0.0.1"  # type: ignore[attr-defined]
    monkeypatch.setitem(__import__("sys").modules, "scara_step", fake)
    assert compiled_extension() == (None, (
        f"scara_step was built against pinocchio 0.0.1, {plant_mod.pin.__version__} is "
        "installed; re-run scripts/setup.sh"))
    monkeypatch.setattr(plant_mod, "_compiled", None)
    fake.PINOCCHIO_VERSION = plant_mod.pin.__version__  # type: ignore[attr-defined]
    assert compiled_extension() == (None, (
        "scara_step has API 1, this plant needs 2 (the adaptive step); re-run "
        "scripts/setup.sh"))  # an extension built before issue 18 (no API_VERSION)
    monkeypatch.setattr(plant_mod, "_compiled", None)
    monkeypatch.setitem(__import__("sys").modules, "scara_step", None)  # import fails
    mod, why = compiled_extension()
    assert mod is None and why.startswith("the scara_step extension does not import (")
    assert why.endswith("); scripts/setup.sh builds it where a C++17 compiler is present")
