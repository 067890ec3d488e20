"""Replay core: reading a bag back in log-time order and its timing at a rate factor."""

from __future__ import annotations

import pytest

from scara_cell.bag import BagWriter, QosInfo
from scara_cell.replay import ReplayError, read_bag, wall_offsets


def _bag(folder):
    from rclpy.serialization import serialize_message
    from std_msgs.msg import Float64MultiArray

    with BagWriter(folder) as w:
        w.add_topic("/a", "std_msgs/msg/Float64MultiArray", QosInfo(depth=7))
        w.add_topic("/b", "std_msgs/msg/Float64MultiArray", QosInfo(durability="transient_local"))
        for n in range(4):
            w.write("/a" if n % 2 else "/b", 10**9 + n * 2_000_000,
                    serialize_message(Float64MultiArray(data=[float(n)])))
    return folder


def test_read_bag_order_types_and_qos(tmp_path):
    c = read_bag(_bag(tmp_path / "bag"))
    assert [t for t, _, _ in c.messages] == ["/b", "/a", "/b", "/a"]
    assert [ns for _, ns, _ in c.messages] == [10**9 + n * 2_000_000 for n in range(4)]
    assert c.topics["/a"].type_name == "std_msgs/msg/Float64MultiArray"
    assert c.topics["/a"].qos["depth"] == 7
    assert c.topics["/b"].qos["durability"] == "transient_local"
    assert c.duration_ns == 6_000_000


def test_wall_offsets_scale_with_rate(tmp_path):
    c = read_bag(_bag(tmp_path / "bag"))
    assert wall_offsets(c, 1.0) == pytest.approx([0.0, 0.002, 0.004, 0.006])
    assert wall_offsets(c, 2.0) == pytest.approx([0.0, 0.001, 0.002, 0.003])
    with pytest.raises(ReplayError, match="rate must be positive, got 0"):
        wall_offsets(c, 0)


def test_missing_bag(tmp_path):
    with pytest.raises(ReplayError, match=r"not a bag: .* has no metadata.yaml"):
        read_bag(tmp_path)


def test_truncated_bag_is_refused(tmp_path):
    bag = _bag(tmp_path / "bag")
    mcap = bag / "bag.mcap"
    data = mcap.read_bytes()
    mcap.write_bytes(data[: len(data) // 2])
    with pytest.raises(ReplayError, match=r"is unreadable \(truncated or damaged\?\)"):
        read_bag(bag)


def test_mislabelled_bag_is_refused(tmp_path):
    import yaml

    bag = _bag(tmp_path / "bag")
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())
    info = meta["rosbag2_bagfile_information"]
    info["topics_with_message_count"][0]["message_count"] += 5
    info["message_count"] += 5
    (bag / "metadata.yaml").write_text(yaml.safe_dump(meta))
    with pytest.raises(ReplayError, match=r"mislabelled: metadata.yaml claims 7 messages on "
                       r"/a, the file holds 2"):
        read_bag(bag)


# -- bags checked against their content (issue 19, item 8) --------------------------------
def _iteration_bag(folder, k, start_ns, session="5e55a0e1", custom=None, old=False,
                   errors_run=None, errors_k=None):
    """A bag laid out as the coordinator's: 3 /joint_states of run '<session>-<k>', one
    /iteration_errors at the end (scara_interfaces/msg/IterationErrors of iteration
    `errors_k` (k) and run `errors_run`; `old`: a Float64MultiArray [k, ...] as before)."""
    from rclpy.serialization import serialize_message
    from scara_interfaces.msg import IterationErrors
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

    with BagWriter(folder, custom) as w:
        w.add_topic("/joint_states", "sensor_msgs/msg/JointState")
        w.add_topic("/iteration_errors", "std_msgs/msg/Float64MultiArray" if old else
                    "scara_interfaces/msg/IterationErrors")
        for n in range(3):
            m = JointState(position=[0.1 * n] * 4)
            m.header.frame_id = f"{session}-{k}"
            m.header.stamp.nanosec = start_ns + n * 1_000_000
            w.write("/joint_states", start_ns + n * 1_000_000, serialize_message(m))
        if old:
            err = Float64MultiArray(data=[float(k)] + [1e-3] * 8)
        else:
            err = IterationErrors(iteration=k if errors_k is None else errors_k,
                                  e_max_deg=[1e-3] * 4, e_rms_deg=[1e-3] * 4)
            err.header.frame_id = errors_run or f"{session}-{k}"
            err.header.stamp.nanosec = start_ns + 2_000_000
        w.write("/iteration_errors", start_ns + 2_000_000, serialize_message(err))
    return folder


def test_a_bag_of_the_old_float64_errors_still_reads(tmp_path):
    """Bags written before IterationErrors: the iteration is the array's first value."""
    bag = _iteration_bag(tmp_path / "iteration_05", 5, 10**9, old=True)
    c = read_bag(bag)
    assert (c.iteration, c.run_id) == (5, "5e55a0e1-5")
    assert c.topics["/iteration_errors"].type_name == "std_msgs/msg/Float64MultiArray"
    b6 = _iteration_bag(tmp_path / "iteration_06", 5, 10**9, old=True)
    with pytest.raises(ReplayError, match=r"iteration_06 is mislabelled: its folder name says "
                       r"iteration 6, its /iteration_errors message iteration 5$"):
        read_bag(b6)


def test_iteration_errors_carry_the_iteration_and_the_run(tmp_path):
    """IterationErrors' `iteration` and header.frame_id (the run id) are checked against
    the bag's labels and the other messages' run."""
    c = read_bag(_iteration_bag(tmp_path / "iteration_02", 2, 10**9))
    assert (c.iteration, c.run_id) == (2, "5e55a0e1-2")
    assert c.topics["/iteration_errors"].type_name == "scara_interfaces/msg/IterationErrors"
    bag = _iteration_bag(tmp_path / "iteration_03", 3, 10**9, errors_k=4)
    with pytest.raises(ReplayError, match=r"iteration_03 is mislabelled: its folder name says "
                       r"iteration 3, its /iteration_errors message iteration 4$"):
        read_bag(bag)
    bag = _iteration_bag(tmp_path / "iteration_04", 4, 10**9, errors_run="5e55a0e1-9")
    with pytest.raises(ReplayError, match=r"iteration_04 is damaged: it mixes the runs "
                       r"5e55a0e1-4, 5e55a0e1-9$"):
        read_bag(bag)
    bag = _iteration_bag(tmp_path / "iteration_07", 7, 10**9, errors_k=0)
    with pytest.raises(ReplayError, match=r"iteration_07 is damaged: ValueError: /iteration_errors says "
                       r"iteration 0, not an iteration$"):
        read_bag(bag)


def _edit_metadata(bag, fn):
    import yaml

    doc = yaml.safe_load((bag / "metadata.yaml").read_text())
    fn(doc["rosbag2_bagfile_information"])
    (bag / "metadata.yaml").write_text(yaml.safe_dump(doc, sort_keys=False))


def test_read_bag_equals_rosbags_reader(tmp_path):
    """mcap's reader (read_bag) and rosbags' reader give the same messages and iteration."""
    from rosbags.rosbag2 import Reader

    bag = _iteration_bag(tmp_path / "iteration_04", 4, 10**9, custom={"iteration": "4"})
    c = read_bag(bag)
    with Reader(bag) as r:
        want = [(con.topic, t, bytes(d)) for con, t, d in r.messages()]
    assert c.messages == sorted(want, key=lambda m: m[1])
    assert (c.iteration, c.run_id) == (4, "5e55a0e1-4")


@pytest.mark.parametrize("cut", [0, 8, 9, 100, "half", -1])
def test_every_truncation_is_one_line(tmp_path, cut):
    bag = _iteration_bag(tmp_path / "iteration_01", 1, 10**9)
    mcap = bag / "iteration_01.mcap"
    data = mcap.read_bytes()
    n = {"half": len(data) // 2, -1: len(data) - 1}.get(cut, cut)
    mcap.write_bytes(data[:n])
    with pytest.raises(ReplayError, match=r"is unreadable \(truncated or damaged\?\): "
                       r"[A-Za-z]+: \S") as err:
        read_bag(bag)
    assert "\n" not in str(err.value)


EDITS = {
    "total": (lambda i: i.update(message_count=9999),
              "claims a total of 9999 messages, the file's summary 4 messages"),
    "duration": (lambda i: i["duration"].update(nanoseconds=123),
                 "claims a duration of 123 ns, the file's summary 2000000 ns"),
    "start": (lambda i: i["starting_time"].update(nanoseconds_since_epoch=5),
              "claims a starting time of 5 ns, the file's summary 1000000000 ns"),
    "file_entry": (lambda i: i["files"][0].update(message_count=3),
                   "claims the file entry's message count 3, its totals 4"),
    "type": (lambda i: i["topics_with_message_count"][0]["topic_metadata"].update(
        type="std_msgs/msg/String"), "claims the type of /joint_states is std_msgs/msg/"
        "String, the file's schema sensor_msgs/msg/JointState"),
    "custom_iteration": (lambda i: i.update(custom_data={"iteration": "3"}),
                         "its folder name says iteration 2, metadata.yaml's custom_data "
                         "iteration 3"),
    "custom_run": (lambda i: i.update(custom_data={"run_id": "5e55a0e1-3"}),
                   "custom_data says run '5e55a0e1-3', its messages carry run "
                   "'5e55a0e1-2'"),
}


@pytest.mark.parametrize("edit", EDITS)
def test_metadata_edits_are_refused(tmp_path, edit):
    bag = _iteration_bag(tmp_path / "iteration_02", 2, 10**9)
    fn, message = EDITS[edit]
    _edit_metadata(bag, fn)
    with pytest.raises(ReplayError, match=r"iteration_02 is mislabelled: "):
        read_bag(bag)
    with pytest.raises(ReplayError) as err:
        read_bag(bag)
    assert str(err.value).endswith(message)


def test_another_iterations_file_under_its_name_is_refused(tmp_path):
    """Iteration 3's .mcap as iteration 2's, with 2's metadata.yaml and with 3's (renamed)."""
    import shutil

    b2 = _iteration_bag(tmp_path / "iteration_02", 2, 10**9)
    b3 = _iteration_bag(tmp_path / "iteration_03", 3, 10**9)  # same times and counts
    shutil.copy(b3 / "iteration_03.mcap", b2 / "iteration_02.mcap")
    with pytest.raises(ReplayError, match=r"iteration_02 is mislabelled: its folder name says "
                       r"iteration 2, its /iteration_errors message iteration 3$"):
        read_bag(b2)
    shutil.rmtree(b2)
    shutil.copytree(b3, b2)  # the whole folder renamed
    with pytest.raises(ReplayError, match=r"its folder name says iteration 2, metadata.yaml's "
                       r"file name iteration 3$"):
        read_bag(b2)


def test_replay_command_refuses_an_8_byte_bag_in_one_line(tmp_path):
    import os
    import subprocess
    import sys

    bag = _iteration_bag(tmp_path / "iteration_01", 1, 10**9)
    (bag / "iteration_01.mcap").write_bytes((bag / "iteration_01.mcap").read_bytes()[:8])
    r = subprocess.run([sys.executable, "-m", "scara_cell.cell", "replay", str(bag)],
                       capture_output=True, text=True, timeout=60,
                       env={**os.environ, "ROS_DOMAIN_ID": "0"})
    assert r.returncode == 2 and r.stdout == ""
    assert r.stderr.splitlines() == [f"[replay] error: bag {bag} is unreadable (truncated or "
                                     "damaged?): EndOfFile: the file ends inside a record"]


def test_edited_summary_section_is_refused(tmp_path):
    """The summary's channel records (QoS) lie outside the chunks' CRCs: the footer's CRC."""
    bag = _iteration_bag(tmp_path / "iteration_01", 1, 10**9)
    mcap = bag / "iteration_01.mcap"
    data = mcap.read_bytes()
    at = data.rindex(b"durability: volatile")
    mcap.write_bytes(data[:at] + b"durability: volatilE" + data[at + 20:])
    with pytest.raises(ReplayError, match=r"unreadable \(truncated or damaged\?\): ValueError: "
                       r"the summary section's CRC does not match the footer's$"):
        read_bag(bag)
