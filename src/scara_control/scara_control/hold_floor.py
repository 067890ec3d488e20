"""The continuous error a 1 ms zero-order hold cannot avoid, and dense re-integration.

`dense_path` takes the B-spline path at `points` times inside each hold interval
(t_n + j dt / points, j = 1..points; j = points is the sample n + 1), `dense_run` runs a
closed loop on a plant recording the joint positions at those times, and `hold_floor`
finds the best held torques with a PERFECT model: Gauss-Newton on the plant itself,
each interval linearised by central differences of its own step, minimising the sum of
squared position errors at the dense times (the lifted least squares of lifted.py, on the
true plant). The PD loop only parametrises the inputs (any held sequence is reachable).

    python -m scara_study.zoh_floor [--points 8] [--substeps 8] [--json]

prints the floor of the default path (worst and rms per joint, deg).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]


def dense_path(path_config: Any, kinematics: Any, intervals: int, points: int) -> Array:
    """q_d (intervals, points, 4) at t_n + j dt / points, j = 1..points, of the first
    `intervals` intervals: scara_traj.path.dense_reference (the B-spline path itself)."""
    from scara_traj.path import dense_reference

    q = dense_reference(path_config, kinematics, points)[1:intervals * points + 1]
    if q.shape[0] != intervals * points:
        raise ValueError(f"the path has fewer than {intervals} intervals")
    return q.reshape(intervals, points, 4)


def point_plant(plant: Any, points: int, per_ms: int | None = None) -> Any:
    """A copy of `plant` whose step over dt / points takes per_ms / points sub-steps of its
    scheme (rk4: fixed; adaptive: at most that long, error-controlled inside; per_ms: the
    plant's own integrator.substeps by default)."""
    from scara_sim.plant import Plant

    cfg = plant.config
    total = cfg.integrator.substeps if per_ms is None else per_ms
    sub = max(1, math.ceil(total / points))
    return Plant(plant.model, dataclasses.replace(
        cfg, integrator=dataclasses.replace(cfg.integrator, substeps=sub)))


def interval(plant: Any, x: Array, tau: Array, dt: float, points: int) -> tuple[Array, Array]:
    """(positions (points, 4) at t + j dt / points, state at t + dt) from x under tau."""
    h = dt / points
    data = plant.new_data()  # the interval starts from x, not from a kept tree state
    q = np.empty((points, 4))
    for j in range(points):
        x = plant.step(data, x, tau, h)
        q[j] = x[:4]
    return q, x


@dataclass(frozen=True)
class DenseRun:
    x: Array  # states at the samples (N, 8)
    tau: Array  # held torques (N-1, 4)
    q: Array  # positions at the dense times (N-1, points, 4)


def dense_run(plant: Any, x0: Array, torque: Callable[[int, Array], Array], intervals: int,
              dt: float, points: int) -> DenseRun:
    """A closed loop tau_n = torque(n, x_n), recording the positions at the dense times."""
    xs, taus = np.empty((intervals + 1, 8)), np.empty((intervals, 4))
    q = np.empty((intervals, points, 4))
    x = np.asarray(x0, dtype=float)
    xs[0] = x
    for n in range(intervals):
        taus[n] = torque(n, x)
        q[n], x = interval(plant, x, taus[n], dt, points)
        xs[n + 1] = x
    return DenseRun(xs, taus, q)


def replay_dense(plant: Any, x: Array, tau: Array, dt: float, points: int) -> Array:
    """Positions (N-1, points, 4) between the recorded samples x (N, 8) of a run under the
    torques tau (N-1, 4) that acted, each interval re-integrated from its own sample."""
    return np.array([interval(plant, x[n], tau[n], dt, points)[0]
                     for n in range(tau.shape[0])])


def interval_jacobian(plant: Any, x: Array, tau: Array, dt: float, points: int,
                      eps_x: float = 1e-6, eps_tau: float = 1e-4) -> tuple[Array, Array]:
    """Central differences of `interval`: d[q(points x 4), x_end(8)]/d(x, tau), as
    (4 points + 8, 8) and (4 points + 8, 4)."""
    def f(xx: Array, tt: Array) -> Array:
        q, xe = interval(plant, xx, tt, dt, points)
        return np.concatenate([q.ravel(), xe])
    jx = np.column_stack([(f(x + eps_x * e, tau) - f(x - eps_x * e, tau)) / (2 * eps_x)
                          for e in np.eye(8)])
    jt = np.column_stack([(f(x, tau + eps_tau * e) - f(x, tau - eps_tau * e)) / (2 * eps_tau)
                          for e in np.eye(4)])
    return jx, jt


@dataclass(frozen=True)
class HoldFloor:
    """The best held input's continuous error (rad) and how it was found."""

    error: Array  # q_d - q at the dense times (N-1, points, 4)
    u: Array  # added held torques over the PD loop (N-1, 4)
    tau: Array  # the held torques (N-1, 4)
    costs: list[float]  # mean squared dense error per Gauss-Newton iterate [rad^2]
    gradient: float  # ||J^T r|| / (||J|| ||r||) at the end (0 at a stationary point)

    @property
    def worst(self) -> Array:
        return np.max(np.abs(self.error), axis=(0, 1))

    @property
    def rms(self) -> Array:
        return np.sqrt(np.mean(self.error ** 2, axis=(0, 1)))

    @property
    def sampled_worst(self) -> Array:
        return np.max(np.abs(self.error[:, -1]), axis=0)

    def as_dict(self) -> dict[str, Any]:
        deg = np.degrees
        return {"worst_deg": deg(self.worst).tolist(), "rms_deg": deg(self.rms).tolist(),
                "sampled_worst_deg": deg(self.sampled_worst).tolist(),
                "costs": self.costs, "gradient": self.gradient}


def hold_floor(plant: Any, reference: Any, kinematics: Any, kp: Any, kd: Any,
               base: Array | None = None, points: int = 8, iterations: int = 8,
               tol: float = 1e-6, per_ms: int | None = None, jacobian_per_ms: int = 8
               ) -> HoldFloor:
    """Gauss-Newton on the plant itself for the held torques minimising the squared
    position error at `points` dense times per interval (Gauss-Newton stops when a step
    lowers the cost by less than `tol` of it). tau_n = base_n + Kp e_n + Kd de_n + u_n
    (base: e.g. the controller's feedforward; zero if None). `reference` needs .config
    (PathConfig); its first N samples are used. The residuals use per_ms RK4 sub-steps per
    interval (default: the plant's), the Jacobian jacobian_per_ms: its error only slows
    the iteration (the stationary point moves by its square; tests compare)."""
    from scara_control.stability import gain_matrix

    fine = point_plant(plant, points, per_ms)
    coarse = point_plant(plant, points, jacobian_per_ms)
    qd_s, dqd_s = np.asarray(reference.q), np.asarray(reference.dq)
    n_int = qd_s.shape[0] - 1
    dt = float(reference.dt)
    qd = dense_path(reference.config, kinematics, n_int, points)
    k = np.hstack([gain_matrix(kp, 4), gain_matrix(kd, 4)])
    xd = np.hstack([qd_s, dqd_s])
    base = np.zeros((n_int, 4)) if base is None else np.asarray(base, dtype=float)[:n_int]
    u = np.zeros((n_int, 4))
    costs: list[float] = []
    best: tuple[float, Array, DenseRun] | None = None
    grad = math.inf
    for it in range(iterations + 1):
        run = dense_run(fine, xd[0], lambda n, x: base[n] + k @ (xd[n] - x) + u[n],
                        n_int, dt, points)
        r = (qd - run.q).ravel()
        cost = float(np.mean(r ** 2))
        costs.append(cost)
        if best is not None and cost >= best[0] * (1.0 - tol):
            break  # no further progress (or a worse step: keep the best iterate)
        best = (cost, u.copy(), run)
        if it == iterations:
            break
        jac = _lifted_jacobian(coarse, run, k, dt, points)
        grad = float(np.linalg.norm(jac.T @ r) / (np.linalg.norm(jac, 2) * np.linalg.norm(r)))
        from scipy.linalg import lstsq
        du = lstsq(jac, r, lapack_driver="gelsy")[0]
        u = u + du.reshape(n_int, 4)
    cost, u_best, run = best  # type: ignore[misc]
    return HoldFloor(qd - run.q, u_best, run.tau, costs, grad)


def _lifted_jacobian(plant: Any, run: DenseRun, k: Array, dt: float, points: int) -> Array:
    """d(dense positions)/du (4 points S, 4 S) of the closed loop along `run`."""
    n_int = run.tau.shape[0]
    jac = np.zeros((n_int * points * 4, 4 * n_int))
    row = np.zeros((8, 4 * n_int))  # dx_n/du (x_0 fixed)
    p4 = 4 * points
    for n in range(n_int):
        jx, jt = interval_jacobian(plant, run.x[n], run.tau[n], dt, points)
        closed = jx - jt @ k  # tau = base + K (x_d - x) + u
        out = closed @ row
        out[:, 4 * n:4 * n + 4] += jt
        jac[p4 * n:p4 * (n + 1)] = out[:p4]
        row = out[p4:]
    return jac

