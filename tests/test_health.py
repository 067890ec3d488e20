"""scara_common.health, ROS-free: the level and message of each fault /diagnostics reports
(issue 21, item 4), with a fake clock."""

from __future__ import annotations

import pytest

from scara_common.health import ERROR, OK, WARN, Health


class FakeClock:
    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


def _health(**kw) -> tuple[Health, FakeClock]:
    clock = FakeClock()
    return Health("plant: simulation", stall_timeout=2.0, clock=clock, **kw), clock


def test_a_healthy_idle_node_is_ok_with_its_values():
    h, _ = _health()
    h.state, h.iteration, h.late_steps = "idle", 3, 2
    h.steps([float(v) for v in range(1, 101)])  # 1..100 us
    s = h.status()
    assert (s.name, s.level, s.message) == ("plant: simulation", OK, "ok")
    v = dict(s.values)
    # numpy's linear percentiles of 1..100: p50 = 50.5, p99 = 99.01
    assert v == {"state": "idle", "iteration": "3", "late_steps": "2", "step_us_p50": "50.5",
                 "step_us_p99": "99.0", "step_us_max": "100.0", "refused_messages": "0"}


def test_a_refused_message_warns_for_hold_seconds_and_stays_counted():
    h, clock = _health(hold=10.0)
    h.refused("a command of run 'intruder' (this run is 'ab-1')")
    h.refused("a command of run 'intruder' (this run is 'ab-1')")
    s = h.status()
    assert s.level == WARN
    assert s.message == ("refused 2 message(s); last: a command of run 'intruder' "
                         "(this run is 'ab-1')")
    clock.t += 10.0
    assert h.status().level == WARN
    clock.t += 0.5
    s = h.status()
    assert (s.level, s.message) == (OK, "ok")
    assert dict(s.values)["refused_messages"] == "2"


def test_a_stall_is_an_error_only_while_a_run_is_armed():
    h, clock = _health()
    clock.t += 50.0  # idle: no sample due
    assert h.status().level == OK
    h.arm()
    clock.t += 1.5
    h.sample()
    clock.t += 2.0  # exactly the timeout: not yet
    assert h.status().level == OK
    clock.t += 0.25
    s = h.status()
    assert (s.level, s.message) == (
        ERROR, "stalled: no sample for 2.2 s while a run is armed (timeout 2 s)")
    h.disarm()
    assert h.status().level == OK


def test_a_stopped_run_is_an_error_until_the_next_run_is_armed():
    h, _ = _health()
    h.arm()
    h.sample()
    h.fault("sample 12: |e| = 0.8 rad exceeds controller.stability.divergence_limit = 0.5")
    h.disarm()
    s = h.status()
    assert (s.level, s.message) == (ERROR, "run stopped: sample 12: |e| = 0.8 rad exceeds "
                                    "controller.stability.divergence_limit = 0.5")
    h.arm()
    assert h.status().level == OK


def test_convergence_and_divergence_over_two_iterations():
    h = Health("controller: control law", stall_timeout=2.0)
    assert "converging" not in dict(h.status().values)
    h.learnt([0.5, 0.9, 0.2, 0.1])
    assert dict(h.status().values)["converging"] == "unknown"
    h.learnt([0.4, 0.6, 0.2, 0.1])  # max 0.9 -> 0.6: falling
    s = h.status()
    assert s.level == OK and dict(s.values)["converging"] == "yes"
    assert dict(s.values)["e_rms_deg"] == "0.6"
    h.learnt([0.7, 0.1, 0.1, 0.1])  # 0.6 -> 0.7: one rise is no divergence yet
    s = h.status()
    assert s.level == OK and dict(s.values)["converging"] == "no"
    h.learnt([0.1, 0.8, 0.1, 0.1])  # 0.6 -> 0.7 -> 0.8: two rises
    s = h.status()
    assert (s.level, s.message) == (
        WARN, "diverging: E_rms grew over 2 iterations (0.6 -> 0.7 -> 0.8 deg, "
        "iterations 2-4)")
    h.learnt([0.05, 0.05, 0.05, 0.05])
    assert h.status().level == OK


def test_supervisor_events_warn_and_a_stopped_supervisor_is_an_error():
    h = Health("controller: control law", stall_timeout=2.0)
    h.learnt([1.0] * 4, [{"iteration": 5, "action": "rollback", "reason": "score up"}])
    s = h.status()
    assert (s.level, s.message) == (WARN, "learning supervisor at iteration 5: rollback: "
                                    "score up")
    h.learnt([0.5] * 4, [{"iteration": 6, "action": "raise_w", "reason": "r"},
                         {"iteration": 6, "action": "stop_learning", "reason": "stopped"}])
    s = h.status()
    assert s.level == ERROR  # the most severe first
    assert s.message == ("learning supervisor at iteration 6: stop_learning: stopped; "
                         "learning supervisor at iteration 6: raise_w: r")


def test_several_faults_most_severe_first():
    h, clock = _health()
    h.refused("a second /planned_path (a copy of the path; publishers: /intruder)")
    h.arm()
    clock.t += 3.0
    s = h.status()
    assert s.level == ERROR
    assert s.message == ("stalled: no sample for 3.0 s while a run is armed (timeout 2 s); "
                         "refused 1 message(s); last: a second /planned_path (a copy of the "
                         "path; publishers: /intruder)")


def test_a_non_positive_stall_timeout_is_refused():
    with pytest.raises(ValueError, match=r"^stall_timeout must be positive, got 0$"):
        Health("x: y", stall_timeout=0)
