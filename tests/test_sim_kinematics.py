"""Kinematics: IK/FK round trips, Jacobians against finite differences, error messages."""

import numpy as np
import pytest

from _sim_helpers import random_poses
from scara_sim.kinematics import (ForwardKinematicsError, Kinematics,
                                  SingularConfigurationError, UnreachablePoseError)
from scara_sim.params import load_robot_params


@pytest.fixture(scope="module")
def kin() -> Kinematics:
    return Kinematics(load_robot_params())


def test_ik_fk_round_trip_on_1000_random_poses(kin: Kinematics) -> None:
    worst = 0.0
    for pose in random_poses(1000, seed=1):
        theta = kin.inverse(pose)
        assert np.max(np.abs(kin.closure(pose, theta))) < 1e-12
        back = kin.forward(theta)
        worst = max(worst, float(np.max(np.abs(back - pose))))
    assert worst < 1e-10


def test_box_is_reachable_and_regular(kin: Kinematics) -> None:
    for pose in random_poses(300, seed=2):
        c = kin.check_regular(pose)
        assert c.cond_jacobian < 4.6  # README: < 5; measured max 4.497 on these poses


def test_jacobian_matches_finite_differences(kin: Kinematics) -> None:
    h = 1e-6
    for pose in random_poses(20, seed=3):
        theta = kin.inverse(pose)
        jac = kin.jacobian(pose, theta)
        fd = np.column_stack([(kin.forward(theta + h * e, guess=pose)
                               - kin.forward(theta - h * e, guess=pose)) / (2 * h)
                              for e in np.eye(4)])
        assert np.allclose(jac, fd, rtol=1e-6, atol=1e-8)


def test_acceleration_maps_match_finite_differences(kin: Kinematics) -> None:
    rng = np.random.default_rng(4)
    h = 1e-6
    for pose in random_poses(10, seed=5):
        theta, dth, ddth = kin.inverse(pose), rng.normal(size=4), rng.normal(size=4)
        xdd = kin.pose_acceleration(theta, dth, ddth, pose=pose)

        def xdot(t: float) -> np.ndarray:
            th = theta + t * dth + 0.5 * t * t * ddth
            return kin.pose_velocity(th, dth + t * ddth, pose=kin.forward(th, guess=pose))
        assert np.allclose(xdd, (xdot(h) - xdot(-h)) / (2 * h), rtol=1e-5, atol=1e-7)
        xd = kin.pose_velocity(theta, dth, pose=pose)
        assert np.allclose(kin.joint_velocity(pose, xd, theta), dth, atol=1e-12)
        assert np.allclose(kin.joint_acceleration(pose, xd, xdd, theta), ddth, atol=1e-9)


def test_unreachable_pose_names_the_limb(kin: Kinematics) -> None:
    with pytest.raises(UnreachablePoseError, match=r"is unreachable: limb \d cannot close"):
        kin.inverse(np.array([0.0, 0.0, -2.0, 0.0]))


def test_singular_configuration_is_refused(kin: Kinematics) -> None:
    # platform nearly at full stretch: bars almost along the proximal links (serial, with
    # all four limbs alike, so cond(J_h) stays ~11: min_b ~ sqrt(dz) must catch it)
    z = -np.sqrt((0.3 + 0.6) ** 2 - (np.hypot(0.286, 0.132) - 0.1) ** 2)
    kin.check_regular(np.array([0.0, 0.0, z + 1e-2, 0.0]))
    with pytest.raises(SingularConfigurationError, match="too near a singularity"):
        kin.check_regular(np.array([0.0, 0.0, z + 1e-8, 0.0]))


def test_bad_vectors_are_refused(kin: Kinematics) -> None:
    with pytest.raises(ValueError, match=r"pose must have shape \(4,\), got \(3,\)"):
        kin.inverse(np.zeros(3))
    with pytest.raises(ValueError, match="theta must be finite"):
        kin.forward(np.array([0.0, np.nan, 0.0, 0.0]))


def test_fk_reports_non_convergence(kin: Kinematics) -> None:
    with pytest.raises(ForwardKinematicsError, match="did not converge|upper assembly mode"):
        kin.forward(np.array([1.5, 1.5, 1.5, 1.5]), guess=np.array([0.0, 0.0, 0.5, 0.0]))
