"""Managed nodes (issue 21, item 2): plant and controller go through the ROS 2 lifecycle
states (the design's unconfigured -> inactive -> active and back) through their lifecycle
services, as `ros2 lifecycle get/set` and the coordinator call them; in the wrong state a
service request, a message and an invalid transition are refused with the reason.

One cell (plant, trajectory, controller processes, no coordinator) driven by an rclpy probe.
"""

from __future__ import annotations


import pytest

from ros_helpers import Cell, Probe, change_state, lifecycle_state, new_domain

pytestmark = pytest.mark.timeout(120)
NODES = ("plant", "controller")
SERVICE = {"plant": "/plant/start", "controller": "/controller/reset_iteration"}
REPORT = {"plant": "/plant/run_report", "controller": "/controller/timing"}


def _refused_inactive(probe, node: str) -> int:
    """refused_inactive of the node's typed report (GetRunReport / GetTiming)."""
    from scara_interfaces.srv import GetRunReport, GetTiming

    if node == "plant":
        return probe.call(GetRunReport, REPORT[node]).report.refused_inactive
    return probe.call(GetTiming, REPORT[node]).timing.refused_inactive


def _call(probe, name):
    from std_srvs.srv import Trigger

    return probe.call(Trigger, name)


def test_states_transitions_and_refusals(tmp_path):
    from lifecycle_msgs.srv import GetAvailableTransitions
    from rcl_interfaces.msg import Log
    from sensor_msgs.msg import JointState

    from scara_common.cdr import joint_state_cdr
    from scara_common.ros_io import STREAM_QOS

    domain = new_domain()
    cell = Cell(domain, tmp_path / "logs")
    probe = Probe(domain)
    logs: list[str] = []
    try:
        probe.node.create_subscription(Log, "/rosout", lambda m: logs.append(
            f"{m.name}: {m.msg}"), 100)
        for node in NODES:  # a managed node starts unconfigured
            assert lifecycle_state(probe, node) == "unconfigured"
            res = _call(probe, SERVICE[node])
            assert not res.success
            assert res.message == (f"/{node} is unconfigured: ~/{SERVICE[node][len(node) + 2:]}"
                                   f" needs it active (ros2 lifecycle set /{node} configure)")
            # an invalid transition fails, the state stays, the reason is logged
            assert not change_state(probe, node, "activate")
            assert lifecycle_state(probe, node) == "unconfigured"
        want = {f"{n}: refused: transition 'activate' is not available in state "
                f"'unconfigured' (available: configure, shutdown)" for n in NODES}
        probe.wait_for(lambda: want <= set(logs), 10, "the refusals on /rosout")
        for node in NODES:
            # configure: once the node has the cell's path (it may come a little later)
            probe.wait_for(lambda: change_state(probe, node, "configure"), 60,
                           f"/{node} configured")
            assert lifecycle_state(probe, node) == "inactive"
            res = _call(probe, SERVICE[node])
            assert not res.success and res.message.startswith(f"/{node} is inactive: ") \
                and res.message.endswith(f"(ros2 lifecycle set /{node} activate)")
            names = {t.transition.label for t in probe.call(
                GetAvailableTransitions, f"/{node}/get_available_transitions"
            ).available_transitions}
            assert names == {"cleanup", "activate", "shutdown"}, names
        # a message in the wrong state: refused and counted (an inactive node)
        cmd = probe.node.create_publisher(JointState, "/joint_torque_cmd", STREAM_QOS)
        sample = probe.node.create_publisher(JointState, "/joint_states", STREAM_QOS)
        probe.wait_for(lambda: cmd.get_subscription_count() > 0 and
                       sample.get_subscription_count() > 0, 10, "subscribers")
        names = ["joint1", "joint2", "joint3", "joint4"]
        cmd.publish(joint_state_cdr(0, "r-1", names, (), (), [0.0] * 4))
        sample.publish(joint_state_cdr(0, "r-1", names, [0.0] * 4, [0.0] * 4, [0.0] * 4))
        probe.wait_for(lambda: all(_refused_inactive(probe, n) == 1 for n in NODES), 10,
                       "the refused messages counted")
        for node in NODES:
            assert change_state(probe, node, "activate")
            assert lifecycle_state(probe, node) == "active"
        assert _call(probe, SERVICE["controller"]).success  # armed
        from scara_interfaces.srv import ResetRun
        reset = probe.call(ResetRun, "/plant/reset")
        assert reset.success and (reset.run.iteration, reset.run.dt_ns) == (1, 1_000_000)
        for node in NODES:  # deactivate and cleanup release them
            assert change_state(probe, node, "deactivate")
            assert lifecycle_state(probe, node) == "inactive"
            assert not _call(probe, SERVICE[node]).success
            assert change_state(probe, node, "cleanup")
            assert lifecycle_state(probe, node) == "unconfigured"
            assert not change_state(probe, node, "deactivate")
        # configured again on the same path: a fresh model and law, active again
        for node in NODES:
            assert change_state(probe, node, "configure")
            assert change_state(probe, node, "activate")
        assert _call(probe, SERVICE["controller"]).success
        assert all(p.p.poll() is None for p in cell.procs.values())
    finally:
        probe.close()
        cell.stop()
