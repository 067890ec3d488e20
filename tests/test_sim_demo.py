"""Demo and picture: the self-check passes and the picture is written."""

from pathlib import Path

import numpy as np

from scara_sim import demo
from scara_sim.kinematics import Kinematics
from scara_sim.params import load_robot_params
from scara_sim.render import HOME_POSE, render_robot, robot_points


def test_robot_points_close_the_limbs() -> None:
    kin = Kinematics(load_robot_params())
    pts = robot_points(kin, HOME_POSE)
    assert np.allclose(np.linalg.norm(pts["C"] - pts["B"], axis=1), kin.params.l)
    assert np.allclose(np.linalg.norm(pts["B"] - pts["A"], axis=1), kin.params.b)


def test_render_writes_a_png(tmp_path: Path) -> None:
    out = render_robot(Kinematics(load_robot_params()), HOME_POSE, tmp_path / "r.png")
    assert out is not None and out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_demo_self_check_passes(capsys) -> None:  # noqa: ANN001
    assert demo.main(["--no-plot", "--samples", "5"]) == 0
    text = capsys.readouterr().out
    assert "FAIL" not in text and "energy drift" in text
