"""Pick path and joint references: geometry, grid, kinematic consistency, refusals."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import brentq

from scara_sim.kinematics import Kinematics
from scara_sim.params import load_robot_params
from scara_traj.path import (TIME_LAW, JointReference, PathConfig, PathError, PickPath,
                             make_reference)


@pytest.fixture(scope="module")
def kin() -> Kinematics:
    return Kinematics(load_robot_params())


@pytest.fixture(scope="module")
def ref(kin: Kinematics) -> JointReference:
    return make_reference(PathConfig(), kin)


def test_grid_has_251_samples_including_both_ends(ref: JointReference) -> None:
    assert ref.n_samples == 251 and ref.dt == 1e-3
    assert ref.t.shape == (251,)
    for a in (ref.q, ref.dq, ref.ddq, ref.pose, ref.pose_dot, ref.pose_ddot, ref.pose_dddot):
        assert a.shape == (251, 4) and a.dtype == np.float64
    np.testing.assert_array_equal(ref.t, np.arange(251) * 1e-3)
    assert ref.t[-1] == pytest.approx(0.25, abs=1e-15)


def test_arrays_are_read_only(ref: JointReference) -> None:
    with pytest.raises(ValueError, match="read-only"):
        ref.q[0, 0] = 1.0


def test_path_has_the_papers_dimensions(ref: JointReference) -> None:
    p0 = np.array([-0.1525, 0.0, -0.55, 0.0])
    np.testing.assert_allclose(ref.pose[0], p0, atol=1e-15)
    np.testing.assert_allclose(ref.pose[-1], p0 + [0.305, 0, 0, 0], atol=1e-12)
    z = ref.pose[:, 2] - p0[2]
    # convex hull of the control polygon: never above the lift nor below the start
    assert np.all(z >= -1e-15) and np.all(z <= 0.025 + 1e-12)
    assert ref.report.peak_lift == pytest.approx(0.025, abs=1e-12)  # flat top spans
    np.testing.assert_allclose(ref.pose[:, 1], 0.0, atol=1e-15)
    np.testing.assert_allclose(ref.pose[:, 3], 0.0, atol=1e-15)
    assert np.all(np.diff(ref.pose[:, 0]) >= -1e-15)  # no back-and-forth along the travel
    # smoothed curve is shorter than the 25 + 305 + 25 mm corner polyline
    assert 0.305 < ref.report.path_length < 0.355


def test_fk_of_joint_reference_reproduces_the_path(ref: JointReference,
                                                    kin: Kinematics) -> None:
    worst = 0.0
    for q, x in zip(ref.q, ref.pose):
        guess = x + np.array([0.01, -0.01, 0.01, 0.02])  # not the answer itself
        worst = max(worst, float(np.max(np.abs(kin.forward(q, guess=guess) - x))))
    assert worst < 1e-9


def test_joint_rates_map_back_to_cartesian_rates(ref: JointReference,
                                                 kin: Kinematics) -> None:
    for n in range(0, 251, 5):
        xd = kin.pose_velocity(ref.q[n], ref.dq[n], ref.pose[n])
        xdd = kin.pose_acceleration(ref.q[n], ref.dq[n], ref.ddq[n], ref.pose[n])
        np.testing.assert_allclose(xd, ref.pose_dot[n], atol=1e-10)
        np.testing.assert_allclose(xdd, ref.pose_ddot[n], atol=1e-7)


def _cd_errors(r: JointReference) -> tuple[float, float]:
    h = r.dt
    dq_cd = (r.q[2:] - r.q[:-2]) / (2 * h)
    ddq_cd = (r.q[2:] - 2 * r.q[1:-1] + r.q[:-2]) / h ** 2
    return (float(np.max(np.abs(dq_cd - r.dq[1:-1]))),
            float(np.max(np.abs(ddq_cd - r.ddq[1:-1]))))


def test_rates_agree_with_central_differences_to_second_order(ref: JointReference,
                                                              kin: Kinematics) -> None:
    e_v, e_a = _cd_errors(ref)
    assert e_v < 1e-3 * np.max(np.abs(ref.dq))
    assert e_a < 1e-2 * np.max(np.abs(ref.ddq))
    fine = make_reference(PathConfig(dt=5e-4), kin)
    f_v, f_a = _cd_errors(fine)
    # O(h^2): halving the step divides the error by about four
    assert 3.5 < e_v / f_v < 4.5
    assert 3.5 < e_a / f_a < 4.5


def test_cartesian_derivatives_agree_with_finite_differences() -> None:
    path = PickPath(PathConfig())
    tau = np.linspace(0.003, 0.997, 200)
    h = 1e-5
    vals = path.evaluate(tau)
    for k in range(3):
        fd = (path.evaluate(tau + h)[k] - path.evaluate(tau - h)[k]) / (2 * h * 0.25)
        scale = np.max(np.abs(vals[k + 1]))
        assert np.max(np.abs(fd - vals[k + 1])) < 1e-6 * scale


def test_speed_follows_the_time_law_along_the_arc_length() -> None:
    cfg = PathConfig()
    path = PickPath(cfg)
    tau = np.linspace(0.0, 1.0, 251)
    _, vel, _, _ = path.evaluate(tau)
    expected = path.length * TIME_LAW.deriv(1)(tau) / cfg.duration
    np.testing.assert_allclose(np.linalg.norm(vel[:, :3], axis=1), expected, rtol=1e-9,
                               atol=1e-12)
    # independent length: chords of a fine polyline of the curve
    fine = path.spline(np.linspace(0.0, 1.0, 200001))[:, :3]
    chords = float(np.sum(np.linalg.norm(np.diff(fine, axis=0), axis=1)))
    assert path.length == pytest.approx(chords, rel=1e-8)


def test_starts_and_ends_at_rest(ref: JointReference) -> None:
    for n in (0, -1):
        for a in (ref.pose_dot, ref.pose_ddot, ref.pose_dddot, ref.dq, ref.ddq):
            np.testing.assert_allclose(a[n], 0.0, atol=1e-12)
    # and leaves rest smoothly: jerk grows from zero (snap finite) at both ends
    path = PickPath(PathConfig())
    for tau in (1e-6, 1.0 - 1e-6):
        assert np.max(np.abs(path.evaluate(np.array([tau]))[3])) < 1e-1


def test_jerk_is_continuous_across_the_spline_knots() -> None:
    cfg = PathConfig()
    path = PickPath(cfg)
    s = TIME_LAW
    peak = np.max(np.abs(path.evaluate(np.linspace(0, 1, 2001))[3]))
    knots = np.unique(path.knots)[1:-1]
    assert knots.size >= 4
    for u_k in knots:
        sigma = float(path.arc_fraction(np.array([u_k]))[0])
        assert path.parameter(np.array([sigma]))[0] == pytest.approx(u_k, abs=1e-12)
        tau_k = brentq(lambda x: float(s(x)) - sigma, 0.0, 1.0)
        eps = 1e-7
        j = path.evaluate(np.array([tau_k - eps, tau_k + eps]))[3]
        assert np.max(np.abs(j[1] - j[0])) < 1e-4 * peak


def test_heading_and_rotation_are_followed(kin: Kinematics) -> None:
    cfg = PathConfig(start=(0.0, -0.1, -0.6, 0.0), travel=0.2, heading=math.pi / 2,
                     rotation=0.4)
    r = make_reference(cfg, kin)
    np.testing.assert_allclose(r.pose[-1], [0.0, 0.1, -0.6, 0.4], atol=1e-12)
    np.testing.assert_allclose(r.pose[:, 0], 0.0, atol=1e-12)
    assert np.all(np.diff(r.pose[:, 3]) >= -1e-15)
    for q, x in zip(r.q[::10], r.pose[::10]):
        np.testing.assert_allclose(kin.forward(q), x, atol=1e-9)


def test_path_outside_the_workspace_is_refused(kin: Kinematics) -> None:
    cfg = PathConfig(start=(-0.1525, 0.0, -0.95, 0.0))
    with pytest.raises(PathError, match=(
            r"^path leaves the workspace at t = 0\.000 s, pose "
            r"\[-0\.1525, 0\.0000, -0\.9500, 0\.0000\]: pose .* is unreachable: limb \d")):
        make_reference(cfg, kin)


def test_path_leaving_the_workspace_midway_names_the_time(kin: Kinematics) -> None:
    cfg = PathConfig(start=(0.0, 0.0, -0.8, 0.0), travel=0.3, max_cond=1e12)
    with pytest.raises(PathError, match=r"^path leaves the workspace at t = 0\.(\d+) s") as e:
        make_reference(cfg, kin)
    t_bad = float(str(e.value).split("t = ")[1].split(" s")[0])
    assert 0.0 < t_bad < 0.25


def test_path_near_a_singularity_is_refused_at_the_first_bad_sample(kin: Kinematics
                                                                    ) -> None:
    cfg = PathConfig(start=(0.0, 0.0, -0.30, 0.0), travel=0.3)
    path = PickPath(cfg)
    pose = path.evaluate(np.linspace(0.0, 1.0, cfg.n_samples))[0]
    first, cond = 0, 0.0
    for first, x in enumerate(pose):
        c = kin.conditioning(x)  # reachable up to the first bad sample
        cond = max(c.cond_jacobian, c.cond_a)
        if cond > cfg.max_cond:
            break
    assert 0 < first < cfg.n_samples - 1  # the start is fine: the path drifts into trouble
    with pytest.raises(PathError, match=(
            rf"^path nears a singularity at t = {first * 1e-3:.3f} s, pose \[.*\]: "
            rf"condition number {cond:.4g} exceeds path\.max_cond = 10$")):
        make_reference(cfg, kin)


def test_default_path_is_well_conditioned(ref: JointReference) -> None:
    assert ref.report.worst_cond < 5.0
    assert ref.report.min_serial_margin > 0.5


def test_dense_reference_is_the_path_between_samples(ref: JointReference,
                                                     kin: Kinematics) -> None:
    """The continuous error's reference: at the samples the joint reference itself, between
    them the path (its central differences give dq_d; the samples' chord does not)."""
    from scara_traj.path import dense_reference, dense_times

    m = 8
    q = dense_reference(PathConfig(), kin, m)
    t = dense_times(PathConfig(), m)
    assert q.shape == t.shape + (4,) == ((ref.n_samples - 1) * m + 1, 4)
    assert not q.flags.writeable
    np.testing.assert_allclose(t[::m], ref.t, rtol=0, atol=1e-15)
    np.testing.assert_allclose(q[::m], ref.q, rtol=0, atol=1e-12)
    def cd_error(q: np.ndarray, m: int) -> float:  # central differences at samples 1..N-2
        h = PathConfig().dt / m
        return float(np.max(np.abs((q[m + 1::m] - q[m - 1:-m:m]) / (2 * h) - ref.dq[1:-1])))

    coarse, fine = cd_error(q, m), cd_error(dense_reference(PathConfig(), kin, 2 * m), 2 * m)
    assert coarse < 1e-4  # rad/s, of 7.5 peak (measured 9.1e-5: h^2/6 times the jerk)
    assert 3.5 < coarse / fine < 4.5  # second order: the path itself, not a broken line
    chord = 0.5 * (q[:-1:m] + q[m::m])  # midpoint of the samples' chord
    bow = np.max(np.abs(q[m // 2::m] - chord))
    assert bow > 1e-7  # rad: the path bends between samples; an interpolation would not
    with pytest.raises(PathError, match=r"points per interval must be an integer >= 1"):
        dense_times(PathConfig(), 0)
