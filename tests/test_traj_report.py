"""Reported figures of the default pick path, the PNG and the command line."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from scara_sim.kinematics import Kinematics
from scara_sim.params import load_robot_params
from scara_traj.__main__ import main
from scara_traj.path import JointReference, PathConfig, make_reference
from scara_traj.report import ReportError, format_report, plot_reference, report_dict


@pytest.fixture(scope="module")
def ref() -> JointReference:
    return make_reference(PathConfig(), Kinematics(load_robot_params()))


def test_report_figures_match_the_arrays(ref: JointReference) -> None:
    r = ref.report
    assert r.peak_speed == pytest.approx(np.max(np.linalg.norm(ref.pose_dot[:, :3], axis=1)))
    assert r.peak_accel == pytest.approx(np.max(np.linalg.norm(ref.pose_ddot[:, :3], axis=1)))
    np.testing.assert_allclose(r.peak_joint_speed, np.max(np.abs(ref.dq), axis=0))
    np.testing.assert_allclose(r.peak_joint_accel, np.max(np.abs(ref.ddq), axis=0))
    assert r.peak_joint_speed_deg[0] == pytest.approx(math.degrees(r.peak_joint_speed[0]))
    # the 7th-order law's peak rate is 35/16 of the mean: L / T * 35 / 16 on the arc length
    assert r.peak_speed == pytest.approx(r.path_length / 0.25 * 35 / 16, rel=1e-6)
    assert 1.0 <= r.worst_cond < 5.0
    assert 0.0 <= r.worst_cond_time <= 0.25


def test_report_dict_and_text(ref: JointReference) -> None:
    d = report_dict(ref.report)
    assert d["n_samples"] == 251 and d["duration_s"] == 0.25
    assert d["peak_lift_m"] == pytest.approx(0.025, abs=1e-12)
    assert len(d["peak_joint_accel_deg_s2"]) == 4
    json.dumps(d)  # plain types only
    text = format_report(ref.report)
    assert "peak lift               25.000 mm" in text
    assert "251 over 0.250 s" in text


def test_png_is_written(ref: JointReference, tmp_path) -> None:
    out = plot_reference(ref, tmp_path / "sub" / "pick.png")
    data = out.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 20_000


def test_command_line(tmp_path, capsys) -> None:
    out = tmp_path / "figures.json"
    assert main(["--no-figure", "--json", str(out)]) == 0
    assert json.loads(out.read_text())["n_samples"] == 251
    assert "peak Cartesian speed" in capsys.readouterr().out
    bad = tmp_path / "bad.yaml"
    bad.write_text("trajectory:\n  ros__parameters:\n    path:\n      start: [0.0, 0.0, -0.95, 0.0]\n")
    assert main(["--no-figure", "--params", str(bad)]) == 1
    assert "error: path leaves the workspace at t = 0.000 s" in capsys.readouterr().err


def test_hand_built_reference_is_accepted_but_not_plotted(ref: JointReference,
                                                         tmp_path) -> None:
    bare = JointReference(t=ref.t, q=ref.q, dq=ref.dq, ddq=ref.ddq, pose=ref.pose,
                          pose_dot=ref.pose_dot, pose_ddot=ref.pose_ddot, dt=ref.dt)
    assert bare.n_samples == 251 and bare.report is None
    with pytest.raises(ReportError, match=r"^plot_reference needs a reference from "
                       r"make_reference \(its config and report are missing\)$"):
        plot_reference(bare, tmp_path / "x.png")
