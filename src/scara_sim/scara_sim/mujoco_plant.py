"""MuJoCo as a second physics engine of the plant (`plant.engine: mujoco`).

`mjcf(robot, model, mujoco)` generates the MJCF of the same tree as dynamics.build_tree
from RobotParams and ModelConfig (never written by hand): per limb a hinge `theta_i` at A_i
(frame [u_i, w_i, -k], axis y) with the proximal rod, at B_i two hinges `elbow_i_1/2`
(y, then the moved z: Pinocchio's universal joint) with the equivalent bar; the lower
platform on three slides, the upper platform a z slide on it at `platform_gap`. MuJoCo's soft
equalities close the loops: one `connect` per limb (site bar_end_i to site attach_i). The
screw (`mujoco.screw`): 'armature' (default) folds the end-effector's inertia about z into
an armature I / (h/2pi)^2 on the upper slide (phi = -z_upper / (h/2pi), exact: the
end-effector is massless and only turns about z), 16 DoF, 12 constraint rows; 'equality'
adds the end-effector hinge and the joint equality z_upper = -(h/2pi) phi (polycoef),
17 DoF, 13 rows, whose softness shows under step-to-step torque jumps (README).

`MujocoPlant(config, robot)` has Plant's interface (`new_data`, `step`, `step_dense`,
`applied_torque`, `config`, `model`); its MujocoData (the caller's, as Plant's PlantData)
holds MuJoCo's MjData, the state carried between steps. The motor torques enter as
qfrc_applied on the theta dofs, held over each sub-step h = dt / integrator.substeps
(mjOption.timestep = h). `mujoco.integrator`:
- 'RK4' (default), 'implicitfast', 'Euler': MuJoCo stepping, `mj_step` with mjINT_RK4,
  mjINT_IMPLICITFAST or mjINT_EULER, and MuJoCo's own friction: friction.viscous as joint
  `damping`, friction.coulomb as joint `frictionloss` (dry friction, one constraint row per
  theta hinge, solreffriction / solimpfriction from mujoco.friction_*) on the four actuated
  hinges; friction.smoothing_velocity is not used.
- 'project_rk4_on_mj_forward': NOT MuJoCo stepping. The project's classical RK4
  (integrator.rk4_second_order) on qacc from `mj_forward`, the project's tanh friction
  (friction.friction_torque) at every stage: the same ODE as Plant, MuJoCo's dynamics only.
Solver (all variants): Newton, mujoco.solver_iterations, mujoco.solver_tolerance, dense
Jacobian; contacts disabled (so the cone is moot); MuJoCo's refsafe floor (timeconst >= 2 h).

Size: over 350 lines as one module on purpose: the MJCF generator and MujocoPlant share the
joint names and the index maps between the two engines' coordinates.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from scara_sim.dynamics import ClosedChainDynamics, ModelConfig
from scara_sim.kinematics import UPPER, Kinematics
from scara_sim.model_api import Array, StateError, check_vector
from scara_sim.params import RobotParams
from scara_sim.friction import friction_torque, saturate
from scara_sim.integrator import rk4_second_order
from scara_sim.plant_config import PROJECT_RK4, FrictionConfig, MujocoConfig, PlantConfig
from scara_sim.stepper import ConstraintStepper

# MuJoCo refuses moving bodies with zero mass or inertia; Pinocchio's zero entries (a rod's
# spin about its own axis, the point-mass platforms' rotation, which never acts) get this
INERTIA_FLOOR = 1e-12  # [kg m^2] (and [kg] for the massless end-effector body)


def _v(x: Array | list[float]) -> str:
    return " ".join(repr(float(c)) for c in x)


def mjcf(robot: RobotParams, model: ModelConfig | None = None,
         mujoco_config: MujocoConfig | None = None, timestep: float = 1e-3,
         friction: FrictionConfig | None = None) -> str:
    """MJCF text of the robot (layout in the module docstring; names as in dynamics.py).
    With MuJoCo stepping, `friction` (default none) becomes the theta hinges' damping and
    frictionloss; with 'project_rk4_on_mj_forward' the hinges carry none (MujocoPlant adds
    the tanh friction itself)."""
    if not isinstance(robot, RobotParams):
        raise TypeError(f"robot must be a RobotParams, got {type(robot).__name__}")
    model = ModelConfig() if model is None else model
    cfg = MujocoConfig() if mujoco_config is None else mujoco_config
    fr = FrictionConfig() if friction is None else friction
    p, kin, eps = robot, Kinematics(robot), INERTIA_FLOOR
    # inertias from RobotParams, on purpose not read from dynamics.py's Pinocchio model: the
    # tests compare two independent builds of the same robot (S^T M S, trajectories)
    rod_i = p.m_b * p.b ** 2 / 12.0
    bar_m = 2.0 * p.m_l
    bar_i = bar_m * p.l ** 2 / 12.0 if model.bar_inertia == "uniform" else bar_m * (p.l / 2) ** 2
    sol = (f'solref="{cfg.timeconst!r} {cfg.dampratio!r}" '
           f'solimp="{cfg.impedance!r} {cfg.impedance_max!r} 0.001 0.5 2"')
    fi = cfg.friction_impedance
    dry = (f' damping="{fr.viscous!r}" frictionloss="{fr.coulomb!r}" '
           f'solreffriction="{cfg.friction_timeconst!r} 1.0" '
           f'solimpfriction="{fi!r} {fi!r} 0.001 0.5 2"'
           if cfg.integrator != PROJECT_RK4 else "")
    integ = "RK4" if cfg.integrator == PROJECT_RK4 else cfg.integrator  # (unused by it)
    out = ['<mujoco model="parallel_scara">',
           '  <compiler angle="radian" autolimits="true" inertiafromgeom="false"/>',
           '  <default><geom contype="0" conaffinity="0" rgba="0.6 0.6 0.7 1"/></default>',
           f'  <option timestep="{timestep!r}" integrator="{integ}" '
           f'gravity="0 0 {-p.g!r}" solver="Newton" jacobian="dense" '
           f'iterations="{cfg.solver_iterations}" tolerance="{cfg.solver_tolerance!r}">',
           '    <flag contact="disable"/>',
           '  </option>',
           '  <worldbody>']
    for i in range(4):
        n = i + 1
        out += [f'    <body name="link_{n}" pos="{_v(kin.A_pts[i])}" '
                f'xyaxes="{_v(kin.u[i])} {_v(kin.w[i])}">',
                f'      <joint name="theta_{n}" type="hinge" axis="0 1 0"{dry}/>',
                f'      <inertial pos="{p.b / 2!r} 0 0" mass="{p.m_b!r}" '
                f'diaginertia="{eps!r} {rod_i!r} {rod_i!r}"/>',
                f'      <geom type="capsule" fromto="0 0 0 {p.b!r} 0 0" size="0.012"/>',
                f'      <body name="bar_{n}" pos="{p.b!r} 0 0">',
                f'        <joint name="elbow_{n}_1" type="hinge" axis="0 1 0"/>',
                f'        <joint name="elbow_{n}_2" type="hinge" axis="0 0 1"/>',
                f'        <inertial pos="{p.l / 2!r} 0 0" mass="{bar_m!r}" '
                f'diaginertia="{eps!r} {bar_i!r} {bar_i!r}"/>',
                f'        <geom type="capsule" fromto="0 0 0 {p.l!r} 0 0" size="0.008"/>',
                f'        <site name="bar_end_{n}" pos="{p.l!r} 0 0"/>',
                '      </body>',
                '    </body>']
    # a disc's x, y inertia (never acts: the end-effector only turns about z) keeps MuJoCo's
    # triangle inequality
    ee = max(model.ee_inertia, eps)

    def sites(upper: bool) -> list[str]:
        return [f'{"  " * (4 if upper else 3)}<site name="attach_{i + 1}" '
                f'pos="{_v(p.r * kin.u[i])}"/>' for i in range(4) if UPPER[i] == upper]

    hinge = cfg.screw == "equality"
    # 'armature': phi = -z_upper / (h/2pi) exactly, so the end-effector's 1/2 I phidot^2 is
    # an armature I / (h/2pi)^2 on the upper slide (no phi coordinate, no screw equality)
    armature = 0.0 if hinge else model.ee_inertia / kin.screw ** 2
    out += ['    <body name="platform">',
            '      <joint name="platform_x" type="slide" axis="1 0 0"/>',
            '      <joint name="platform_y" type="slide" axis="0 1 0"/>',
            '      <joint name="platform_z" type="slide" axis="0 0 1"/>',
            f'      <inertial pos="0 0 0" mass="{p.m_2!r}" '
            f'diaginertia="{eps!r} {eps!r} {eps!r}"/>',
            f'      <geom type="cylinder" size="{p.r!r} 0.005"/>',
            *sites(False)]
    if hinge:
        out += ['      <body name="end_effector">',
                '        <joint name="end_effector" type="hinge" axis="0 0 1"/>',
                f'        <inertial pos="0 0 0" mass="{eps!r}" '
                f'diaginertia="{ee / 2!r} {ee / 2!r} {ee!r}"/>',
                '      </body>']
    out += [f'      <body name="upper" pos="0 0 {p.platform_gap!r}">',
            f'        <joint name="upper" type="slide" axis="0 0 1" armature="{armature!r}"/>',
            f'        <inertial pos="0 0 0" mass="{p.m_1!r}" '
            f'diaginertia="{eps!r} {eps!r} {eps!r}"/>',
            f'        <geom type="cylinder" size="{p.r!r} 0.005" rgba="0.8 0.5 0.3 1"/>',
            *sites(True),
            '      </body>',
            '    </body>',
            '  </worldbody>',
            '  <equality>']
    out += [f'    <connect name="loop_{i + 1}" site1="bar_end_{i + 1}" site2="attach_{i + 1}" '
            f'{sol}/>' for i in range(4)]
    if hinge:
        out += [f'    <joint name="screw" joint1="upper" joint2="end_effector" '
                f'polycoef="0 {-kin.screw!r} 0 0 0" {sol}/>']
    out += ['  </equality>',
            '</mujoco>']
    return "\n".join(out) + "\n"


@dataclass
class MujocoData:
    """What a MujocoPlant carries between steps (`MujocoPlant.new_data()`): MuJoCo's state
    `mj_data`, and `x`, the x last returned (a step from another x rebuilds mj_data)."""

    mj_data: mujoco.MjData
    x: list[float] | None = None

    def forget(self) -> None:
        """The next step rebuilds mj_data from its x."""
        self.x = None


class MujocoPlant:
    """Plant's interface on MuJoCo: `step(data, x, tau, dt) -> x`, `applied_torque`.

    `model` is the Pinocchio ClosedChainDynamics (mass_matrix for the stability check, the
    consistent tree state of an x); `mj_model` is MuJoCo's, and each caller's MujocoData
    holds an MjData. The MuJoCo state is kept between calls while the x passed in is the x
    last returned with that data (else rebuilt from x).
    """

    def __init__(self, config: PlantConfig | None = None, robot: RobotParams | None = None
                 ) -> None:
        self.config = PlantConfig() if config is None else config
        if not isinstance(self.config, PlantConfig):
            raise TypeError(f"config must be a PlantConfig, got {type(self.config).__name__}")
        if not isinstance(robot, RobotParams):
            raise TypeError(f"robot must be a RobotParams, got {type(robot).__name__}")
        # the Pinocchio side: its ClosedChainDynamics maps x to a consistent tree state, and
        # its per-step guard (assembly mode, singularity) is the plant's (stepper.check)
        self._guard = ConstraintStepper(robot, self.config.model)
        self.model: ClosedChainDynamics = self._guard.primary
        self.xml = mjcf(robot, self.config.model, self.config.mujoco,
                        friction=self.config.friction)
        self.mj_model = mujoco.MjModel.from_xml_string(self.xml)
        self.hinge = self.config.mujoco.screw == "equality"
        m, pm = self.mj_model, self.model.model
        # Pinocchio primary q/v index -> MuJoCo qpos/qvel index (nq = nv for both here)
        names = [f"theta_{i + 1}" for i in range(4)]
        src, dst = [], []
        for j in range(1, pm.njoints):
            name = pm.names[j]
            if name == "upper" or (name == "end_effector" and not self.hinge):
                continue  # the mimic has no coordinate in Pinocchio; phi none in MuJoCo
            mj_names = {"elbow": [f"{name}_1", f"{name}_2"],
                        "platform": ["platform_x", "platform_y", "platform_z"]
                        }.get(name.split("_")[0], [name])
            for k, mn in enumerate(mj_names):
                src.append(pm.idx_qs[j] + k)
                dst.append(int(m.jnt_qposadr[m.joint(mn).id]))
        self._src, self._dst = np.array(src), np.array(dst)
        i_theta = [int(m.jnt_dofadr[m.joint(n).id]) for n in names]
        step = i_theta[1] - i_theta[0]  # a strided slice (0, 3, 6, 9) indexes faster
        self.i_theta: slice | Array = (
            slice(i_theta[0], i_theta[0] + 4 * step, step)
            if i_theta == list(range(i_theta[0], i_theta[0] + 4 * step, step)) and step > 0
            else np.array(i_theta))
        self._q_pin = np.zeros(pm.nq)  # scratch: Pinocchio primary q for the guard
        self._i_xyz = np.array([m.jnt_qposadr[m.joint(n).id] for n in
                                ("platform_x", "platform_y", "platform_z")])
        self._i_ee = int(m.jnt_qposadr[m.joint("end_effector").id]) if self.hinge else -1
        self._i_upper = int(m.jnt_qposadr[m.joint("upper").id])
        self._screw = self.model.kin.screw
        self._i_phi = pm.idx_qs[pm.getJointId("end_effector")]

    def new_data(self) -> MujocoData:
        """A fresh MujocoData (a new MjData) for this plant."""
        return MujocoData(mujoco.MjData(self.mj_model))

    def applied_torque(self, tau: Array) -> Array:
        """The motor torque that acts (after clipping)  [N m]."""
        return saturate(check_vector(tau, "tau"), self.config.limits)

    def set_state(self, data: MujocoData, x: Array) -> None:
        """data's qpos, qvel realising x = [theta, dtheta] (Pinocchio's FK and S)."""
        ts = self.model.tree_state(x[:4], x[4:])
        d = data.mj_data
        mujoco.mj_resetData(self.mj_model, d)
        d.qpos[self._dst] = ts.q[self._src]
        d.qvel[self._dst] = ts.v[self._src]
        d.qpos[self._i_upper] = -self._screw * ts.q[self._i_phi]
        d.qvel[self._i_upper] = -self._screw * ts.v[self._i_phi]

    def step(self, data: MujocoData, x: Array, tau: Array, dt: float) -> Array:
        """x(t + dt) from x(t) under constant tau, in integrator.substeps steps."""
        return self._advance(data, x, tau, dt, None)

    def step_dense(self, data: MujocoData, x: Array, tau: Array, dt: float, m: int
                   ) -> tuple[Array, Array]:
        """(x(t + dt), X): `step`'s x_next (data left as `step` leaves it) and X, the
        (m - 1, 8) states [theta, dtheta] at t + j dt/m, j = 1..m-1. Where j dt/m is a
        sub-step boundary (m divides integrator.substeps) X holds that sub-step's state;
        otherwise a cubic Hermite on theta between the bracketing sub-step states (with
        their dtheta as slopes), dtheta from its derivative."""
        if type(m) is not int or m < 1:  # noqa: E721 (bool is no count)
            raise StateError(f"m must be an int >= 1, got {m!r}")
        subs: list[Array] = []
        x_next = self._advance(data, x, tau, dt, subs)
        n = len(subs) - 1
        out = np.empty((m - 1, 8))
        for j in range(1, m):
            s = j * n / m  # position in sub-steps
            k = min(int(s), n - 1)
            if j * n % m == 0:
                out[j - 1] = subs[j * n // m]
                continue
            a, b, h = subs[k], subs[k + 1], dt / n
            u = s - k
            h00, h10, h01, h11 = (2 * u**3 - 3 * u**2 + 1, u**3 - 2 * u**2 + u,
                                  -2 * u**3 + 3 * u**2, u**3 - u**2)
            d00, d10, d01, d11 = (6 * u**2 - 6 * u, 3 * u**2 - 4 * u + 1, -6 * u**2 + 6 * u,
                                  3 * u**2 - 2 * u)
            out[j - 1, :4] = h00 * a[:4] + h10 * h * a[4:] + h01 * b[:4] + h11 * h * b[4:]
            out[j - 1, 4:] = (d00 * a[:4] + d01 * b[:4]) / h + d10 * a[4:] + d11 * b[4:]
        return x_next, out

    def _advance(self, data: MujocoData, x: Array, tau: Array, dt: float,
                 subs: list[Array] | None) -> Array:
        """`step`; with `subs` a list, the [theta, dtheta] at every sub-step boundary
        (0..n) is appended to it."""
        x = np.asarray(x, dtype=float)
        if x.shape != (8,) or not np.isfinite(x).all():
            raise StateError(f"x must be a finite array of shape (8,), got {x!r}")
        tau = saturate(check_vector(tau, "tau"), self.config.limits)
        if not (dt > 0.0 and np.isfinite(dt)):
            raise StateError(f"dt must be positive and finite, got {dt!r}")
        if data.x is None or data.x != x.tolist():
            self.set_state(data, x)
        m, d, it = self.mj_model, data.mj_data, self.i_theta
        n = self.config.integrator.substeps
        h = dt / n
        m.opt.timestep = h  # MuJoCo's solref floor (2 timesteps) follows it

        def record() -> None:
            if subs is not None:
                subs.append(np.concatenate([d.qpos[it], d.qvel[it]]))
        record()
        if self.config.mujoco.integrator == PROJECT_RK4:
            # classical RK4 on MuJoCo's (qpos, qvel): every joint is a hinge or a slide, so
            # qpos integrates like a vector; tanh friction at every stage, as Plant
            q, v = d.qpos.copy(), d.qvel.copy()
            for _ in range(n):  # one sub-step per call: the same operations as n at once
                q, v = rk4_second_order(lambda vv, qq: self._acc(d, qq, vv, tau), q, v, h, 1)
                d.qpos[:], d.qvel[:] = q, v
                record()
        else:  # MuJoCo stepping: its integrator, its damping and frictionloss
            d.qfrc_applied[it] = tau
            for _ in range(n):
                mujoco.mj_step(m, d)
                record()
        qp = self._q_pin
        qp[self._src] = d.qpos[self._dst]  # (the guard reads theta and the elbow angles)
        self._guard.check(self._guard.from_primary(qp))
        out = np.concatenate([d.qpos[it], d.qvel[it]])
        data.x = out.tolist()
        return out

    def pose(self, data: MujocoData) -> Array:
        """(x, y, z, phi) of data's MuJoCo state (phi from the slide with 'armature')."""
        q, pose = data.mj_data.qpos, np.zeros(4)
        pose[:3] = q[self._i_xyz]
        pose[3] = q[self._i_ee] if self.hinge else -q[self._i_upper] / self._screw
        return pose

    def _acc(self, d: mujoco.MjData, q: Array, v: Array, tau: Array) -> Array:
        """qacc from mj_forward at (q, v) in d, friction at this v (a new array)."""
        it = self.i_theta
        d.qpos[:] = q
        d.qvel[:] = v
        d.qfrc_applied[it] = tau - friction_torque(v[it], self.config.friction)
        mujoco.mj_forward(self.mj_model, d)
        return d.qacc.copy()


def feedforward_torques(model: ClosedChainDynamics, config: PlantConfig, q: Array, dq: Array,
                        ddq: Array) -> Array:
    """Inverse dynamics plus the plant's friction along a sampled path, samples 0..N-2
    (held over each interval): the open-loop torques of the engine comparison  [N m]."""
    return np.array([model.inverse(*s) + friction_torque(s[1], config.friction)
                     for s in zip(q[:-1], dq[:-1], ddq[:-1])])


def replay(plant: object, x0: Array, torques: Array, dt: float) -> Array:
    """States x_0..x_N of `plant` (Plant or MujocoPlant) under the torques, open loop, on
    a fresh data of its own."""
    xs, data = [np.asarray(x0, dtype=float)], plant.new_data()  # type: ignore[attr-defined]
    for tau in torques:
        xs.append(plant.step(data, xs[-1], tau, dt))  # type: ignore[attr-defined]
    return np.array(xs)


def main(argv: list[str] | None = None) -> int:
    """`python -m scara_sim.mujoco_plant [--out FILE]`: the MJCF of params/robot.yaml and
    params/plant.yaml (e.g. for `python -m mujoco.viewer --mjcf FILE`)."""
    import argparse

    from scara_sim.params import load_robot_params
    from scara_sim.plant_config import load_plant_config

    ap = argparse.ArgumentParser(prog="python -m scara_sim.mujoco_plant",
                                 description=main.__doc__)
    ap.add_argument("--out", help="file to write (default: print)")
    args = ap.parse_args(argv)
    cfg = load_plant_config()
    text = mjcf(load_robot_params(), cfg.model, cfg.mujoco, friction=cfg.friction)
    if args.out:
        with open(args.out, "w", encoding="utf-8") as f:
            f.write(text)
    else:
        print(text, end="")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
