"""Tracking-error indices (paper Section 4) and the run folder: summary.json + errors.csv.

Shared by the batch engine and the ROS coordinator: both compute errors with
`iteration_errors` and write with `write_summary` and `write_errors`. Errors e = q_d - q,
de = dq_d - dq; reports in degrees. Three readings of the position error, named apart:
  measured    e_*_deg       the published samples 0..N-1 (what the encoder and the law see)
  sampled     e_true_*_deg  the plant's true state at the samples (= measured without the
                            sensor model)
  continuous  e_cont_*_deg  the true motion against the B-spline path at `dense_points`
                            points per interval (samples included): what the tool does
                            between samples
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping, NamedTuple, Sequence

import numpy as np
from numpy.typing import NDArray

from scara_common.files import atomic_write_text

Array = NDArray[np.float64]
SUMMARY_FILE = "summary.json"
ERRORS_FILE = "errors.csv"
SCHEMA_VERSION = 1


class MetricsError(ValueError):
    """Malformed error samples or run-folder contents."""


@dataclass(frozen=True)
class IterationErrors:
    """Error indices of one iteration, joint order 1-4, in degrees (and deg/s)."""

    iteration: int  # from 1
    e_max_deg: tuple[float, ...]  # max |e|
    e_ave_deg: tuple[float, ...]  # mean |e|
    e_rms_deg: tuple[float, ...]  # sqrt(mean e^2)
    ev_max_deg_s: tuple[float, ...]  # max |de|
    # the true motion (None where the run had no true state, e.g. an old summary)
    e_true_max_deg: tuple[float, ...] | None = None  # max |e| of the true state at samples
    e_true_rms_deg: tuple[float, ...] | None = None
    e_cont_max_deg: tuple[float, ...] | None = None  # max |e| over dense time
    e_cont_rms_deg: tuple[float, ...] | None = None  # rms over dense time
    dense_points: int = 0  # points per interval of the continuous error (0: none)

    def as_dict(self) -> dict[str, Any]:
        d: dict[str, Any] = {"iteration": self.iteration}
        for k in _INDEX_KEYS:
            v = getattr(self, k)
            if v is not None:
                d[k] = list(v)
        if self.dense_points:
            d["dense_points"] = self.dense_points
        return d

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> "IterationErrors":
        try:
            got = {k: tuple(float(v) for v in d[k]) for k in _INDEX_KEYS[:4]}
            got.update({k: tuple(float(v) for v in d[k]) for k in _INDEX_KEYS[4:] if k in d})
            return cls(int(d["iteration"]), dense_points=int(d.get("dense_points", 0)), **got)
        except (KeyError, TypeError, ValueError) as exc:
            raise MetricsError(f"malformed iteration entry: {exc}") from exc

    @property
    def true_motion(self) -> bool:
        """True when the sampled and continuous readings are there."""
        return self.e_cont_max_deg is not None


_INDEX_KEYS = ("e_max_deg", "e_ave_deg", "e_rms_deg", "ev_max_deg_s", "e_true_max_deg",
               "e_true_rms_deg", "e_cont_max_deg", "e_cont_rms_deg")


def _check_joint_errors(iteration: int, a: Array, what: str) -> Array:
    a = np.asarray(a, dtype=float)
    if a.ndim != 2 or a.shape[1] != 4 or a.shape[0] == 0:
        raise MetricsError(f"{what} must have shape (N, 4), got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise MetricsError(f"iteration {iteration}: {what} are not finite")
    return a


def iteration_errors(iteration: int, e: Array, de: Array, e_true: Array | None = None,
                     e_cont: Array | None = None, dense_points: int = 0) -> IterationErrors:
    """Indices from the measured joint errors e (N, 4) [rad] and de (N, 4) [rad/s]; with
    the true state's errors at the samples `e_true` (N, 4) and over dense time `e_cont`
    ((N - 1) dense_points + 1, 4) also the sampled and continuous readings."""
    e, de = np.asarray(e, dtype=float), np.asarray(de, dtype=float)
    if e.ndim != 2 or e.shape[1] != 4 or de.shape != e.shape or e.shape[0] == 0:
        raise MetricsError(f"errors must have equal shapes (N, 4), got {e.shape}, {de.shape}")
    if not (np.all(np.isfinite(e)) and np.all(np.isfinite(de))):
        raise MetricsError(f"iteration {iteration}: errors are not finite")
    if iteration < 1:
        raise MetricsError(f"iteration index starts at 1, got {iteration}")
    ed, ded = np.degrees(np.abs(e)), np.degrees(np.abs(de))
    extra: dict[str, Any] = {}
    if (e_true is None) != (e_cont is None):
        raise MetricsError("e_true and e_cont come together")
    if e_true is not None and e_cont is not None:
        et = np.degrees(np.abs(_check_joint_errors(iteration, e_true, "true errors")))
        ec = np.degrees(np.abs(_check_joint_errors(iteration, e_cont, "continuous errors")))
        if et.shape != e.shape or ec.shape[0] != (e.shape[0] - 1) * dense_points + 1:
            raise MetricsError(
                f"true errors {et.shape} and continuous errors {ec.shape} do not fit "
                f"{e.shape[0]} samples with {dense_points} points per interval")
        extra = {"e_true_max_deg": _t(et.max(0)), "e_true_rms_deg": _rms(et),
                 "e_cont_max_deg": _t(ec.max(0)), "e_cont_rms_deg": _rms(ec),
                 "dense_points": int(dense_points)}
    return IterationErrors(iteration, _t(ed.max(0)), _t(ed.mean(0)), _rms(ed), _t(ded.max(0)),
                           **extra)


def dense_positions(x: Array, x_dense: Array) -> Array:
    """The true joint positions on the dense grid ((N - 1) m + 1, 4) from the states at the
    samples x (N, 8) and between them x_dense (N - 1, m - 1, 8) (t_n + j dt / m)."""
    x, x_dense = np.asarray(x, dtype=float), np.asarray(x_dense, dtype=float)
    n = x.shape[0]
    if x.ndim != 2 or x.shape[1] < 4 or x_dense.ndim != 3 or x_dense.shape[0] != n - 1:
        raise MetricsError(f"states {x.shape} and dense states {x_dense.shape} do not fit")
    m = x_dense.shape[1] + 1
    q = np.empty((n - 1, m, 4))
    q[:, 0] = x[:-1, :4]
    q[:, 1:] = x_dense[:, :, :4]
    return np.concatenate([q.reshape(-1, 4), x[-1:, :4]])


def true_errors(q_d: Array, dense_q_d: Array, x: Array, x_dense: Array
                ) -> tuple[Array, Array]:
    """(e_true (N, 4), e_cont ((N - 1) m + 1, 4)): the path q_d at the samples and dense_q_d
    on the dense grid minus the true states x (N, 8) and x_dense (N - 1, m - 1, 8)."""
    return np.asarray(q_d) - np.asarray(x)[:, :4], dense_q_d - dense_positions(x, x_dense)


def interval_worst(e_cont: Array, points: int) -> Array:
    """max |e| over [t_n, t_n+1] for every sample n (the last: |e| at t_N-1), (N, 4)."""
    a = np.abs(np.asarray(e_cont, dtype=float))
    body = a[:-1].reshape(-1, points, 4).max(axis=1)
    body = np.maximum(body, a[points::points])  # the interval's end sample too
    return np.concatenate([body, a[-1:]])


def tracking_errors(q_d: Array, dq_d: Array, q: Array, dq: Array) -> tuple[Array, Array]:
    """(e, de) = (q_d - q, dq_d - dq) on the measured samples."""
    return np.asarray(q_d) - np.asarray(q), np.asarray(dq_d) - np.asarray(dq)


def reduction(before: Sequence[float], after: Sequence[float]) -> list[float]:
    """Relative reduction per joint, 1 - after / before (0.565 is 56.5 %)."""
    return [1.0 - a / b if b > 0 else math.nan for a, b in zip(after, before)]


def write_summary(out_dir: str | Path, controller: str, engine: str, dt: float, samples: int,
                  scenario: Mapping[str, Any], iterations: Sequence[IterationErrors],
                  extra: Mapping[str, Any] | None = None) -> Path:
    """Write `out_dir/summary.json` (schema in the controller issue); returns its path."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    idx = [it.iteration for it in iterations]
    if idx != list(range(1, len(idx) + 1)):
        raise MetricsError(f"iterations must be numbered 1..n in order, got {idx}")
    doc: dict[str, Any] = {
        "schema": SCHEMA_VERSION, "controller": controller, "engine": engine,
        "dt": float(dt), "samples": int(samples), "scenario": dict(scenario),
        "iterations": [it.as_dict() for it in iterations],
    }
    if extra:
        doc.update(extra)
    return atomic_write_text(out / SUMMARY_FILE, json.dumps(doc, indent=2, allow_nan=True)
                             + "\n")


def read_summary(path: str | Path) -> dict[str, Any]:
    """summary.json as a dict, with 'iterations' parsed to IterationErrors."""
    p = Path(path)
    if p.is_dir():
        p = p / SUMMARY_FILE
    try:
        doc = json.loads(p.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise MetricsError(f"cannot read {p}: {exc}") from exc
    doc["iterations"] = [IterationErrors.from_dict(d) for d in doc.get("iterations", [])]
    return doc


ERROR_COLUMNS = (["iteration", "n", "t"] + [f"e{j}" for j in range(1, 5)]
                 + [f"de{j}" for j in range(1, 5)])
# with the true motion: et = the true state's error at the sample, ec = the worst |e| of the
# true continuous motion over [t_n, t_n+1] (the last row: at t_N-1)
TRUE_COLUMNS = [f"et{j}" for j in range(1, 5)] + [f"ec{j}" for j in range(1, 5)]


class ErrorTrace(NamedTuple):
    """One iteration of errors.csv: t (N,), e, de (N, 4) and, where recorded, e_true and
    e_worst (N, 4)  [s, rad, rad/s]."""

    t: Array
    e: Array
    de: Array
    e_true: Array | None = None
    e_worst: Array | None = None


def write_errors(out_dir: str | Path, t: Array, runs: Sequence[tuple[Any, ...]]) -> Path:
    """Per-sample errors [rad, rad/s] of some iterations (first and last) to errors.csv:
    runs of (iteration, e, de) or (iteration, e, de, e_true, e_worst) (`interval_worst`)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    t = np.asarray(t, dtype=float)
    true = bool(runs) and all(len(r) == 5 for r in runs)
    lines = [",".join(ERROR_COLUMNS + (TRUE_COLUMNS if true else []))]
    for run in runs:
        it, arrays = run[0], run[1:5 if true else 3]
        if any(np.shape(a) != (t.size, 4) for a in arrays):
            raise MetricsError(f"iteration {it}: errors must have shape ({t.size}, 4)")
        # repr: the shortest text that reads back as the same float (csv.writer's output
        # byte for byte in 2/3 of its time; this file is rewritten after every iteration)
        rows = zip(*(np.asarray(a, dtype=float).tolist() for a in arrays))
        for n, tn, cols in zip(range(t.size), t.tolist(), rows):
            lines.append(f"{it},{n},{tn!r}," + ",".join(map(repr, [v for c in cols
                                                                  for v in c])))
    return atomic_write_text(out / ERRORS_FILE, "\r\n".join(lines) + "\r\n")


def error_rows(iteration: int, e: Array, de: Array, e_true: Array | None = None,
               e_cont: Array | None = None, dense_points: int = 0) -> tuple[Any, ...]:
    """One run's entry for `write_errors`, with the true columns where there are any."""
    if e_true is None or e_cont is None:
        return (iteration, e, de)
    return (iteration, e, de, e_true, interval_worst(e_cont, dense_points))


def read_errors(path: str | Path) -> dict[int, ErrorTrace]:
    """errors.csv -> {iteration: ErrorTrace}."""
    p = Path(path)
    if p.is_dir():
        p = p / ERRORS_FILE
    try:
        data = np.loadtxt(p, delimiter=",", skiprows=1, ndmin=2)
    except (OSError, ValueError) as exc:
        raise MetricsError(f"cannot read {p}: {exc}") from exc
    true = data.shape[1] == len(ERROR_COLUMNS) + len(TRUE_COLUMNS)
    out: dict[int, ErrorTrace] = {}
    for it in np.unique(data[:, 0]).astype(int):
        rows = data[data[:, 0] == it]
        extra = (rows[:, 11:15], rows[:, 15:19]) if true else ()
        out[int(it)] = ErrorTrace(rows[:, 2], rows[:, 3:7], rows[:, 7:11], *extra)
    return out


def _t(a: Array) -> tuple[float, ...]:
    return tuple(float(v) for v in a)


def _rms(a: Array) -> tuple[float, ...]:
    return _t(np.sqrt(np.mean(a ** 2, axis=0)))
