"""The nodes' reports as scara_interfaces messages, and back to the dicts summary.json keeps.

The plant's ~/run_report (RunReport) and the controller's ~/timing (TimingReport) were JSON
in std_srvs/Trigger.message. `run_report_msg` / `timing_msg` build the messages from the
nodes' dicts; `report_dict` / `timing_dict` give the same dicts back (the same keys, in the
same order, the same values: summary.json's `timing` is what it was). A key the dict may
lack is "not given" in the message: NaN wall_s, '' strings, empty lists, zero counts, a
NaN TimeStats.mean; the true states are float64[] arrays (every bit kept).
"""

from __future__ import annotations

import array
import math
from typing import Any, Mapping

import numpy as np

NAN = math.nan


def f8(a: Any) -> array.array:
    """float64[] field value of an array (its bytes: no per-element check, exact)."""
    out = array.array("d")
    out.frombytes(np.ascontiguousarray(a, dtype=float).tobytes())
    return out


def errors_msg(errs: Any, run_id: str = "", stamp: int = 0) -> Any:
    """scara_interfaces/msg/IterationErrors of metrics.IterationErrors (header: `stamp` [ns],
    the run's last sample, and the run id)."""
    from scara_interfaces.msg import IterationErrors

    m = IterationErrors(iteration=int(errs.iteration))
    m.header.frame_id = run_id
    m.header.stamp.sec, m.header.stamp.nanosec = divmod(int(stamp), 1_000_000_000)
    m.e_max_deg, m.e_ave_deg, m.e_rms_deg = (list(map(float, v)) for v in (
        errs.e_max_deg, errs.e_ave_deg, errs.e_rms_deg))
    if getattr(errs, "ev_max_deg_s", None) is not None:
        m.ev_max_deg_s = list(map(float, errs.ev_max_deg_s))
    if errs.e_cont_max_deg is not None:
        m.true_motion = True
        for name in ("e_true_max_deg", "e_true_rms_deg", "e_cont_max_deg", "e_cont_rms_deg"):
            v = getattr(errs, name, None)
            if v is not None:
                setattr(m, name, list(map(float, v)))
        m.dense_points = int(errs.dense_points or 0)
    return m


def stats_msg(d: Mapping[str, float] | None) -> Any:
    """TimeStats of {"mean"?, "p50", "p99", "max"} (no mean: NaN)."""
    from scara_interfaces.msg import TimeStats

    d = d or {}
    return TimeStats(mean=float(d.get("mean", NAN)), p50=float(d.get("p50", 0.0)),
                     p99=float(d.get("p99", 0.0)), max=float(d.get("max", 0.0)))


def stats_dict(m: Any) -> dict[str, float]:
    d = {} if math.isnan(m.mean) else {"mean": m.mean}
    return {**d, "p50": m.p50, "p99": m.p99, "max": m.max}


def event_msg(e: Mapping[str, Any]) -> Any:
    """LearningEvent of a supervisor's event dict (laws/noilc.py)."""
    from scara_interfaces.msg import LearningEvent

    return LearningEvent(iteration=int(e["iteration"]), action=str(e["action"]),
                         reason=str(e.get("reason", "")), w=float(e.get("w", NAN)),
                         w_rel=float(e.get("w_rel", NAN)),
                         to_iteration=int(e.get("to_iteration", 0)))


def event_dict(m: Any) -> dict[str, Any]:
    d: dict[str, Any] = {"iteration": m.iteration, "action": m.action}
    if m.reason:
        d["reason"] = m.reason
    for key in ("w", "w_rel"):
        if not math.isnan(getattr(m, key)):
            d[key] = getattr(m, key)
    if m.to_iteration:
        d["to_iteration"] = m.to_iteration
    return d


def run_report_msg(report: Mapping[str, Any], truth: tuple[Any, Any] | None = None,
                   path_refused: list[str] | None = None, refused_inactive: int = 0) -> Any:
    """RunReport of the plant's report dict and, once the run finished, its true states
    (x (N, 8), x_dense (N - 1, m - 1, 8))."""
    from scara_interfaces.msg import RunReport

    m = RunReport(mode=str(report.get("mode", "")), run_id=str(report.get("run_id", "")),
                  finished=truth is not None, wall_s=float(report.get("wall_s", NAN)),
                  refused=int(report.get("refused", 0)), stray=int(report.get("stray", 0)),
                  aborted=str(report.get("aborted", "")),
                  path_refused=list(path_refused or []),
                  refused_inactive=int(refused_inactive),
                  steps=int(report.get("steps", 0)),
                  late_steps=int(report.get("late_steps", 0)),
                  tick_lateness_us=stats_msg(report.get("tick_lateness_us")))
    if truth is not None:
        x, x_dense = (np.asarray(a, dtype=float) for a in truth)
        m.samples, m.dense_points = int(x.shape[0]), int(x_dense.shape[1]) + 1
        m.x, m.x_dense = f8(x), f8(x_dense)
    return m


def report_dict(m: Any) -> dict[str, Any]:
    """The plant's report dict of a RunReport; a finished run's true states under "truth"
    as (x, x_dense) arrays."""
    d: dict[str, Any] = {}
    if m.mode:  # a run was started
        d = {"mode": m.mode, "run_id": m.run_id, "refused": m.refused, "stray": m.stray}
        if not math.isnan(m.wall_s):
            d["wall_s"] = m.wall_s
            if m.mode == "realtime":  # the tick loop ended: its counts
                d.update({"steps": m.steps, "late_steps": m.late_steps,
                          "tick_lateness_us": stats_dict(m.tick_lateness_us)})
    if m.aborted:
        d["aborted"] = m.aborted
    if m.finished:
        n, k = m.samples, m.dense_points
        d["truth"] = (np.frombuffer(m.x, dtype=float).reshape(n, 8).copy(),
                      np.frombuffer(m.x_dense, dtype=float).reshape(n - 1, k - 1, 8).copy())
    if m.path_refused:
        d["path_refused"] = list(m.path_refused)
    if m.refused_inactive:
        d["refused_inactive"] = m.refused_inactive
    return d


def timing_msg(timing: Mapping[str, Any], run_id: str = "",
               path_refused: list[str] | None = None, refused_inactive: int = 0) -> Any:
    """TimingReport of the controller's timing dict (controller_node.timing_stats, plus
    learning_events; {} before any learnt run; {"diverged": why})."""
    from scara_interfaces.msg import TimingReport

    return TimingReport(run_id=run_id, learnt="period_us" in timing,
                        period_us=stats_msg(timing.get("period_us")),
                        jitter_us=stats_msg(timing.get("jitter_us")),
                        compute_us=stats_msg(timing.get("compute_us")),
                        late_periods=int(timing.get("late_periods", 0)),
                        learning_events=[event_msg(e) for e in
                                         timing.get("learning_events", [])],
                        diverged=str(timing.get("diverged", "")),
                        path_refused=list(path_refused or []),
                        refused_inactive=int(refused_inactive))


def timing_dict(m: Any) -> dict[str, Any]:
    d: dict[str, Any] = {}
    if m.learnt:
        d = {"period_us": stats_dict(m.period_us), "jitter_us": stats_dict(m.jitter_us),
             "compute_us": stats_dict(m.compute_us), "late_periods": m.late_periods,
             "learning_events": [event_dict(e) for e in m.learning_events]}
    if m.diverged:
        d["diverged"] = m.diverged
    if m.path_refused:
        d["path_refused"] = list(m.path_refused)
    if m.refused_inactive:
        d["refused_inactive"] = m.refused_inactive
    return d
