"""MuJoCo engine (scara_sim.mujoco_plant) against the Pinocchio plant, its oracle.

Honest MuJoCo stepping (mj_step, MuJoCo's friction) against the Pinocchio plant over one
closed-loop iteration's applied torques replayed open loop, and against a bare mj_step
loop; dense output; 'project_rk4_on_mj_forward' (the project's RK4 on mj_forward) over the
pick path's feedforward torques; the generated MJCF against RobotParams (masses, geometry
at a Pinocchio-assembled configuration, the projected mass matrix); engine selection.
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
from scara_sim.plant import (PROJECT_RK4, FrictionConfig, Plant, PlantConfig,
                             load_plant_config, make_plant)
from scara_traj.path import load_path_config, make_reference

POSE = np.array([0.03, -0.02, -0.55, 0.4])


@pytest.fixture(scope="module")
def robot():  # noqa: ANN201
    return load_robot_params()


@pytest.fixture(scope="module")
def pick(robot):  # noqa: ANN001, ANN201
    """Both engines under the same torques over one iteration: the pick path's feedforward
    plus seeded steps of 2 N m rms (a feedback loop's sample-to-sample jumps). The Pinocchio
    plant with the RK4 scheme, as the project's RK4 on mj_forward (the plant's default adaptive
    scheme is 4.5e-3 deg from this RK4, the RK4's own error)."""
    cfg = _with(load_plant_config(), "mujoco", integrator=PROJECT_RK4)
    ref = make_reference(load_path_config(), Kinematics(robot))
    pin_plant = Plant(None, dataclasses.replace(cfg, integrator=dataclasses.replace(
        cfg.integrator, scheme="rk4")), robot)
    tau = feedforward_torques(pin_plant.model, cfg, ref.q, ref.dq, ref.ddq)
    tau += np.random.default_rng(7).normal(0.0, 2.0, tau.shape)
    x0 = np.concatenate([ref.q[0], ref.dq[0]])
    return (replay(pin_plant, x0, tau, ref.dt), replay(make_plant(cfg, robot), x0, tau, ref.dt))


def test_project_rk4_on_mj_forward_agrees_over_one_iteration(pick) -> None:  # noqa: ANN001
    """'project_rk4_on_mj_forward' integrates Plant's ODE with Plant's RK4 (tanh friction per
    stage), so it only checks MuJoCo's dynamics: measured 2.4e-5 deg (solref 2 ms, solimp
    0.9999, screw as armature); screw as a soft joint equality: 1.4e-2 deg."""
    xp, xm = pick
    assert np.degrees(np.ptp(xp[:, :4], axis=0)).max() > 40.0  # it moved (44 deg)
    dev = np.degrees(np.abs(xm[:, :4] - xp[:, :4])).max()
    assert dev < 3e-5  # measured 2.4e-5
    # velocities [deg/s], measured 2.7e-3
    assert np.degrees(np.abs(xm[:, 4:] - xp[:, 4:])).max() < 4e-3


def _with(cfg: PlantConfig, engine: str, substeps: int = 1,
          friction: FrictionConfig | None = None, **mj: object) -> PlantConfig:
    return dataclasses.replace(
        cfg, engine=engine, friction=cfg.friction if friction is None else friction,
        integrator=dataclasses.replace(cfg.integrator, substeps=substeps),
        mujoco=dataclasses.replace(cfg.mujoco, **mj))


@pytest.fixture(scope="module")
def closed_loop():  # noqa: ANN201
    """The applied torques and start of iteration 1 of the default experiment
    (fuzzy_adaptive_ilc, closed loop on the Pinocchio plant, batch engine)."""
    from scara_control.config import load_experiment
    from scara_control.engine import build_setup, run_iteration

    cfg = load_experiment(None, 1, {})
    setup = build_setup(cfg)
    rec = run_iteration(setup.controller, setup.simulator, setup.reference, 1)
    return cfg, rec.tau_applied, rec.x[0], setup.reference.dt


def _dev(a: np.ndarray, b: np.ndarray, i: slice = slice(0, 4)) -> float:
    return float(np.degrees(np.abs(a[:, i] - b[:, i])).max())


def test_mj_step_cross_checks_the_pinocchio_plant(closed_loop) -> None:  # noqa: ANN001
    """Two independent models (MJCF tree + MuJoCo's soft equalities and integrator, against
    Pinocchio's constraintDynamics + the project's RK4), friction off: measured 7.0e-6 deg,
    velocities 2.6e-3 deg/s. The remainder is the equalities' softness: at solref 0.5 ms
    (4 sub-steps, MuJoCo's floor 2 h) it falls to 4.6e-7 deg; at 4 ms it rises to 2.1e-5."""
    cfg, tau, x0, dt = closed_loop
    off = FrictionConfig()
    xp = replay(make_plant(_with(cfg.plant, "pinocchio", 4, off), cfg.robot), x0, tau, dt)
    assert np.degrees(np.ptp(xp[:, :4], axis=0)).max() > 40.0  # it moved (44 deg)
    xm = replay(make_plant(_with(cfg.plant, "mujoco", 1, off), cfg.robot), x0, tau, dt)
    assert 3e-6 < _dev(xm, xp) < 8e-6  # measured 6.96e-6
    assert _dev(xm, xp, slice(4, 8)) < 3.5e-3  # measured 2.6e-3 deg/s
    stiff = make_plant(_with(cfg.plant, "mujoco", 4, off, timeconst=5e-4), cfg.robot)
    assert _dev(replay(stiff, x0, tau, dt), xp) < 6e-7  # measured 4.56e-7


def test_the_honest_engine_is_mj_step_with_mujocos_friction(closed_loop) -> None:  # noqa: ANN001
    """MujocoPlant.step equals a bare mj_step loop on its MJCF bit for bit (friction on,
    2 sub-steps); the MJCF carries the friction as damping + frictionloss, and dry friction
    holds a load below the Coulomb torque still, where the tanh model creeps."""
    cfg, tau, x0, dt = closed_loop
    pcfg = _with(cfg.plant, "mujoco", 2)
    plant = make_plant(pcfg, cfg.robot)
    assert 'damping="0.05" frictionloss="0.25"' in plant.xml
    m = mujoco.MjModel.from_xml_string(plant.xml)
    d = mujoco.MjData(m)
    data = plant.new_data()
    plant.set_state(data, x0)
    d.qpos[:], d.qvel[:] = data.mj_data.qpos, data.mj_data.qvel
    m.opt.timestep = dt / 2
    it = [m.joint(f"theta_{i + 1}").dofadr[0] for i in range(4)]
    x = x0
    for k in range(60):
        x = plant.step(data, x, tau[k], dt)
        d.qfrc_applied[it] = tau[k]
        mujoco.mj_step(m, d)
        mujoco.mj_step(m, d)
        assert np.array_equal(x, np.concatenate([d.qpos[it], d.qvel[it]]))
    # stiction: gravity plus 0.15 N m on every joint (Coulomb 0.25), from rest, 0.2 s
    legacy = make_plant(_with(cfg.plant, "mujoco", integrator=PROJECT_RK4), cfg.robot)
    assert "frictionloss" not in legacy.xml
    th = Kinematics(cfg.robot).inverse(POSE)
    load = plant.model.gravity(th) + 0.15
    speed = {}
    for name, p in (("mj_step", plant), ("tanh", legacy)):
        x, data = np.concatenate([th, np.zeros(4)]), p.new_data()
        for _ in range(200):
            x = p.step(data, x, load, dt)
        speed[name] = np.abs(x[4:]).max()
    assert speed["mj_step"] < 2e-6 and speed["tanh"] > 3e-3  # measured 5.5e-7, 6.9e-3


def test_step_dense(closed_loop) -> None:  # noqa: ANN001
    """X at sub-step boundaries is the sub-step state (4 sub-steps, m = 4: the same as four
    steps of dt/4); between them a cubic Hermite (m = 3), against 12 sub-steps of dt/12;
    x_next and the state left behind are step's."""
    cfg, tau, x0, dt = closed_loop
    for integ in ("RK4", PROJECT_RK4):
        dense = make_plant(_with(cfg.plant, "mujoco", 4, integrator=integ), cfg.robot)
        plain = make_plant(_with(cfg.plant, "mujoco", 4, integrator=integ), cfg.robot)
        fine = make_plant(_with(cfg.plant, "mujoco", 1, integrator=integ), cfg.robot)
        xd = xp = xf = x0
        dd, dp, df = dense.new_data(), plain.new_data(), fine.new_data()
        for k in range(40):
            xd, X = dense.step_dense(dd, xd, tau[k], dt, 4)
            xp = plain.step(dp, xp, tau[k], dt)
            assert np.array_equal(xd, xp) and X.shape == (3, 8)
            for j in range(3):
                xf = fine.step(df, xf, tau[k], dt / 4)
                assert np.array_equal(X[j], xf)
            xf = fine.step(df, xf, tau[k], dt / 4)
        x1, X1 = dense.step_dense(dd, xd, tau[40], dt, 1)
        assert X1.shape == (0, 8) and np.array_equal(x1, plain.step(dp, xp, tau[40], dt))
    off = FrictionConfig()  # (stick-slip events would dominate both gaps)
    herm = make_plant(_with(cfg.plant, "mujoco", 4, off), cfg.robot)
    ref = make_plant(_with(cfg.plant, "mujoco", 12, off), cfg.robot)
    x, dh, dr = x0, herm.new_data(), ref.new_data()
    gap = np.zeros(4)  # interpolated theta, dtheta; x_next theta, dtheta (h = dt/4 vs dt/12)
    for k in range(250):
        xh, X = herm.step_dense(dh, x, tau[k], dt, 3)
        x, R = ref.step_dense(dr, x, tau[k], dt, 3)  # herm restarts from ref's x: one interval
        gap = np.maximum(gap, [np.abs(X - R)[:, :4].max(), np.abs(X - R)[:, 4:].max(),
                               np.abs(xh - x)[:4].max(), np.abs(xh - x)[4:].max()])
    # measured 5.1e-9 rad, 1.4e-5 rad/s: no more than sampled states differ by (1.0e-8,
    # 1.7e-5) between the two sub-step sizes
    assert gap[0] < 8e-9 and gap[1] < 2e-5 and gap[0] < gap[2] and gap[1] < gap[3], gap
    with pytest.raises(StateError, match=r"^m must be an int >= 1, got 0$"):
        herm.step_dense(dh, xh, tau[0], dt, 0)
    with pytest.raises(StateError, match=r"^m must be an int >= 1, got 2.0$"):
        herm.step_dense(dh, xh, tau[0], dt, 2.0)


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
    data = plant.new_data()
    m, d = plant.mj_model, data.mj_data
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
    plant.set_state(data, np.concatenate([theta, np.zeros(4)]))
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
    assert np.abs(plant.pose(data) - POSE).max() < 1e-11  # FK round trip: 2e-13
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
                             r"implicitfast, Euler, project_rk4_on_mj_forward$"):
        dataclasses.replace(PlantConfig(), mujoco=dataclasses.replace(
            PlantConfig().mujoco, integrator="rk4"))


def test_mujoco_plant_refuses_bad_input(robot) -> None:  # noqa: ANN001
    plant = MujocoPlant(PlantConfig(engine="mujoco"), robot)
    with pytest.raises(StateError, match=r"^x must be a finite array of shape \(8,\)"):
        plant.step(plant.new_data(), np.zeros(7), np.zeros(4), 1e-3)
    with pytest.raises(TypeError, match=r"^robot must be a RobotParams, got NoneType$"):
        MujocoPlant(PlantConfig(engine="mujoco"), None)


def test_both_engines_refuse_the_upper_assembly_mode_at_the_same_step(robot):  # noqa: ANN001
    """-60 N m on every joint folds the links up; the per-step guard (stepper.check) stops
    both engines at the same step (measured: step 115 on both)."""
    steps = []
    for engine in ("pinocchio", "mujoco"):
        plant = make_plant(PlantConfig(engine=engine), robot)
        x = np.concatenate([Kinematics(robot).inverse(POSE), np.zeros(4)])
        data = plant.new_data()
        with pytest.raises(ForwardKinematicsError, match="gives the upper assembly mode$"):
            for k in range(300):
                x = plant.step(data, x, np.full(4, -60.0), 1e-3)
        steps.append(k)
    assert steps[0] == steps[1] and steps[0] > 50
