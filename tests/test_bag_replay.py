"""Replay core: reading a bag back in log-time order and its timing at a rate factor."""

from __future__ import annotations

import pytest

from scara_control.bag import BagWriter, QosInfo
from scara_control.replay import ReplayError, read_bag, wall_offsets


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
