"""scara_common.cdr against rclpy's own serialization (the oracle): headers, JointState
arrays read in place, JointState and Clock written in place."""

from __future__ import annotations

import numpy as np
import pytest

from scara_common.cdr import (cdr_header, cdr_time, clock_cdr, joint_state_arrays,
                              joint_state_cdr, trajectory_point_cdr, with_stamp)

CASES = [(0, 0, "", [], 0, 0, 0), (1797432059, 653427305, "s-12", ["j1"], 1, 0, 2),
         (-3, 999_999_999, "run with spaces é", ["joint1", "joint2", "joint3", "joint4"],
          4, 4, 4), (7, 1, "abc", ["a", "bb", "ccc"], 0, 3, 1),
         (5, 250_000_000, "abcd0001-15", ["x" * 5] * 3, 7, 0, 0)]


def _msg(sec, nsec, frame, names, n_p, n_v, n_e):
    from sensor_msgs.msg import JointState

    rng = np.random.default_rng(n_p + 10 * n_v + 100 * n_e)
    js = JointState(name=list(names), position=rng.normal(size=n_p).tolist(),
                    velocity=rng.normal(size=n_v).tolist(), effort=rng.normal(size=n_e).tolist())
    js.header.stamp.sec, js.header.stamp.nanosec, js.header.frame_id = sec, nsec, frame
    return js


@pytest.mark.parametrize("case", CASES)
def test_reading_agrees_with_rclpy(case):
    from rclpy.serialization import serialize_message
    from rosgraph_msgs.msg import Clock

    js = _msg(*case)
    data = serialize_message(js)
    sec, nsec, frame = case[:3]
    assert cdr_header(data) == (sec * 10**9 + nsec, frame)
    p, v, e = joint_state_arrays(data)
    for got, want in ((p, js.position), (v, js.velocity), (e, js.effort)):
        assert got.dtype == float and np.array_equal(got, np.array(want, dtype=float))
    clk = Clock()
    clk.clock.sec, clk.clock.nanosec = sec, nsec
    assert cdr_time(serialize_message(clk)) == sec * 10**9 + nsec


@pytest.mark.parametrize("case", CASES)
def test_writing_agrees_with_rclpy(case):
    from rclpy.serialization import deserialize_message, serialize_message
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState

    js = _msg(*case)
    sec, nsec, frame = case[:3]
    ours = joint_state_cdr(sec * 10**9 + nsec, frame, js.name, js.position, js.velocity,
                           js.effort)
    theirs = serialize_message(js)  # often with junk bytes after the end
    assert len(ours) <= len(theirs)
    back = deserialize_message(ours, JointState)
    assert (back.header.stamp.sec, back.header.stamp.nanosec, back.header.frame_id,
            list(back.name)) == (sec, nsec, frame, list(js.name))
    for got, want in ((back.position, js.position), (back.velocity, js.velocity),
                      (back.effort, js.effort)):
        assert np.array_equal(np.array(got), np.array(want))
    # byte for byte but for padding (rclpy leaves its padding bytes unzeroed)
    assert _same_but_padding(ours, theirs[:len(ours)])
    clk = Clock()
    clk.clock.sec, clk.clock.nanosec = sec, nsec
    assert clock_cdr(sec * 10**9 + nsec) == serialize_message(clk)


def _same_but_padding(a: bytes, b: bytes) -> bool:
    """Equal except where `a` (ours, zeroed padding) has a zero byte."""
    return len(a) == len(b) and all(x == y or x == 0 for x, y in zip(a, b))


def test_same_but_padding_can_fail():
    assert not _same_but_padding(b"\x00\x01", b"\x00\x02")


@pytest.mark.parametrize("stamp", [0, 1_000_000, 5_250_000_001, -2_000_000_000])
@pytest.mark.parametrize("n", [0, 1, 4])
def test_trajectory_sample_and_restamp_equal_rclpys(stamp, n):
    from builtin_interfaces.msg import Duration
    from rclpy.serialization import deserialize_message, serialize_message
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

    rng = np.random.default_rng(n)
    v = [rng.normal(size=n).tolist() for _ in range(3)]
    names = [f"joint{i}" for i in range(n + 1)]
    msg = JointTrajectory(joint_names=names, points=[JointTrajectoryPoint(
        positions=v[0], velocities=v[1], accelerations=v[2],
        time_from_start=Duration(sec=0, nanosec=7_000_000))])
    msg.header.frame_id = "base"
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp, 1_000_000_000)
    ours = trajectory_point_cdr(0, "base", names, *v, [], 7_000_000)
    theirs = serialize_message(msg)
    assert len(ours) <= len(theirs)
    assert deserialize_message(with_stamp(ours, stamp), JointTrajectory) == msg
    assert cdr_header(with_stamp(ours, stamp)) == (stamp, "base")
    assert _same_but_padding(with_stamp(ours, stamp), theirs[:len(ours)])


def test_trajectory_nodes_samples_equal_sample_msg():
    """The trajectory node's pre-serialized /reference samples against ros_convert's
    message builder (the same sample as a JointTrajectory)."""
    from rclpy.serialization import deserialize_message
    from trajectory_msgs.msg import JointTrajectory

    from scara_sim.kinematics import Kinematics
    from scara_sim.params import RobotParams
    from scara_traj.path import PathConfig, make_reference
    from scara_traj.ros_convert import FRAME, JOINT_NAMES, dt_ns, sample_msg

    ref = make_reference(PathConfig(), Kinematics(RobotParams()))
    for n in (0, 1, ref.n_samples // 2, ref.n_samples - 1):
        stamp = 3_000_000_000 + n * 1_000_000
        ours = trajectory_point_cdr(0, FRAME, JOINT_NAMES, ref.q[n], ref.dq[n], ref.ddq[n],
                                    (), n * dt_ns(ref.dt))
        assert deserialize_message(with_stamp(ours, stamp), JointTrajectory) == sample_msg(
            ref, n, stamp)


def test_reading_after_a_message_of_the_same_length_but_other_counts():
    """joint_state_arrays reuses the last layout: messages alike in length, frame_id and
    names but not in their counts (2/0/2, 3/0/1, 4/0/0, 0/0/4 are all 76 bytes) in turn."""
    from rclpy.serialization import serialize_message

    for counts in ((2, 0, 2), (3, 0, 1), (4, 0, 0), (0, 0, 4), (2, 0, 2)):
        js = _msg(1, 2, "r", ["a"], *counts)
        data = serialize_message(js)
        got = joint_state_arrays(data)
        assert [len(g) for g in got] == list(counts)
        for g, want in zip(got, (js.position, js.velocity, js.effort)):
            assert np.array_equal(g, np.array(want, dtype=float))
