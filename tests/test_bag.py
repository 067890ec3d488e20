"""The rosbag2 MCAP writer, read back by independent readers (rosbags, mcap)."""

from __future__ import annotations

import pytest
import yaml

from scara_control.bag import BagError, BagWriter, QosInfo, message_definition, type_hash


def _messages():
    from builtin_interfaces.msg import Time
    from nav_msgs.msg import Path
    from rclpy.serialization import serialize_message
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import Float64MultiArray

    out = []
    for n in range(5):
        ns = 1_000_000_000 + n * 1_000_000
        out.append(("/clock", ns, serialize_message(Clock(clock=Time(sec=1,
                                                                    nanosec=n * 1_000_000)))))
        out.append(("/cmd", ns, serialize_message(Float64MultiArray(data=[n, 1.0, 2.0, 3.0]))))
    out.append(("/path", 1_000_000_000, serialize_message(Path())))
    return out


TOPICS = {"/clock": ("rosgraph_msgs/msg/Clock", QosInfo(depth=500)),
          "/cmd": ("std_msgs/msg/Float64MultiArray", QosInfo(depth=500)),
          "/path": ("nav_msgs/msg/Path", QosInfo(depth=1, durability="transient_local"))}


@pytest.fixture
def bag(tmp_path):
    folder = tmp_path / "bag"
    with BagWriter(folder) as w:
        for name, (typ, qos) in TOPICS.items():
            w.add_topic(name, typ, qos)
        for topic, ns, data in sorted(_messages(), key=lambda m: m[1]):
            w.write(topic, ns, data)
        summary = w.close()
    return folder, summary


def test_rosbags_reads_counts_types_times_and_qos(bag):
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore

    folder, summary = bag
    ts = get_typestore(Stores.ROS2_JAZZY)
    with Reader(folder) as r:
        conns = {c.topic: c for c in r.connections}
        assert {t: c.msgcount for t, c in conns.items()} == {"/clock": 5, "/cmd": 5,
                                                             "/path": 1}
        assert {t: c.msgtype for t, c in conns.items()} == {t: v[0] for t, v in TOPICS.items()}
        assert conns["/path"].ext.offered_qos_profiles[0].depth == 1
        assert conns["/path"].ext.offered_qos_profiles[0].durability.name == "TRANSIENT_LOCAL"
        assert conns["/clock"].digest == type_hash("rosgraph_msgs/msg/Clock")
        assert r.duration == 4_000_000 + 1
        clocks, cmds = [], []
        for c, t, raw in r.messages():
            m = ts.deserialize_cdr(raw, c.msgtype)
            if c.topic == "/clock":
                clocks.append((t, m.clock.sec * 10**9 + m.clock.nanosec))
            elif c.topic == "/cmd":
                cmds.append(list(m.data))
        assert all(t == stamp for t, stamp in clocks) and len(clocks) == 5
        assert cmds[3] == [3.0, 1.0, 2.0, 3.0]
    assert summary.message_count == 11


def test_mcap_profile_schemas_channels_and_summary(bag):
    from mcap.reader import make_reader

    folder, _ = bag
    with open(folder / "bag_0.mcap", "rb") as f:
        r = make_reader(f)
        assert r.get_header().profile == "ros2"
        s = r.get_summary()
        assert s.statistics.message_count == 11 and s.statistics.channel_count == 3
        assert {sc.name: sc.encoding for sc in s.schemas.values()} == {
            "rosgraph_msgs/msg/Clock": "ros2msg", "std_msgs/msg/Float64MultiArray": "ros2msg",
            "nav_msgs/msg/Path": "ros2msg"}
        for ch in s.channels.values():
            assert ch.message_encoding == "cdr"
            qos = yaml.safe_load(ch.metadata["offered_qos_profiles"])
            assert qos[0]["reliability"] == "reliable"
            assert ch.metadata["topic_type_hash"].startswith("RIHS01_")
        assert s.chunk_indexes


def test_metadata_yaml_is_rosbag2_v9(bag):
    folder, _ = bag
    info = yaml.safe_load((folder / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["version"] == 9 and info["storage_identifier"] == "mcap"
    assert info["relative_file_paths"] == ["bag_0.mcap"]
    assert info["message_count"] == 11 and info["files"][0]["message_count"] == 11
    assert info["starting_time"]["nanoseconds_since_epoch"] == 1_000_000_000
    counts = {t["topic_metadata"]["name"]: t["message_count"]
              for t in info["topics_with_message_count"]}
    assert counts == {"/clock": 5, "/cmd": 5, "/path": 1}


def test_message_definition_has_dependencies():
    text = message_definition("nav_msgs/msg/Path")
    for dep in ("MSG: std_msgs/Header", "MSG: geometry_msgs/PoseStamped",
                "MSG: geometry_msgs/Pose", "MSG: builtin_interfaces/Time"):
        assert dep in text
    assert text.count("MSG: std_msgs/Header") == 1


def test_rosbags_parses_our_schema_text():
    from rosbags.typesys import get_types_from_msg

    types = get_types_from_msg(message_definition("sensor_msgs/msg/JointState").split(
        "=" * 80)[0], "sensor_msgs/msg/JointState")
    assert "sensor_msgs/msg/JointState" in types


def test_errors(tmp_path):
    with pytest.raises(BagError, match="not found"):
        message_definition("nope_msgs/msg/Nothing")
    with pytest.raises(BagError, match="must be 'pkg/msg/Type'"):
        message_definition("JointState")
    w = BagWriter(tmp_path / "b")
    with pytest.raises(BagError, match="must be absolute"):
        w.add_topic("clock", "rosgraph_msgs/msg/Clock")
    with pytest.raises(BagError, match="was not added"):
        w.write("/x", 0, b"")
    w.close()
    with pytest.raises(BagError, match="bag is closed"):
        w.write("/x", 0, b"")
    with pytest.raises(BagError, match="exists and is not empty"):
        BagWriter(tmp_path / "b")
