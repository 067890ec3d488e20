"""PathConfig: the paper's defaults, the params file, and exact messages for bad values."""

from __future__ import annotations

import math

import pytest

from scara_common.config import ParameterError, build
from scara_traj.path import PathConfig, load_path_config


def test_defaults_are_the_papers_pick_path() -> None:
    c = PathConfig()
    assert (c.lift, c.travel, c.duration, c.dt) == (0.025, 0.305, 0.25, 1e-3)
    assert c.n_samples == 251
    assert c.rotation == 0.0
    # travel along x centred on the base, at the well-conditioned height z = -0.55 m
    assert c.start_pose.tolist() == [-0.1525, 0.0, -0.55, 0.0]
    assert c.end_pose.tolist() == pytest.approx([0.1525, 0.0, -0.55, 0.0], abs=1e-15)


def test_params_file_matches_defaults(params_dir) -> None:
    assert load_path_config() == PathConfig()
    assert load_path_config(params_dir / "trajectory.yaml") == PathConfig()


def test_end_pose_follows_heading_and_rotation() -> None:
    c = PathConfig(start=(0.0, -0.1, -0.6, 0.2), travel=0.2, heading=math.pi / 2,
                   rotation=-0.5)
    assert c.end_pose.tolist() == pytest.approx([0.0, 0.1, -0.6, -0.3], abs=1e-15)


@pytest.mark.parametrize("kwargs, message", [
    ({"duration": -0.25}, r"^parameter 'path\.duration' must be positive, got -0\.25$"),
    ({"duration": 0.0}, r"^parameter 'path\.duration' must be positive, got 0\.0$"),
    ({"travel": 0.0}, r"^parameter 'path\.travel' must be positive, got 0\.0$"),
    ({"lift": 0.0}, r"^parameter 'path\.lift' must be positive, got 0\.0$"),
    ({"dt": -1e-3}, r"^parameter 'path\.dt' must be positive, got -0\.001$"),
    ({"lift": math.nan}, r"^parameter 'path\.lift' must be finite, got nan$"),
    ({"duration": math.inf}, r"^parameter 'path\.duration' must be finite, got inf$"),
    ({"start": (0.0, math.nan, -0.5, 0.0)},
     r"^parameter 'path\.start\[1\]' must be finite, got nan$"),
    ({"start": (0.0, 0.0, -0.5)},
     r"^parameter 'path\.start' must have 4 entries \(x, y, z, phi\), got 3$"),
    ({"duration": 0.2505},
     r"^parameter 'path\.duration' = 0\.2505 is not a whole number of samples of "
     r"path\.dt = 0\.001$"),
    ({"max_cond": 0.5}, r"^parameter 'path\.max_cond' must be at least 1, got 0\.5$"),
])
def test_bad_values_raise_exact_messages(kwargs, message) -> None:
    with pytest.raises(ParameterError, match=message):
        PathConfig(**kwargs)


@pytest.mark.parametrize("flat, message", [
    ({"path.duration": -0.25}, r"^parameter 'path\.duration' = -0\.25 is below its minimum 0\.0$"),
    ({"path.travel": 2.0}, r"^parameter 'path\.travel' = 2\.0 is above its maximum 1\.0$"),
    ({"path.lift": float("nan")}, r"^parameter 'path\.lift' must be finite, got nan$"),
    ({"path.start": [0.0, 0.0, "low", 0.0]},
     r"^parameter 'path\.start\[2\]' must be a number, got 'low'$"),
    ({"path.speed": 1.0}, r"^unknown parameter 'path\.speed'$"),
])
def test_bad_params_from_file_values(flat, message) -> None:
    with pytest.raises(ParameterError, match=message):
        build(PathConfig, flat, "path.")


def test_yaml_non_finite_value_is_refused(tmp_path) -> None:
    f = tmp_path / "traj.yaml"
    f.write_text("trajectory:\n  ros__parameters:\n    path:\n      travel: .inf\n")
    with pytest.raises(ParameterError, match=r"^parameter 'path\.travel' must be finite"):
        load_path_config(f)
