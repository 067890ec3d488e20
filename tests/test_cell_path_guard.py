"""Issue 19 items 1-2 on a live cell: a copy of /planned_path republished (transient
local) by another node during an experiment stops the run with exit 1, the controller's
memory untouched (it was wiped, and iterations 3-4 gave the errors of 1-2, exit 0), and
`reset_state` cannot be set from outside (`ros2 param set` returned success)."""

from __future__ import annotations

import json
import subprocess
import time

import pytest

from ros_helpers import PARAMS, Cell, Probe, coordinator_cmd, new_domain, ros_env

pytestmark = pytest.mark.timeout(240)


def test_a_republished_path_stops_the_run_and_reset_state_is_read_only(tmp_path):
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import SetParameters
    from scara_interfaces.msg import IterationErrors
    from trajectory_msgs.msg import JointTrajectory

    from scara_common.ros_io import EVENT_QOS, LATCHED_QOS
    from scara_control.overrides import write_run_params

    params = write_run_params(PARAMS, tmp_path / "params", {"dense_points": 1}).parent
    domain = new_domain()
    cell = Cell(domain, tmp_path / "logs", params)
    probe = Probe(domain, "intruder")
    out = tmp_path / "run"
    coord = subprocess.Popen(coordinator_cmd(out, 6, params, ["-p", "session:=g"]),
                             env=ros_env(domain), stdout=subprocess.PIPE,
                             stderr=subprocess.STDOUT, text=True)
    try:
        path: list[bytes] = []
        done: list[int] = []
        probe.node.create_subscription(JointTrajectory, "/planned_path", path.append,
                                       LATCHED_QOS, raw=True)
        probe.node.create_subscription(IterationErrors, "/iteration_errors",
                                       lambda m: done.append(m.iteration), EVENT_QOS)
        probe.wait_for(lambda: bool(path) and 2 in done, 120, "iteration 2")
        nan = ParameterValue(type=ParameterType.PARAMETER_DOUBLE_ARRAY,
                             double_array_value=[float("nan")] * 4 + [0.05] + [float("nan")] * 3)
        res = probe.call(SetParameters, "/plant/set_parameters", SetParameters.Request(
            parameters=[Parameter(name="reset_state", value=nan)]))
        assert not res.results[0].successful and "read-only" in res.results[0].reason
        pub = probe.node.create_publisher(JointTrajectory, "/planned_path", LATCHED_QOS)
        pub.publish(path[0])  # the cell's own path, byte for byte, from another node
        end = time.monotonic() + 60
        while coord.poll() is None and time.monotonic() < end:
            probe.spin(0.05)
        said = coord.communicate(timeout=30)[0]
        assert coord.returncode == 1, said
        # refused by whichever sees it first: the graph check at the next reset, or the
        # message itself (coordinator, plant or controller)
        assert "a second /planned_path (a copy of the path; publishers: " in said or \
            "is not this cell's alone: /planned_path published by /intruder, /trajectory" \
            in said, said
        assert "/intruder" in said and "Traceback" not in said, said
        doc = json.loads((out / "summary.json").read_text())
        assert doc["status"] == "failed" and "/planned_path" in doc["failed"]
        kept = len(doc["iterations"])
        assert 2 <= kept < 6, kept
        # the nodes never took it: the controller's memory and the plant's path stand
        from scara_interfaces.srv import GetRunReport, GetTiming
        timing = probe.call(GetTiming, "/controller/timing").timing
        assert "a copy of the path" in timing.path_refused[0]
        report = probe.call(GetRunReport, "/plant/run_report").report
        assert "a copy of the path" in report.path_refused[0]
        assert [it["iteration"] for it in doc["live_parameters"]][:kept] == \
            list(range(1, kept + 1))
    finally:
        if coord.poll() is None:
            coord.kill()
        probe.close()
        cell.stop()
