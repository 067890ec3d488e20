"""scara_common.reports: the nodes' report dicts through the typed messages (serialized as
on the wire) and back: the same dicts, the true states bit for bit."""

from __future__ import annotations

import math

import numpy as np
import pytest

pytest.importorskip("scara_interfaces")

from rclpy.serialization import deserialize_message, serialize_message  # noqa: E402

from scara_common import reports  # noqa: E402

RT = {"mode": "realtime", "run_id": "s-2", "refused": 0, "stray": 3, "wall_s": 0.251,
      "steps": 250, "late_steps": 4,
      "tick_lateness_us": {"p50": 12.5, "p99": 480.25, "max": 1203.0}}
LOCKSTEP = {"mode": "lockstep", "run_id": "s-1", "refused": 0, "stray": 0, "wall_s": 0.5}
TIMING = {"period_us": {"mean": 1001.5, "p50": 998.0, "p99": 1500.0, "max": 2100.0},
          "jitter_us": {"p50": 2.0, "p99": 500.0, "max": 1100.0},
          "compute_us": {"p50": 190.0, "p99": 400.0, "max": 800.0}, "late_periods": 7,
          "learning_events": [
              {"iteration": 3, "action": "average", "w": 0.25, "reason": "score rose"},
              {"iteration": 5, "action": "raise_w", "reason": "r", "w": 0.5, "w_rel": 2.0,
               "to_iteration": 4}]}


def _wire(msg):
    return deserialize_message(serialize_message(msg), type(msg))


def _truth(n=7, m=8):
    rng = np.random.default_rng(3)
    x = rng.normal(size=(n, 8)) * 10.0 ** rng.integers(-300, 300, size=(n, 8))
    x[0, 0], x[1, 1] = math.nan, -0.0
    return x, rng.normal(size=(n - 1, m - 1, 8))


@pytest.mark.parametrize("report", [RT, LOCKSTEP, {}, {**LOCKSTEP, "aborted": "why"},
                                    {"mode": "lockstep", "run_id": "s-3", "refused": 1,
                                     "stray": 0, "aborted": "a refused command"}])
def test_plant_reports_come_back_as_they_were(report):
    got = reports.report_dict(_wire(reports.run_report_msg(report)))
    assert got == report and list(got) == list(report)


def test_the_true_states_come_back_bit_for_bit():
    x, xd = _truth()
    msg = _wire(reports.run_report_msg(LOCKSTEP, (x, xd), ["a copy"], 2))
    assert msg.finished and (msg.samples, msg.dense_points) == (7, 8)
    got = reports.report_dict(msg)
    gx, gxd = got.pop("truth")
    assert gx.tobytes() == x.tobytes() and gxd.tobytes() == xd.tobytes()
    assert got == {**LOCKSTEP, "path_refused": ["a copy"], "refused_inactive": 2}


def test_a_truth_that_does_not_fit_its_shape_is_refused():
    msg = reports.run_report_msg(LOCKSTEP, _truth())
    msg.samples = 6
    with pytest.raises(ValueError, match="cannot reshape"):
        reports.report_dict(msg)


@pytest.mark.parametrize("timing", [TIMING, {}, {"diverged": "|e| above the limit"},
                                    {**TIMING, "learning_events": []}])
def test_controller_timing_comes_back_as_it_was(timing):
    got = reports.timing_dict(_wire(reports.timing_msg(timing, "s-1", ["p"], 1)))
    assert got == {**timing, "path_refused": ["p"], "refused_inactive": 1}


def test_not_given_is_nan_or_empty_in_the_messages():
    m = _wire(reports.timing_msg(TIMING, "s-5"))
    assert m.run_id == "s-5" and m.learnt and m.period_us.mean == 1001.5
    assert math.isnan(m.jitter_us.mean) and math.isnan(m.compute_us.mean)
    assert math.isnan(m.learning_events[0].w_rel) and m.learning_events[0].to_iteration == 0
    r = _wire(reports.run_report_msg({"mode": "lockstep", "run_id": "s", "refused": 0,
                                      "stray": 0}))
    assert math.isnan(r.wall_s) and not r.finished and len(r.x) == 0
