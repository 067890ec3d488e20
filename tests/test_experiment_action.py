"""Experiments as action goals (issue 21, item 3): one cell started by scripts/start_cell.sh
takes goals of /coordinator/run_experiment one after another, its processes staying up.

Oracle: the batch engine's errors for the same params (scara_control.engine), which a fresh
four-process run reproduces (tests/test_ros_cell.py); an rclpy ActionClient is the user.
"""

from __future__ import annotations

import json
import subprocess

import numpy as np
import pytest

from ros_helpers import REPO, Probe, domain_pids, lifecycle_state, new_domain, ros_env

pytestmark = pytest.mark.timeout(240)
ACTION = "/coordinator/run_experiment"


def _script(name: str, domain: int, timeout: float = 180) -> subprocess.CompletedProcess:
    return subprocess.run([str(REPO / "scripts" / name)], env=ros_env(domain, ros2=True),
                          capture_output=True, text=True, timeout=timeout)


class Client:
    """An rclpy action client of the cell's experiments, with /rosout."""

    def __init__(self, domain: int) -> None:
        from rcl_interfaces.msg import Log
        from rclpy.action import ActionClient
        from scara_interfaces.action import RunExperiment

        self.probe = Probe(domain, "experimenter")
        self.type = RunExperiment
        self.client = ActionClient(self.probe.node, RunExperiment, ACTION)
        self.logs: list[str] = []
        self.probe.node.create_subscription(Log, "/rosout", lambda m: self.logs.append(
            f"{m.name}: {m.msg}"), 100)
        self.probe.wait_for(lambda: self.client.server_is_ready(), 60, "the action server")

    def send(self, feedback: list, **goal) -> object:
        fut = self.client.send_goal_async(self.type.Goal(**goal),
                                          feedback_callback=lambda m: feedback.append(
                                              m.feedback))
        self.probe.wait_for(fut.done, 30, "the goal response")
        return fut.result()

    def result(self, handle, timeout: float = 120.0):
        fut = handle.get_result_async()
        self.probe.wait_for(fut.done, timeout, "the result")
        return fut.result()


@pytest.fixture(scope="module")
def cell():
    domain = new_domain()
    res = _script("start_cell.sh", domain)
    assert res.returncode == 0, res.stderr
    client = Client(domain)
    pids = dict(domain_pids(domain))
    try:
        yield client, domain, pids
    finally:
        client.client.destroy()  # before its context: else its participant's files stay
        client.probe.close()
        stop = _script("stop_cell.sh", domain, timeout=60)
        assert stop.returncode == 0, stop.stderr
    assert domain_pids(domain) == {}  # no leftovers


@pytest.fixture(scope="module")
def batch():
    from scara_control.config import load_experiment
    from scara_control.engine import build_setup, run

    return run(build_setup(load_experiment(iterations=2))).errors


def test_goals_in_a_row_equal_separate_runs(cell, batch, tmp_path):
    client, domain, pids = cell
    results = []
    # between goals: the coordinator active (takes goals), plant and controller configured
    # (a fresh model and law) and inactive
    states = {n: lifecycle_state(client.probe, n) for n in ("coordinator", "plant",
                                                            "controller")}
    assert states == {"coordinator": "active", "plant": "inactive", "controller": "inactive"}
    for n in range(2):
        feedback: list = []
        handle = client.send(feedback, iterations=2, out_dir=str(tmp_path / f"g{n}"))
        assert handle.accepted
        res = client.result(handle).result
        assert res.success and res.status == "complete", res.reason
        client.probe.wait_for(lambda: len(feedback) >= 2, 5, "the last feedback")
        assert [f.iteration for f in feedback] == [1, 2]  # once per iteration
        assert [f.errors.e_max_deg.tolist() for f in feedback] == \
            [e.e_max_deg.tolist() for e in res.errors]
        results.append(res)
    for res in results:  # each goal: a fresh law and model, the batch engine's errors
        got = np.array([e.e_max_deg for e in res.errors])
        want = np.array([b.e_max_deg for b in batch])
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-9)
        doc = json.loads(res.summary_json)
        assert doc["status"] == "complete" and len(doc["iterations"]) == 2
        assert (tmp_path / f"g{results.index(res)}" / "bags" / "iteration_02").is_dir()
    np.testing.assert_array_equal([e.e_rms_deg for e in results[0].errors],
                                  [e.e_rms_deg for e in results[1].errors])
    assert dict(domain_pids(domain)) == pids  # no process restarted
    assert lifecycle_state(client.probe, "plant") == "inactive"


def test_second_goal_rejected_and_cancel_keeps_finished_iterations(cell, batch, tmp_path):
    client, domain, pids = cell
    feedback: list = []
    handle = client.send(feedback, iterations=30, out_dir=str(tmp_path / "long"))
    assert handle.accepted
    second = client.send([], iterations=1, out_dir=str(tmp_path / "second"))
    assert not second.accepted
    client.probe.wait_for(lambda: any("goal rejected: an experiment is running" in ln
                                      for ln in client.logs), 10, "the reason on /rosout")
    client.probe.wait_for(lambda: len(feedback) >= 1, 60, "the first iteration")
    fut = handle.cancel_goal_async()
    client.probe.wait_for(fut.done, 10, "the cancel response")
    out = client.result(handle, 30)
    from action_msgs.msg import GoalStatus

    assert out.status == GoalStatus.STATUS_CANCELED
    res = out.result
    assert res.status == "interrupted" and res.reason.startswith("cancelled during iteration")
    kept = res.iterations_done
    assert 1 <= kept < 30
    doc = json.loads((tmp_path / "long" / "summary.json").read_text())
    assert doc["status"] == "interrupted" and len(doc["iterations"]) == kept
    # the run's summary keeps its own goal and the goal refused while it ran
    assert doc["goal"]["out_dir"] == str(tmp_path / "long")
    (refused,) = doc["goals_refused_meanwhile"]
    assert refused["goal"]["out_dir"] == str(tmp_path / "second")
    assert refused["reason"].startswith("an experiment is running") and not refused["accepted"]
    np.testing.assert_allclose(doc["iterations"][0]["e_max_deg"], batch[0].e_max_deg,
                               rtol=0, atol=1e-9)
    # (a goal's overrides and law: tests/test_goal_overrides.py)
    # and the cell takes the next goal, from a fresh law
    again = client.result(client.send([], iterations=1, out_dir=str(tmp_path / "after")))
    np.testing.assert_allclose(again.result.errors[0].e_max_deg, batch[0].e_max_deg,
                               rtol=0, atol=1e-9)
    assert dict(domain_pids(domain)) == pids
