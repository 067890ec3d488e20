"""One sweep point = one batch-engine run (scara_control.engine.build_setup + run).

`run_point` runs on a Dask worker (or in-process). It reads no file: the point carries its
resolved ExperimentConfig, so its result is a pure function of the point's hash, whichever
worker runs it. A run the engine refuses or that diverges is a result too (status
"failed", with the reason); anything else raised (a bug, a lost worker) is "error" and is
run again on resume.
"""

from __future__ import annotations

import json
import os
import socket
import time
from dataclasses import dataclass, field
from typing import Any

from scara_common.config import to_dict
from scara_control import engine
from scara_control.config import ExperimentConfig
from scara_control.metrics import IterationErrors
from scara_study.sweep.spec import Point, resolved_params
from scara_sim.kinematics import Kinematics
from scara_traj.path import dense_reference, make_reference

OK, FAILED, ERROR = "ok", "failed", "error"
BLAS_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")
REFERENCE_CACHE = 32  # references kept per process
# path + robot parameters (+ dense points) -> (JointReference, dense q_d), read-only
_REFERENCES: dict[str, tuple[Any, Any]] = {}


def references_of(config: ExperimentConfig) -> tuple[Any, Any]:
    """The point's joint reference and its path on the dense grid, built once per process
    for each path, robot and dense grid: pure functions of them (read-only arrays), and a
    mismatch sweep shares one path."""
    m = config.scenario.dense_points
    key = json.dumps([to_dict(config.path), to_dict(config.robot), m], sort_keys=True)
    refs = _REFERENCES.get(key)
    if refs is None:
        kin = Kinematics(config.robot)
        refs = (make_reference(config.path, kin), dense_reference(config.path, kin, m))
        if len(_REFERENCES) >= REFERENCE_CACHE:
            _REFERENCES.pop(next(iter(_REFERENCES)))
        _REFERENCES[key] = refs
    return refs



@dataclass
class PointResult:
    """What a worker sends back: errors per iteration, status and the summary's fields."""

    point: Point
    status: str  # OK, FAILED or ERROR
    reason: str
    iterations: list[IterationErrors] = field(default_factory=list)
    dt: float = 0.0
    samples: int = 0
    extra: dict[str, Any] = field(default_factory=dict)  # stability, timing, worker
    seconds: float = 0.0

    @property
    def finished(self) -> bool:
        """A pure function of the point (not to be run again on resume)."""
        return self.status in (OK, FAILED)


def run_point(point: Point) -> PointResult:
    """Build and run the point's experiment; never raises for a failing run."""
    t0 = time.perf_counter()
    done: list[IterationErrors] = []
    status, reason, extra = OK, "", {}
    dt, samples = point.config.path.dt, 0
    try:
        ref, dense_q_d = references_of(point.config)
        setup = engine.build_setup(point.config, ref, dense_q_d=dense_q_d)
        dt, samples = setup.reference.dt, setup.reference.n_samples
        result = engine.run(setup, progress=done.append)
        extra["stability"] = result.stability.as_dict() if result.stability else None
        extra["seconds_per_iteration"] = result.seconds_per_iteration
        extra["learning_events"] = list(getattr(setup.controller, "events", []))
    except (ValueError, ArithmeticError) as exc:  # every refusal of the engine is a ValueError
        status, reason = FAILED, f"{type(exc).__name__}: {exc}"
    except Exception as exc:  # noqa: BLE001 - recorded, the sweep goes on
        status, reason = ERROR, f"{type(exc).__name__}: {exc}"
    seconds = time.perf_counter() - t0
    extra["worker"] = {"host": socket.gethostname(), "pid": os.getpid(),
                       **{v: os.environ.get(v) for v in BLAS_VARS}}
    return PointResult(point, status, reason, done, dt, samples, extra, seconds)


def summary_fields(res: PointResult) -> dict[str, Any]:
    """The sweep fields of a point's summary.json (beside the engine's scenario block)."""
    p = res.point
    return {"complete": res.status == OK, "status": res.status, "reason": res.reason,
            "iterations_planned": p.config.iterations, "point": p.key, "law": p.law,
            "draw": p.draw, "values": dict(p.values), "overrides": dict(p.overrides),
            "resolved": resolved_params(p.config), "seconds": res.seconds, **res.extra}
