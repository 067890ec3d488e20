"""The cell's health on /diagnostics (issue 21, item 4), through an rclpy subscriber: plant,
controller and coordinator publish one DiagnosticStatus about once a second, also while
idle; the controller's E_rms equals the coordinator's; a foreign /joint_torque_cmd turns
the plant's status to WARN with the refusal."""

from __future__ import annotations

import json
import subprocess
import time

import pytest

from ros_helpers import Cell, Probe, coordinator_cmd, new_domain, ros_env

pytestmark = pytest.mark.timeout(120)
# (the coordinator released the plant after its last iteration: unconfigured)
WARN_TEXT = ("refused 1 message(s); last: a command of run 'intruder' while /plant is "
             "unconfigured (the last run is '{run}')")


def _by_node(got: list, name: str, state: str = "") -> list:
    return [(t, s) for t, s in got if s.name == name and (not state or _values(s)["state"]
                                                          == state)]


def _values(status) -> dict[str, str]:
    return {v.key: v.value for v in status.values}


def test_diagnostics_of_a_short_run_and_a_foreign_command(tmp_path):
    from diagnostic_msgs.msg import DiagnosticArray
    from sensor_msgs.msg import JointState

    from scara_common.diagnostics import DIAGNOSTICS_QOS
    from scara_common.ros_io import STREAM_QOS
    from scara_common.stamps import stamp_ns

    domain = new_domain()
    cell = Cell(domain, tmp_path / "logs")
    probe = Probe(domain)
    got: list = []  # (header stamp [s], DiagnosticStatus)

    def keep(msg: DiagnosticArray) -> None:
        assert len(msg.status) == 1
        got.append((stamp_ns(msg.header.stamp) / 1e9, msg.status[0]))

    probe.node.create_subscription(DiagnosticArray, "/diagnostics", keep, DIAGNOSTICS_QOS)
    coord = None
    try:
        names = ("plant: simulation", "controller: control law")
        # (building the law from the path holds the controller's loop a few seconds)
        # (and the tick after such a hold comes early: the timer keeps its schedule)
        # (no coordinator yet: nothing configures them)
        probe.wait_for(lambda: all(len(_by_node(got, n, "unconfigured")) >= 4 for n in names),
                       60, "4 idle /diagnostics messages of plant and controller")
        for n in names:  # about 1 Hz while idle (a steady timer of period 1 s)
            stamps = [t for t, _ in _by_node(got, n, "unconfigured")][-3:]
            gaps = [b - a for a, b in zip(stamps, stamps[1:])]
            assert all(0.5 < g < 1.6 for g in gaps), (n, gaps)
            s = _by_node(got, n)[-1][1]
            assert (s.level, s.message, s.hardware_id) == (b"\x00", "ok", "scara_cell")
        out = tmp_path / "run"
        coord = subprocess.Popen(coordinator_cmd(out, 2, extra=["-p", "record:=false"]),
                                 env=ros_env(domain), stdout=subprocess.PIPE,
                                 stderr=subprocess.STDOUT, text=True)
        probe.wait_for(lambda: coord.poll() is not None, 90, "the coordinator's 2 iterations")
        text = coord.communicate(timeout=10)[0]
        assert coord.returncode == 0, text
        probe.wait_for(lambda: _by_node(got, "coordinator: experiment", "done"), 5,
                       "the coordinator's last /diagnostics")
        coords = [s for _, s in _by_node(got, "coordinator: experiment")]
        assert [s.level for s in coords] == [b"\x00"] * len(coords), text
        assert _values(coords[-1])["iteration"] == "2"
        summary = json.loads((out / "summary.json").read_text())
        want = max(summary["iterations"][-1]["e_rms_deg"])  # the coordinator's own E_rms
        run_id = f"{summary['session']}-2"

        def learnt() -> dict:
            return _values(_by_node(got, "controller: control law")[-1][1])
        probe.wait_for(lambda: learnt().get("iteration") == "2", 5, "the controller's "
                       "diagnostics after the run")
        v = learnt()
        assert float(v["e_rms_deg"]) == pytest.approx(want, rel=1e-3)
        assert v["converging"] == "yes"
        # released by the coordinator after its last iteration (cleanup)
        assert float(v["step_us_p50"]) > 0 and v["state"] == "unconfigured"
        # a foreign command while the plant idles: refused, WARN with the reason
        pub = probe.node.create_publisher(JointState, "/joint_torque_cmd", STREAM_QOS)
        probe.wait_for(lambda: pub.get_subscription_count() > 0, 10, "the plant's reader")
        msg = JointState(name=["joint1", "joint2", "joint3", "joint4"], effort=[0.0] * 4)
        msg.header.frame_id = "intruder"
        t_sent = time.time()
        pub.publish(msg)

        def plant_warned() -> bool:
            late = [s for t, s in _by_node(got, "plant: simulation") if t > t_sent]
            return bool(late) and late[-1].level == b"\x01"
        probe.wait_for(plant_warned, 5, "the plant's WARN")
        s = _by_node(got, "plant: simulation")[-1][1]
        assert s.message == WARN_TEXT.format(run=run_id)
        assert _values(s)["refused_messages"] == "1"
    finally:
        if coord is not None and coord.poll() is None:
            coord.kill()
        probe.close()
        cell.stop()
