"""Per-goal law and overrides on a running cell (issue 21, items 3 and 5): a goal's
`controller` and `overrides` are applied the way of managed nodes (the coordinator writes
the goal's params folder; plant and controller, unconfigured, take it as `params_dir` and
configure from it), and refused with a reason when the cell cannot apply them.

Oracle: the batch engine (scara_control.engine) with the same overrides, in lockstep bit
for bit; an rclpy ActionClient is the user.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from ros_helpers import domain_pids, lifecycle_state, new_domain
from test_experiment_action import Client, _script

pytestmark = pytest.mark.timeout(240)
METRICS = ("e_max_deg", "e_ave_deg", "e_rms_deg", "ev_max_deg_s", "e_cont_max_deg",
           "e_cont_rms_deg")


@pytest.fixture(scope="module")
def cell():
    domain = new_domain()
    res = _script("start_cell.sh", domain)
    assert res.returncode == 0, res.stderr
    client = None
    try:
        client = Client(domain)
        yield client, domain, dict(domain_pids(domain))
    finally:
        if client is not None:
            client.client.destroy()
            client.probe.close()
        stop = _script("stop_cell.sh", domain, timeout=60)
        assert stop.returncode == 0, stop.stderr
    assert domain_pids(domain) == {}


def _batch(overrides: dict) -> list:
    from scara_control.config import load_experiment
    from scara_control.engine import build_setup, run

    return run(build_setup(load_experiment(iterations=2, overrides=overrides))).errors


def _same(msgs, errs) -> None:
    """Every index of every iteration equal, bit for bit."""
    assert len(msgs) == len(errs)
    for m, e in zip(msgs, errs):
        for name in METRICS:
            np.testing.assert_array_equal(np.array(getattr(m, name)),
                                          np.array(getattr(e, name)), err_msg=name)


def test_goal_with_law_and_overrides_equals_batch_engine(cell, tmp_path):
    client, domain, pids = cell
    out = tmp_path / "pd"
    goal = dict(controller="pd_ilc", iterations=2, overrides=["friction.viscous=0.06"],
                out_dir=str(out))
    res = client.result(client.send([], **goal)).result
    assert res.status == "complete", res.reason
    want = _batch({"controller.name": "pd_ilc", "friction.viscous": 0.06})
    _same(res.errors, want)
    assert not np.array_equal(res.errors[0].e_max_deg, _batch({})[0].e_max_deg)
    doc = json.loads((out / "summary.json").read_text())
    assert doc["controller"] == "pd_ilc"
    assert doc["goal_overrides"] == {"friction.viscous": 0.06, "controller.name": "pd_ilc"}
    assert doc["params_dir"] == str(out / "params")
    assert doc["goal"] == {**goal, "overrides": ["friction.viscous=0.06"]}
    assert "'viscous': 0.06" in (out / "params" / "overrides.yaml").read_text()
    # afterwards: plant and controller unconfigured; the next goal is the cell's own again
    assert {lifecycle_state(client.probe, n) for n in ("plant", "controller")} == \
        {"unconfigured"}
    plain = client.result(client.send([], iterations=2, out_dir=str(tmp_path / "plain")))
    _same(plain.result.errors, _batch({}))
    assert json.loads(plain.result.summary_json)["goal_overrides"] == {}
    assert lifecycle_state(client.probe, "plant") == "inactive"
    assert dict(domain_pids(domain)) == pids  # no process restarted


@pytest.mark.parametrize("overrides, why", [
    (["friction.viscous=-1"], r"friction\.viscous"),
    (["path.duration=0.3"], r"path\.duration change /trajectory's parameters, which a "
                            r"running cell cannot change \(the path is fixed"),
    (["run_timeout=5"], r"run_timeout change /coordinator's parameters"),
    (["nope.x=1"], r"unknown parameter 'nope\.x'"),
    (["iteration=3"], r"'iteration' is set by the coordinator"),
])
def test_refused_goal_says_why(cell, tmp_path, overrides, why):
    import re

    client, domain, pids = cell
    before = {n: lifecycle_state(client.probe, n) for n in ("plant", "controller")}
    handle = client.send([], iterations=1, overrides=overrides, out_dir=str(tmp_path / "r"))
    res = client.result(handle).result
    assert res.status == "rejected" and not res.success
    assert re.search(why, res.reason), res.reason
    doc = json.loads((tmp_path / "r" / "summary.json").read_text())
    assert doc["status"] == "rejected" and doc["rejected"] == res.reason
    assert doc["goal"]["overrides"] == overrides
    # refused before any node changed
    assert {n: lifecycle_state(client.probe, n) for n in ("plant", "controller")} == before
    assert dict(domain_pids(domain)) == pids


def test_params_dir_is_live_but_refused_while_configured(cell):
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import DescribeParameters, SetParameters

    client, _, _ = cell
    for node in ("plant", "controller"):
        assert lifecycle_state(client.probe, node) == "inactive"
        d = client.probe.call(DescribeParameters, f"/{node}/describe_parameters",
                              DescribeParameters.Request(names=["params_dir"]))
        assert not d.descriptors[0].read_only
        assert d.descriptors[0].description.endswith("(applied at the next configure)")
        value = ParameterValue(type=ParameterType.PARAMETER_STRING, string_value="/tmp")
        res = client.probe.call(SetParameters, f"/{node}/set_parameters", SetParameters.Request(
            parameters=[Parameter(name="params_dir", value=value)]))
        assert not res.results[0].successful
        assert res.results[0].reason == (f"params_dir is read at configure: set it while "
                                         f"/{node} is unconfigured")
