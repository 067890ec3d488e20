"""MuJoCo engine (scara_sim.mujoco_plant) against the Pinocchio plant, its oracle.

Open-loop replay of the pick path's feedforward torques on both engines; the generated
MJCF against RobotParams (masses, geometry at a Pinocchio-assembled configuration, the
projected mass matrix); engine selection and its refusal.
"""

import dataclasses

import mujoco
import numpy as np
import pytest

from scara_common.config import ParameterError
from scara_sim.kinematics import ForwardKinematicsError, Kinematics
from scara_sim.model_api import StateError
from scara_sim.mujoco_plant import MujocoPlant, feedforward_torques, mjcf, replay
from scara_sim.params import load_robot_params
from scara_sim.plant import Plant, PlantConfig, load_plant_config, make_plant
from scara_traj.path import load_path_config, make_reference

POSE = np.array([0.03, -0.02, -0.55, 0.4])


@pytest.fixture(scope="module")
def robot():  # noqa: ANN201
    return load_robot_params()


@pytest.fixture(scope="module")
def pick(robot):  # noqa: ANN001, ANN201
    """Both engines under the same torques over one iteration: the pick path's feedforward
    plus seeded steps of 2 N m rms (a feedback loop's sample-to-sample jumps). The Pinocchio
    plant with the RK4 scheme, MujocoPlant's integrator (its default adaptive scheme is 4.5e-3
    deg from this RK4, the RK4's own error)."""
    cfg = dataclasses.replace(load_plant_config(), engine="mujoco")
    ref = make_reference(load_path_config(), Kinematics(robot))
    pin_plant = Plant(None, dataclasses.replace(cfg, integrator=dataclasses.replace(
        cfg.integrator, scheme="rk4")), robot)
    tau = feedforward_torques(pin_plant.model, cfg, ref.q, ref.dq, ref.ddq)
    tau += np.random.default_rng(7).normal(0.0, 2.0, tau.shape)
    x0 = np.concatenate([ref.q[0], ref.dq[0]])
    return (replay(pin_plant, x0, tau, ref.dt), replay(make_plant(cfg, robot), x0, tau, ref.dt))


def test_engines_agree_over_one_iteration_of_open_loop_torques(pick) -> None:  # noqa: ANN001
    """Measured 2.4e-5 deg (RK4 on mj_forward, friction per stage, solref 2 ms, solimp
    0.9999, screw as armature); friction held over the step: 1.2e-2 deg; screw as a soft
    joint equality: 1.4e-2 deg."""
    xp, xm = pick
    assert np.degrees(np.ptp(xp[:, :4], axis=0)).max() > 40.0  # it moved (44 deg)
    dev = np.degrees(np.abs(xm[:, :4] - xp[:, :4])).max()
    assert dev < 3e-5  # measured 2.4e-5
    # velocities [deg/s], measured 2.7e-3
    assert np.degrees(np.abs(xm[:, 4:] - xp[:, 4:])).max() < 4e-3


def _changed(robot):  # noqa: ANN001, ANN202
    return dataclasses.replace(robot, a_x=0.30, b=0.33, l=0.62, r=0.09, m_b=0.6, m_l=0.31,
                               m_1=1.1, m_2=0.8, platform_gap=0.01)


@pytest.mark.parametrize("which, screw", [("default", "armature"), ("changed", "armature"),
                                           ("changed", "equality")])
def test_mjcf_follows_robot_params(robot, which: str, screw: str) -> None:  # noqa: ANN001
    p = robot if which == "default" else _changed(robot)
    cfg = PlantConfig(engine="mujoco")
    plant = MujocoPlant(dataclasses.replace(cfg, mujoco=dataclasses.replace(
        cfg.mujoco, screw=screw)), p)
    m, d = plant.mj_model, plant.mj_data
    rows = {"armature": 12, "equality": 13}[screw]
    assert (m.nv, m.neq) == ({"armature": 16, "equality": 17}[screw], rows // 3 + rows % 3)
    for i in range(4):
        assert m.body(f"link_{i + 1}").mass[0] == pytest.approx(p.m_b, rel=1e-12)
        assert m.body(f"bar_{i + 1}").mass[0] == pytest.approx(2 * p.m_l, rel=1e-12)
    assert m.body("platform").mass[0] == pytest.approx(p.m_2, rel=1e-12)
    assert m.body("upper").mass[0] == pytest.approx(p.m_1, rel=1e-12)
    # geometry: at the state Pinocchio's FK assembles, MuJoCo's sites meet the attachment
    # points of Kinematics (A_i, b, l, r, gap all enter)
    kin = Kinematics(p)
    theta = kin.inverse(POSE)
    plant.set_state(np.concatenate([theta, np.zeros(4)]))
    mujoco.mj_kinematics(m, d)
    c = kin.attachment_points(POSE)
    for i in range(4):
        assert np.abs(d.site(f"bar_end_{i + 1}").xpos - c[i]).max() < 1e-13
        assert np.abs(d.site(f"attach_{i + 1}").xpos - c[i]).max() < 1e-13
        assert np.abs(d.body(f"bar_{i + 1}").xpos - kin.elbow_points(theta)[i]).max() < 1e-13
    # inertia: S^T M_mujoco S = Pinocchio's reduced mass matrix (S from the projection)
    ts = plant.model.tree_state(theta)
    s = np.zeros((m.nv, 4))
    s[plant._dst] = ts.s[plant._src]
    s[plant._i_upper] = -plant.model.kin.screw * ts.s[plant._i_phi]
    mujoco.mj_forward(m, d)
    assert d.nefc == rows and np.abs(d.efc_pos).max() < 1e-13  # loops (and screw) closed
    assert np.abs(plant.pose() - POSE).max() < 1e-11  # FK round trip: 2e-13
    full = np.zeros((m.nv, m.nv))
    mujoco.mj_fullM(m, d, full)
    m_ref = plant.model.mass_matrix(theta)
    assert np.abs(s.T @ full @ s - m_ref).max() < 1e-11 * np.abs(m_ref).max()  # measured 2e-13


def test_changed_params_change_the_model(robot) -> None:  # noqa: ANN001
    """The MJCF is generated, not fixed: another b moves the elbows, another m_l the bars."""
    a = mujoco.MjModel.from_xml_string(mjcf(robot))
    b = mujoco.MjModel.from_xml_string(mjcf(_changed(robot)))
    assert a.body("bar_1").pos[0] == pytest.approx(robot.b) and b.body("bar_1").pos[0] == 0.33
    assert b.body("bar_2").mass[0] == pytest.approx(0.62)


def test_engine_selection_and_refusal(robot) -> None:  # noqa: ANN001
    assert type(make_plant(PlantConfig(), robot)) is Plant
    assert type(make_plant(PlantConfig(engine="mujoco"), robot)) is MujocoPlant
    with pytest.raises(ParameterError,
                       match=r"^parameter 'engine' = 'bullet' is not one of: pinocchio, mujoco$"):
        PlantConfig(engine="bullet")
    with pytest.raises(ParameterError,
                       match=r"^parameter 'mujoco.integrator' = 'rk4' is not one of: RK4, "
                             r"mj_RK4, implicitfast, Euler$"):
        dataclasses.replace(PlantConfig(), mujoco=dataclasses.replace(
            PlantConfig().mujoco, integrator="rk4"))


def test_mujoco_plant_refuses_bad_input(robot) -> None:  # noqa: ANN001
    plant = MujocoPlant(PlantConfig(engine="mujoco"), robot)
    with pytest.raises(StateError, match=r"^x must be a finite array of shape \(8,\)"):
        plant.step(np.zeros(7), np.zeros(4), 1e-3)
    with pytest.raises(TypeError, match=r"^robot must be a RobotParams, got NoneType$"):
        MujocoPlant(PlantConfig(engine="mujoco"), None)


def test_both_engines_refuse_the_upper_assembly_mode_at_the_same_step(robot):  # noqa: ANN001
    """-60 N m on every joint folds the links up; the per-step guard (stepper.check) stops
    both engines at the same step (measured: step 115 on both)."""
    steps = []
    for engine in ("pinocchio", "mujoco"):
        plant = make_plant(PlantConfig(engine=engine), robot)
        x = np.concatenate([Kinematics(robot).inverse(POSE), np.zeros(4)])
        with pytest.raises(ForwardKinematicsError, match="gives the upper assembly mode$"):
            for k in range(300):
                x = plant.step(x, np.full(4, -60.0), 1e-3)
        steps.append(k)
    assert steps[0] == steps[1] and steps[0] > 50
