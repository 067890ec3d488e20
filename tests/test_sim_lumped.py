"""The paper's lumped model (Eq. 2-3): consistency, Property 3 regressor, errors."""

import dataclasses

import numpy as np
import pytest

from _sim_helpers import pick_reference, random_poses
from scara_sim.lumped import LumpedDynamics, LumpedParameters
from scara_sim.model_api import DynamicsModel, StateError
from scara_sim.params import RobotParams, load_robot_params


@pytest.fixture(scope="module")
def lumped() -> LumpedDynamics:
    return LumpedDynamics(load_robot_params())


def _states(lumped: LumpedDynamics, n: int, seed: int):  # noqa: ANN202
    rng = np.random.default_rng(seed)
    for pose in random_poses(n, seed):
        yield lumped.kin.inverse(pose), 3.0 * rng.normal(size=4), 20.0 * rng.normal(size=4)


def test_is_a_dynamics_model(lumped: LumpedDynamics) -> None:
    assert isinstance(lumped, DynamicsModel)


def test_parameters_follow_eq_3(lumped: LumpedDynamics) -> None:
    p = lumped.params
    base = LumpedParameters.from_robot(p)
    assert base.mu_1 == pytest.approx(0.9789 + 2 * 0.2670)
    assert base.inertia_b == pytest.approx((0.5101 / 3 + 0.2670) * 0.3 ** 2)
    assert base.gravity_b == pytest.approx((0.5101 / 2 + 0.2670) * 0.3 * 9.81)
    m1, m2 = lumped.platform_masses()
    assert np.allclose(np.diag(m1), [base.mu_1] * 3 + [0.0])
    assert np.allclose(np.diag(m2), [base.mu_2] * 3 + [0.0])


def test_regressor_reproduces_inverse_dynamics(lumped: LumpedDynamics) -> None:
    for th, dth, ddth in _states(lumped, 30, 1):
        y = lumped.regressor(th, dth, ddth)
        tau = lumped.inverse(th, dth, ddth)
        assert np.allclose(y @ lumped.parameter_vector(), tau, rtol=1e-12, atol=1e-12)
    # and the regressor is parameter-free: another robot's masses, same geometry -> same Y
    other = LumpedDynamics(dataclasses.replace(lumped.params, m_1=2.0, m_b=0.1))
    assert np.allclose(other.regressor(th, dth, ddth), y, atol=1e-12)
    assert not np.allclose(other.inverse(th, dth, ddth), tau)


def test_forward_inverts_inverse(lumped: LumpedDynamics) -> None:
    for th, dth, ddth in _states(lumped, 30, 2):
        back = lumped.forward(th, dth, lumped.inverse(th, dth, ddth))
        assert np.max(np.abs(back - ddth)) <= 1e-9 * max(1.0, np.max(np.abs(ddth)))


def test_mass_matrix_spd_along_pick_path(lumped: LumpedDynamics) -> None:
    ref = pick_reference(lumped.kin)
    for q in ref.q[::5]:
        m = lumped.mass_matrix(q)
        assert np.allclose(m, m.T, atol=0.0)
        assert np.min(np.linalg.eigvalsh(m)) > lumped.base.inertia_b * 0.999


def test_coriolis_matrix_and_skew_symmetry(lumped: LumpedDynamics) -> None:
    h = 1e-6
    for th, dth, _ in _states(lumped, 5, 3):
        c = lumped.coriolis_matrix(th, dth)
        assert np.allclose(c @ dth, lumped.bias(th, dth) - lumped.gravity(th), atol=1e-12)
        m_dot = (lumped.mass_matrix(th + h * dth) - lumped.mass_matrix(th - h * dth)) / (2 * h)
        n = m_dot - 2.0 * c
        assert np.max(np.abs(n + n.T)) < 1e-7 * np.max(np.abs(n))


def test_gravity_is_the_gradient_of_the_potential(lumped: LumpedDynamics) -> None:
    h = 1e-6
    zero = np.zeros(4)
    for th, _, _ in _states(lumped, 5, 4):
        fd = [(lumped.energy(th + h * e, zero).potential
               - lumped.energy(th - h * e, zero).potential) / (2 * h) for e in np.eye(4)]
        assert np.allclose(lumped.gravity(th), fd, rtol=1e-6, atol=1e-8)


def test_bad_input_is_refused(lumped: LumpedDynamics) -> None:
    with pytest.raises(TypeError, match="params must be a RobotParams, got dict"):
        LumpedDynamics({})  # type: ignore[arg-type]
    with pytest.raises(StateError, match=r"dtheta must have shape \(4,\), got \(3,\)"):
        lumped.bias(np.zeros(4) - 0.6, np.zeros(3))
    with pytest.raises(StateError, match="tau must be finite"):
        lumped.forward(np.zeros(4) - 0.6, np.zeros(4), np.array([0.0, np.inf, 0.0, 0.0]))


def test_unreachable_joint_angles_are_refused() -> None:
    lumped = LumpedDynamics(RobotParams())
    with pytest.raises(ValueError, match="forward kinematics"):
        lumped.mass_matrix(np.array([0.5, 0.5, -1.5, -1.5]))


def test_warm_start_survives_far_jumps() -> None:
    """The FK predictor from the previous call must not change the answer."""
    params = load_robot_params()
    warm = LumpedDynamics(params)
    for pose in random_poses(20, seed=7):
        th = warm.kin.inverse(pose)
        assert np.allclose(warm.pose(th), pose, atol=1e-10)
        assert np.allclose(warm.mass_matrix(th), LumpedDynamics(params).mass_matrix(th),
                           rtol=1e-12, atol=1e-14)
