"""Pinocchio closed-chain dynamics: constraints, lumped equivalence, oracle, errors."""

import numpy as np
import pytest

from _sim_helpers import pick_reference, random_poses
from scara_sim.dynamics import ClosedChainDynamics, ModelConfig
from scara_sim.stepper import ConstraintStepper
from scara_sim.kinematics import ForwardKinematicsError, SingularConfigurationError
from scara_sim.lumped import LumpedDynamics
from scara_sim.model_api import DynamicsModel
from scara_sim.params import load_robot_params

LUMPED_CFG = ModelConfig(bar_inertia="lumped", ee_inertia=0.0)


@pytest.fixture(scope="module")
def params():  # noqa: ANN201
    return load_robot_params()


@pytest.fixture(scope="module")
def real(params) -> ClosedChainDynamics:  # noqa: ANN001
    return ClosedChainDynamics(params)


@pytest.fixture(scope="module")
def equiv(params) -> ClosedChainDynamics:  # noqa: ANN001
    return ClosedChainDynamics(params, LUMPED_CFG)


def _states(kin, n: int, seed: int):  # noqa: ANN001, ANN202
    rng = np.random.default_rng(seed)
    for pose in random_poses(n, seed):
        yield kin.inverse(pose), 3.0 * rng.normal(size=4), 20.0 * rng.normal(size=4)


def _rel(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.max(np.abs(a - b)) / np.max(np.abs(b)))


def test_is_a_dynamics_model(real: ClosedChainDynamics) -> None:
    assert isinstance(real, DynamicsModel)
    assert real.model.nv == 16  # 4 actuated + 4 x 2 elbow + 3 platform + phi


def test_tree_state_satisfies_the_constraints(real: ClosedChainDynamics) -> None:
    """Pinocchio's own kinematics of (q, S thdot, Sdot thdot) close every limb."""
    for th, dth, _ in _states(real.kin, 10, 1):
        pos, vel, acc = real.constraint_residuals(real.tree_state(th, dth))
        assert np.max(np.abs(pos)) < 1e-12
        assert np.max(np.abs(vel)) < 1e-12 * max(1.0, np.max(np.abs(dth)))
        assert np.max(np.abs(acc)) < 1e-11 * max(1.0, np.max(np.abs(dth)) ** 2)


def test_lumped_bars_match_the_paper_model(params, equiv) -> None:  # noqa: ANN001
    """Point-mass bars, no end-effector inertia: the same mechanism as Eq. (2)-(3)."""
    lumped = LumpedDynamics(params)
    ref = pick_reference(lumped.kin)
    samples = list(zip(ref.q[::10], ref.dq[::10])) + [s[:2] for s in _states(lumped.kin, 20, 2)]
    for th, dth in samples:
        assert _rel(equiv.mass_matrix(th), lumped.mass_matrix(th)) < 1e-9
        assert _rel(equiv.gravity(th), lumped.gravity(th)) < 1e-9
        cd_equiv = equiv.bias(th, dth) - equiv.gravity(th)
        cd_lumped = lumped.bias(th, dth) - lumped.gravity(th)
        if np.max(np.abs(cd_lumped)) > 0.0:
            assert _rel(cd_equiv, cd_lumped) < 1e-9
        e1, e2 = equiv.energy(th, dth), lumped.energy(th, dth)
        assert e1.kinetic == pytest.approx(e2.kinetic, rel=1e-9, abs=1e-12)
        assert e1.potential == pytest.approx(e2.potential, rel=1e-9)


def test_lumped_model_with_end_effector_inertia_matches_pinocchio(params) -> None:  # noqa: ANN001
    """LumpedDynamics(ee_inertia=I) against Pinocchio's tree with the same end-effector
    inertia: the screw-reflected rotation term of M, C dtheta and the kinetic energy."""
    inertia = 1.0e-5
    pin_model = ClosedChainDynamics(params, ModelConfig(bar_inertia="lumped",
                                                        ee_inertia=inertia))
    lumped = LumpedDynamics(params, ee_inertia=inertia)
    paper = LumpedDynamics(params)
    for th, dth, ddth in _states(lumped.kin, 10, 5):
        assert _rel(pin_model.mass_matrix(th), lumped.mass_matrix(th)) < 1e-9
        assert _rel(pin_model.bias(th, dth), lumped.bias(th, dth)) < 1e-9
        assert _rel(pin_model.inverse(th, dth, ddth), lumped.inverse(th, dth, ddth)) < 1e-9
        assert pin_model.energy(th, dth).kinetic == pytest.approx(
            lumped.energy(th, dth).kinetic, rel=1e-9)
        # the term is large: the paper's model is far off without it
        assert _rel(pin_model.mass_matrix(th), paper.mass_matrix(th)) > 0.05
        c = lumped.coriolis_matrix(th, dth)
        assert np.allclose(c @ dth, lumped.bias(th, dth) - lumped.gravity(th), atol=1e-12)
    with pytest.raises(ValueError, match=r"ee_inertia must be finite and >= 0, got -1\.0"):
        LumpedDynamics(params, ee_inertia=-1.0)


def test_uniform_bars_differ_from_the_paper_model(params) -> None:  # noqa: ANN001
    """Real rod inertia (no end-effector inertia): a few percent, figures in the README."""
    lumped = LumpedDynamics(params)
    real = ClosedChainDynamics(params, ModelConfig(bar_inertia="uniform", ee_inertia=0.0))
    ref = pick_reference(lumped.kin)
    worst_m = max(_rel(real.mass_matrix(q), lumped.mass_matrix(q)) for q in ref.q[::10])
    tau_l = np.array([lumped.inverse(*s) for s in zip(ref.q[::5], ref.dq[::5], ref.ddq[::5])])
    tau_r = np.array([real.inverse(*s) for s in zip(ref.q[::5], ref.dq[::5], ref.ddq[::5])])
    worst_tau = float(np.max(np.abs(tau_r - tau_l)) / np.max(np.abs(tau_l)))
    # README: 8.8 % and 6.7 % (measured 0.0884, 0.0667); bounds +-3 % of those
    assert 0.0858 < worst_m < 0.0911
    assert 0.0647 < worst_tau < 0.0687


def test_oracle_agrees_on_random_states(params) -> None:  # noqa: ANN001
    for cfg in (ModelConfig(), LUMPED_CFG, ModelConfig(ee_inertia=1e-2)):
        oracle = ConstraintStepper(params, cfg)
        primary = ClosedChainDynamics(params, cfg)
        for th, dth, tau in _states(primary.kin, 25, 3):
            assert _rel(oracle.forward(th, dth, tau), primary.forward(th, dth, tau)) < 1e-8


def test_forward_inverts_inverse(real: ClosedChainDynamics) -> None:
    for th, dth, ddth in _states(real.kin, 20, 4):
        back = real.forward(th, dth, real.inverse(th, dth, ddth))
        assert np.max(np.abs(back - ddth)) <= 1e-9 * max(1.0, np.max(np.abs(ddth)))


def test_mass_matrix_spd_along_pick_path(real: ClosedChainDynamics) -> None:
    ref = pick_reference(real.kin)
    for q in ref.q[::5]:
        m = real.mass_matrix(q)
        assert np.max(np.abs(m - m.T)) < 1e-14
        assert np.min(np.linalg.eigvalsh(m)) > 0.0


def test_energy_rate_is_the_power(real: ClosedChainDynamics) -> None:
    """d/dt (T + V) = thdot . tau along the exact motion (central differences)."""
    h = 1e-5
    for th, dth, tau in _states(real.kin, 5, 5):
        ddth = real.forward(th, dth, tau)

        def total(t: float) -> float:
            return real.energy(th + t * dth + 0.5 * t * t * ddth, dth + t * ddth).total
        rate = (total(h) - total(-h)) / (2 * h)
        assert rate == pytest.approx(float(dth @ tau), rel=1e-5, abs=1e-6)


def test_bad_input_is_refused(params, real) -> None:  # noqa: ANN001
    with pytest.raises(ValueError, match="'model.bar_inertia' = 'solid' is not one of"):
        ModelConfig(bar_inertia="solid")
    with pytest.raises(ValueError, match=r"'model.ee_inertia' = -1.0 is below its minimum"):
        ModelConfig(ee_inertia=-1.0)
    with pytest.raises(ValueError, match=r"'model.ee_inertia' must be finite, got nan"):
        ModelConfig(ee_inertia=float("nan"))
    with pytest.raises(TypeError, match="config must be a ModelConfig, got dict"):
        ClosedChainDynamics(params, {})  # type: ignore[arg-type]
    with pytest.raises(ForwardKinematicsError, match="upper assembly mode"):
        real.mass_matrix(np.array([0.5, 0.5, -1.5, -1.5]))


def test_singular_configuration_is_refused(real: ClosedChainDynamics) -> None:
    z = -np.sqrt((0.3 + 0.6) ** 2 - (np.hypot(0.286, 0.132) - 0.1) ** 2)
    theta = real.kin.inverse(np.array([0.0, 0.0, z + 1e-8, 0.0]))
    with pytest.raises(SingularConfigurationError, match="too near a singularity"):
        real.forward(theta, np.zeros(4), np.zeros(4))


def test_stepper_guard_refuses_a_singular_tree_state(params) -> None:  # noqa: ANN001
    """The per-step guard (ConstraintStepper.check, run after every plant step) on a tree
    state 1e-8 m from full stretch, built through a primary whose own guard is relaxed.
    The serial measure in the message is compared with min|B_ii| / (b l) from
    Kinematics.matrix_b, an independent construction."""
    from scara_sim.kinematics import Kinematics
    z = -np.sqrt((0.3 + 0.6) ** 2 - (np.hypot(0.286, 0.132) - 0.1) ** 2)
    pose = np.array([0.0, 0.0, z + 1e-8, 0.0])
    kin = Kinematics(params)
    theta = kin.inverse(pose)
    serial = float(np.min(np.abs(np.diag(kin.matrix_b(pose, theta))))) / (params.b * params.l)
    assert 1e-12 < serial < 1e-3
    stepper = ConstraintStepper(params)
    relaxed = ClosedChainDynamics(params, max_cond=1e12)
    q = stepper.from_primary(relaxed.tree_state(theta).q)
    with pytest.raises(SingularConfigurationError,
                       match=rf"too near a singularity \(serial measure {serial:.3g}, "
                             r"parallel measure [0-9.e-]+, limit 0.001\)"):
        stepper.check(q)
    regular = kin.inverse(np.array([0.0, 0.0, -0.55, 0.0]))
    stepper.check(stepper.from_primary(relaxed.tree_state(regular).q))  # passes


def test_projection_matches_finite_differences(real: ClosedChainDynamics) -> None:
    """S = dq_tree/dtheta and a0 = d/dt (S thdot) at ddtheta = 0, by central differences."""
    h = 1e-6
    for th, dth, _ in _states(real.kin, 5, 6):
        ts = real.tree_state(th, dth)
        fd_s = np.column_stack([(real.tree_state(th + h * e).q - real.tree_state(th - h * e).q)
                                / (2 * h) for e in np.eye(4)])
        assert np.allclose(ts.s, fd_s, rtol=1e-6, atol=1e-7)
        fd_a0 = (real.tree_state(th + h * dth, dth).v - real.tree_state(th - h * dth, dth).v) / (
            2 * h)
        assert np.allclose(ts.a0, fd_a0, rtol=1e-5, atol=1e-6 * np.max(np.abs(ts.a0)))
