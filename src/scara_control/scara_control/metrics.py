"""Tracking-error indices (paper Section 4) and the run folder: summary.json + errors.csv.

Shared by the batch engine and the ROS coordinator: both compute errors from the measured
(published) samples 0..N-1 with `iteration_errors` and write with `write_summary` and
`write_errors`. Errors e = q_d - q, de = dq_d - dq; reports in degrees.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping, Sequence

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

    def as_dict(self) -> dict[str, Any]:
        return {"iteration": self.iteration, "e_max_deg": list(self.e_max_deg),
                "e_ave_deg": list(self.e_ave_deg), "e_rms_deg": list(self.e_rms_deg),
                "ev_max_deg_s": list(self.ev_max_deg_s)}

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> "IterationErrors":
        try:
            return cls(int(d["iteration"]), *(tuple(float(v) for v in d[k]) for k in (
                "e_max_deg", "e_ave_deg", "e_rms_deg", "ev_max_deg_s")))
        except (KeyError, TypeError, ValueError) as exc:
            raise MetricsError(f"malformed iteration entry: {exc}") from exc


def iteration_errors(iteration: int, e: Array, de: Array) -> IterationErrors:
    """Indices from joint errors e (N, 4) [rad] and de (N, 4) [rad/s]."""
    e, de = np.asarray(e, dtype=float), np.asarray(de, dtype=float)
    if e.ndim != 2 or e.shape[1] != 4 or de.shape != e.shape or e.shape[0] == 0:
        raise MetricsError(f"errors must have equal shapes (N, 4), got {e.shape}, {de.shape}")
    if not (np.all(np.isfinite(e)) and np.all(np.isfinite(de))):
        raise MetricsError(f"iteration {iteration}: errors are not finite")
    if iteration < 1:
        raise MetricsError(f"iteration index starts at 1, got {iteration}")
    ed, ded = np.degrees(np.abs(e)), np.degrees(np.abs(de))
    return IterationErrors(iteration, _t(ed.max(0)), _t(ed.mean(0)),
                           _t(np.sqrt(np.mean(ed ** 2, axis=0))), _t(ded.max(0)))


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


def write_errors(out_dir: str | Path, t: Array,
                 runs: Sequence[tuple[int, Array, Array]]) -> Path:
    """Per-sample errors [rad, rad/s] of some iterations (first and last) to errors.csv."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    t = np.asarray(t, dtype=float)
    lines = [",".join(ERROR_COLUMNS)]
    for it, e, de in runs:
        if e.shape != (t.size, 4) or de.shape != (t.size, 4):
            raise MetricsError(f"iteration {it}: errors must have shape ({t.size}, 4)")
        # repr: the shortest text that reads back as the same float (csv.writer's output
        # byte for byte in 2/3 of its time; this file is rewritten after every iteration)
        for n, tn, en, den in zip(range(t.size), t.tolist(), e.tolist(), de.tolist()):
            lines.append(f"{it},{n},{tn!r}," + ",".join(map(repr, en + den)))
    return atomic_write_text(out / ERRORS_FILE, "\r\n".join(lines) + "\r\n")


def read_errors(path: str | Path) -> dict[int, tuple[Array, Array, Array]]:
    """errors.csv -> {iteration: (t (N,), e (N, 4), de (N, 4))}."""
    p = Path(path)
    if p.is_dir():
        p = p / ERRORS_FILE
    try:
        data = np.loadtxt(p, delimiter=",", skiprows=1, ndmin=2)
    except (OSError, ValueError) as exc:
        raise MetricsError(f"cannot read {p}: {exc}") from exc
    out: dict[int, tuple[Array, Array, Array]] = {}
    for it in np.unique(data[:, 0]).astype(int):
        rows = data[data[:, 0] == it]
        out[int(it)] = (rows[:, 2], rows[:, 3:7], rows[:, 7:11])
    return out


def _t(a: Array) -> tuple[float, ...]:
    return tuple(float(v) for v in a)
