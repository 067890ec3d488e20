"""Discrete ZOH PD loop: the issue's numbers and the guard's outcomes."""

import numpy as np
import pytest

from scara_control.stability import (Stability, UnstableLoopError, UnstableLoopWarning,
                                     check_path, closed_loop_matrix, critical_inertia, enforce,
                                     spectral_radius)

KP, KD, DT = 2.4e4, 120.0, 1e-3


def test_single_joint_radius_is_079():
    assert spectral_radius(0.08, KP, KD, DT) == pytest.approx(0.792, abs=1e-3)


def _delayed_radius(m: float) -> float:
    """Largest root modulus of the one-sample-delayed loop, independent of the code's
    matrix: x_n+1 = A x_n - B K x_n-1 has characteristic polynomial det(z^2 I - z A + B K)
    with A = [[1, dt], [0, 1]], B = [dt^2 / 2m, dt / m], K = [Kp, Kd]."""
    b1, b2 = 0.5 * DT * DT / m, DT / m
    p11, p12 = [1.0, -1.0, b1 * KP], [-DT, b1 * KD]  # z^2 - z + b1 Kp, -dt z + b1 Kd
    p21, p22 = [b2 * KP], [1.0, -1.0, b2 * KD]
    char = np.polysub(np.polymul(p11, p22), np.polymul(p12, p21))
    return float(np.max(np.abs(np.roots(char))))


def test_critical_inertia_without_and_with_delay():
    assert critical_inertia(KP, KD, DT) == pytest.approx(KD * DT / 2, rel=1e-6)  # 0.06
    # delay 1: bisection on the independent characteristic polynomial
    low, high = 0.01, 1.0
    assert _delayed_radius(low) > 1.0 > _delayed_radius(high)
    for _ in range(80):
        mid = 0.5 * (low + high)
        low, high = (mid, high) if _delayed_radius(mid) > 1.0 else (low, mid)
    assert critical_inertia(KP, KD, DT, delay=1) == pytest.approx(high, rel=1e-9)
    assert spectral_radius(0.08, KP, KD, DT, delay=1) == pytest.approx(_delayed_radius(0.08),
                                                                       rel=1e-9)


def test_zoh_matrix_matches_simulation_of_double_integrator():
    # one step of the closed loop equals the exact ZOH solution of M qdd = u
    m, q, v = 0.1, 0.01, -0.2
    u = -KP * q - KD * v
    x1 = closed_loop_matrix(m, KP, KD, DT) @ np.array([q, v])
    assert x1 == pytest.approx([q + DT * v + 0.5 * DT**2 * u / m, v + DT * u / m], rel=1e-12)


def test_multijoint_decoupled_equals_single_joint():
    ms = np.diag([0.08, 0.2, 0.5, 1.0])
    expected = max(spectral_radius(m, KP, KD, DT) for m in np.diag(ms))
    assert spectral_radius(ms, KP, KD, DT) == pytest.approx(expected, rel=1e-9)


def test_check_path_outcomes_and_enforce():
    stable = check_path(np.array([np.eye(2) * 0.2] * 3), KP, KD, DT)
    assert stable.outcome is Stability.STABLE
    marginal = check_path(np.array([np.eye(2) * 0.08]), KP, KD, DT, corners=((0.0, 120.0),))
    assert marginal.outcome is Stability.MARGINAL and marginal.worst_corner == (0.0, 120.0)
    with pytest.warns(UnstableLoopWarning, match="gain corner"):
        enforce(marginal)
    unstable = check_path(np.array([np.eye(2) * 0.2, np.eye(2) * 0.05]), KP, KD, DT)
    assert unstable.outcome is Stability.UNSTABLE and unstable.worst_sample == 1
    with pytest.raises(UnstableLoopError, match=r"spectral radius \d\.\d+ >= 1 at sample 1"):
        enforce(unstable)
    with pytest.warns(UnstableLoopWarning, match="unstable"):
        enforce(unstable, "warn")
    with pytest.raises(ValueError, match="stability action must be error, warn or ignore"):
        enforce(stable, "maybe")


def test_bad_arguments():
    with pytest.raises(ValueError, match="inertia must be square"):
        closed_loop_matrix(np.ones((2, 3)), KP, KD, DT)
    with pytest.raises(ValueError, match="gain must be scalar"):
        closed_loop_matrix(np.eye(2), np.ones(3), KD, DT)
    with pytest.raises(ValueError, match="no stability boundary"):
        critical_inertia(KP, KD, DT, low=1.0, high=2.0)


def _small_case(n=30):
    from types import SimpleNamespace
    from scara_control.config import load_experiment
    from scara_sim.kinematics import Kinematics
    from scara_sim.lumped import LumpedDynamics
    from scara_sim.params import load_robot_params
    from scara_traj.path import load_path_config, make_reference
    full = make_reference(load_path_config(), Kinematics(load_robot_params()))
    ref = SimpleNamespace(q=full.q[:n], dq=full.dq[:n], ddq=full.ddq[:n], dt=full.dt)
    return ref, LumpedDynamics(load_experiment().nominal)


def test_lifted_response_is_causal_and_starts_with_zoh_input_matrix():
    from scara_control.gain_design import lifted_response
    ref, nom = _small_case()
    g = lifted_response(nom, ref.q, ref.dq, ref.ddq, KP, KD, DT)
    s = ref.q.shape[0] - 1
    assert g.shape == (8 * s, 4 * s)
    assert np.all(g[:8 * 5, 4 * 5:] == 0.0)  # dx(1..5) does not see u(5..)
    # first Markov parameter: the ZOH of M qdd = u over one sample (linear terms are O(dt^3))
    minv = np.linalg.inv(nom.mass_matrix(ref.q[3]))
    block = g[8 * 3:8 * 3 + 8, 4 * 3:4 * 3 + 4]
    np.testing.assert_allclose(block[:4], 0.5 * DT**2 * minv, rtol=2e-2)
    np.testing.assert_allclose(block[4:], DT * minv, rtol=2e-2)
    with pytest.raises(ValueError, match="reference arrays must share shape"):
        lifted_response(nom, ref.q[:1], ref.dq[:1], ref.ddq[:1], KP, KD, DT)


def test_computed_scale_minimises_the_norm_and_converges():
    from scara_control.gain_design import (best_scale, gain_direction, learning_report,
                                           lifted_response)
    ref, nom = _small_case()
    g = lifted_response(nom, ref.q, ref.dq, ref.ddq, KP, KD, DT)
    s = g.shape[1] // 4
    gam = gain_direction(0.0, KD, s)
    best = best_scale(g, gam)
    assert best.norm < 1.0 and best.radius < 1.0  # monotone convergence (nominal model)
    for c in (0.5 * best.gain, 1.5 * best.gain):
        assert learning_report(g, gam, c).norm >= best.norm - 1e-6
    assert learning_report(g, gam, 4.0).radius > 1.0  # too much gain diverges
    with pytest.raises(ValueError, match="shift must be 0 or 1"):
        learning_report(g, gam, 1.0, shift=2)
