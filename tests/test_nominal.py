"""The controller's nominal model: the robot's own parameters (robot.*) x named mismatch
factors (nominal.mismatch.*, params/controller.yaml), reported in every run's summary."""

import json
import math

import pytest

from scara_common.config import ParameterError
from scara_common.flat_params import FlatParameters
from scara_control.config import load_experiment
from scara_control.nominal import NominalMismatch, factor_for
from scara_control.overrides import node_params
from scara_sim.params import PARAMS_DIR

# oracle: the literal nominal.* of params/controller.yaml before issue 20 (commit b56d4bb)
BEFORE = {"a_x": 0.286, "a_y": 0.132, "b": 0.300, "l": 0.600, "r": 0.100, "h": 0.010,
          "m_b": 0.4336, "m_l": 0.3071, "m_1": 0.8614, "m_2": 1.0161, "g": 9.81,
          "platform_gap": 0.0}


def test_the_default_model_is_the_one_before_bit_for_bit():
    cfg = load_experiment(iterations=1)
    for name, value in BEFORE.items():
        assert getattr(cfg.nominal, name) == value, name  # exact, not approx
    assert cfg.nominal_extras.ee_inertia == 8.0e-6
    # the dataclass defaults are the yaml's: a params folder without factors, same model
    assert NominalMismatch() == cfg.mismatch


def test_the_controller_node_builds_the_same_model():
    from scara_cell import controller_node

    flat = node_params(PARAMS_DIR, "controller", {"robot.b": 0.35})
    _, _, _, nominal, _, _ = controller_node.declare(FlatParameters("controller", flat))
    assert nominal == load_experiment(iterations=1, overrides={"robot.b": 0.35}).nominal
    assert nominal.b == 0.35 and nominal.m_b == BEFORE["m_b"]


@pytest.mark.parametrize("sets,name,expect", [
    ({"robot.b": 0.35}, "b", 0.35),  # factor 1: the model moves with the robot
    ({"robot.m_b": 0.6}, "m_b", 0.6 * 0.8500294059988237),  # the same factor, new base
    ({"robot.m_b": 0.6, "nominal.mismatch.m_b": 1.0}, "m_b", 0.6),
    ({"nominal.mismatch.l": 1.25}, "l", 0.75),
    ({"nominal.mismatch.platform_gap_offset": 0.002}, "platform_gap", 0.002),
])
def test_a_robot_change_moves_the_model_by_its_factor(sets, name, expect):
    cfg = load_experiment(iterations=1, overrides=sets)
    assert getattr(cfg.nominal, name) == pytest.approx(expect, rel=1e-15, abs=1e-18)
    others = [n for n in BEFORE if n != name]
    assert all(getattr(cfg.nominal, n) == BEFORE[n] for n in others)


def test_the_summary_lists_the_mismatch(tmp_path, capsys):
    from scara_control import engine

    out = tmp_path / "run"
    assert engine.main(["--iterations", "1", "--out", str(out), "--controller", "pd_ilc",
                        "--set", "robot.b=0.35", "--set", "path.duration=0.05"]) == 0
    head = capsys.readouterr().out.splitlines()[0]
    assert head == ("nominal model = robot.* x nominal.mismatch.*: m_b x 0.85, m_l x 1.15, "
                    "m_1 x 0.88, m_2 x 1.14; ee_inertia 8e-06 (plant 1e-05)")
    table = json.loads((out / "summary.json").read_text())["scenario"]["nominal_mismatch"]
    assert table["b"] == {"robot": 0.35, "nominal": 0.35, "factor": 1.0}
    assert table["m_2"] == {"robot": 0.8914, "nominal": 1.0161,
                            "factor": 1.1398923042405207}
    assert table["platform_gap"] == {"robot": 0.0, "nominal": 0.0, "offset": 0.0}
    assert table["ee_inertia"]["robot"] == 1e-5 and table["ee_inertia"]["nominal"] == 8e-6
    assert len(table) == 13


@pytest.mark.parametrize("value,message", [
    (0.0, r"^parameter 'nominal.mismatch.m_1' = 0.0: a mismatch factor must be above 0$"),
    (-0.5, r"^parameter 'nominal.mismatch.m_1' = -0.5 is below its minimum 0.0$"),
    (math.nan, r"^parameter 'nominal.mismatch.m_1' must be finite, got nan$"),
    ("big", r"^parameter 'nominal.mismatch.m_1' must be a number, got 'big'$"),
    (True, r"^parameter 'nominal.mismatch.m_1' must be a number, got True$"),
    (1e3, r"^parameter 'nominal.mismatch.m_1' = 1000.0 is above its maximum 100.0$"),
])
def test_a_bad_factor_is_refused(value, message):
    with pytest.raises(ParameterError, match=message):
        load_experiment(iterations=1, overrides={"nominal.mismatch.m_1": value})


def test_an_absolute_nominal_value_names_the_factor_instead():
    with pytest.raises(ParameterError, match=r"^parameter 'nominal.m_b' is no longer taken: "
                       r"the nominal model is robot.\* x nominal.mismatch.\*; set "
                       r"nominal.mismatch.m_b, a factor$"):
        load_experiment(iterations=1, overrides={"nominal.m_b": 0.5})


def test_factor_for_keeps_a_model_value_exactly():
    f = factor_for(0.8914 + 0.5, 1.0161)  # the robustness table's payload case
    assert (0.8914 + 0.5) * f == 1.0161
    cfg = load_experiment(iterations=1, overrides={"robot.m_2": 0.8914 + 0.5,
                                                   "nominal.mismatch.m_2": f})
    assert cfg.nominal.m_2 == 1.0161 and cfg.robot.m_2 == 0.8914 + 0.5


def test_a_cell_run_folder_gives_the_controller_and_the_summary_the_same_model(tmp_path):
    """The launcher's params folder (overrides.yaml routed to each node): the controller
    node reads robot.* too, and the coordinator's summary block (scenario_dict of the
    experiment it loads from that folder) lists the mismatch the controller runs with."""
    from scara_cell import controller_node
    from scara_control.engine import scenario_dict
    from scara_control.overrides import param_files, write_run_params

    write_run_params(PARAMS_DIR, tmp_path, {"robot.b": 0.35, "nominal.mismatch.m_1": 1.2})
    assert [f.name for f in param_files(tmp_path, "controller")] == [
        "robot.yaml", "controller.yaml", "overrides.yaml"]
    flat = node_params(tmp_path, "controller")
    _, _, _, nominal, _, _ = controller_node.declare(FlatParameters("controller", flat))
    table = scenario_dict(load_experiment(iterations=1, params_dir=tmp_path))[
        "nominal_mismatch"]
    assert table["b"] == {"robot": 0.35, "nominal": nominal.b, "factor": 1.0}
    assert table["m_1"] == {"robot": 0.9789, "nominal": nominal.m_1, "factor": 1.2}
    assert nominal.m_1 == 0.9789 * 1.2 and nominal.b == 0.35
