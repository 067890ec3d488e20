"""Config loader and parameter files: exact messages that name the parameter."""

from pathlib import Path

import pytest

from scara_common.config import ParameterError
from scara_sim.params import RobotParams, load_robot_params
from scara_sim.plant import PlantConfig, load_plant_config

ROBOT = """/**:
  ros__parameters:
    robot:
      a_x: 0.286
      a_y: 0.132
      b: 0.300
      l: 0.600
      r: 0.100
      h: 0.010
      m_b: 0.5101
      m_l: 0.2670
      m_1: 0.9789
      m_2: 0.8914
      g: 9.81
      platform_gap: 0.0
"""


def _write(tmp_path: Path, text: str, name: str = "robot.yaml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def test_shipped_files_load() -> None:
    assert load_robot_params() == RobotParams()
    cfg = load_plant_config()
    assert isinstance(cfg, PlantConfig)
    assert cfg.model.bar_inertia == "uniform"


def test_robot_file_round_trip(tmp_path: Path) -> None:
    assert load_robot_params(_write(tmp_path, ROBOT)).m_2 == pytest.approx(0.8914)


def test_missing_parameter_is_named(tmp_path: Path) -> None:
    path = _write(tmp_path, ROBOT.replace("      m_l: 0.2670\n", ""))
    with pytest.raises(ParameterError, match=r"^missing required parameter 'robot.m_l'$"):
        load_robot_params(path)


def test_wrong_type_is_named(tmp_path: Path) -> None:
    path = _write(tmp_path, ROBOT.replace("b: 0.300", "b: 'long'"))
    with pytest.raises(ParameterError, match=r"parameter 'robot.b' must be a number"):
        load_robot_params(path)


def test_out_of_range_is_named(tmp_path: Path) -> None:
    path = _write(tmp_path, ROBOT.replace("m_1: 0.9789", "m_1: -1.0"))
    with pytest.raises(ParameterError, match=r"parameter 'robot.m_1' = -1.0 is below"):
        load_robot_params(path)


def test_non_positive_length_is_named(tmp_path: Path) -> None:
    path = _write(tmp_path, ROBOT.replace("l: 0.600", "l: 0.0"))
    with pytest.raises(ParameterError, match=r"parameter 'robot.l' must be positive"):
        load_robot_params(path)


def test_unknown_parameter_is_named(tmp_path: Path) -> None:
    path = _write(tmp_path, ROBOT + "      m_3: 1.0\n")
    with pytest.raises(ParameterError, match=r"unknown parameter 'robot.m_3'"):
        load_robot_params(path)


def test_malformed_yaml(tmp_path: Path) -> None:
    path = _write(tmp_path, "/**:\n  ros__parameters: [unclosed\n")
    with pytest.raises(ParameterError, match="not valid YAML"):
        load_robot_params(path)


def test_missing_section_and_file(tmp_path: Path) -> None:
    path = _write(tmp_path, "/**:\n  params: {}\n")
    with pytest.raises(ParameterError, match=r"section '/\*\*' has no 'ros__parameters'"):
        load_robot_params(path)
    with pytest.raises(ParameterError, match="parameter file not found"):
        load_robot_params(tmp_path / "nope.yaml")


def test_plant_file_errors(tmp_path: Path) -> None:
    text = Path(__file__).resolve().parents[1].joinpath("params/plant.yaml").read_text()
    bad = _write(tmp_path, text.replace("bar_inertia: uniform", "bar_inertia: hollow"), "p.yaml")
    with pytest.raises(ParameterError, match=r"'model.bar_inertia' = 'hollow' is not one of"):
        load_plant_config(bad)
    short = _write(tmp_path, text.replace("      substeps: 1", "      #"), "q.yaml")
    with pytest.raises(ParameterError, match=r"missing required parameter 'integrator.substeps'"):
        load_plant_config(short)
    extra = _write(tmp_path, text.replace("    limits:\n", "    limits:\n      speed: 3.0\n"),
                   "r.yaml")
    with pytest.raises(ParameterError, match=r"unknown parameter 'limits.speed'"):
        load_plant_config(extra)
