"""The rosbag2 MCAP writer, read back by independent readers (rosbags, mcap); type hashes
against the installed interface packages' own .json type descriptions."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest
import yaml

from scara_cell.bag import PARTIAL, BagError, BagWriter, QosInfo, type_hash


def installed_hash(type_name: str) -> str:
    """RIHS01 hash of `type_name` as its ROS interface package ships it (share/.../*.json)."""
    pkg, _, name = type_name.split("/")
    doc = json.loads((Path(sys.prefix) / "share" / pkg / "msg" / f"{name}.json").read_text())
    return next(t["hash_string"] for t in doc["type_hashes"] if t["type_name"] == type_name)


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
        assert conns["/clock"].digest == installed_hash("rosgraph_msgs/msg/Clock")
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
    with open(folder / "bag.mcap", "rb") as f:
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
        assert s.chunk_indexes


def test_metadata_yaml_is_rosbag2_v9(bag):
    folder, _ = bag
    info = yaml.safe_load((folder / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["version"] == 9 and info["storage_identifier"] == "mcap"
    assert info["relative_file_paths"] == ["bag.mcap"]
    assert info["message_count"] == 11 and info["files"][0]["message_count"] == 11
    assert info["starting_time"]["nanoseconds_since_epoch"] == 1_000_000_000
    counts = {t["topic_metadata"]["name"]: t["message_count"]
              for t in info["topics_with_message_count"]}
    assert counts == {"/clock": 5, "/cmd": 5, "/path": 1}


@pytest.mark.parametrize("typ", ["sensor_msgs/msg/JointState", "rosgraph_msgs/msg/Clock",
                                 "trajectory_msgs/msg/JointTrajectory", "nav_msgs/msg/Path",
                                 "std_msgs/msg/Float64MultiArray"])
def test_type_hashes_match_the_installed_interfaces(typ):
    assert type_hash(typ) == installed_hash(typ)


def test_schema_text_has_dependencies(bag):
    from mcap.reader import make_reader

    folder, _ = bag
    with open(folder / "bag.mcap", "rb") as f:
        schemas = {sc.name: sc.data.decode() for sc in make_reader(f).get_summary().schemas.values()}
    text = schemas["nav_msgs/msg/Path"]
    for dep in ("MSG: std_msgs/Header", "MSG: geometry_msgs/PoseStamped",
                "MSG: geometry_msgs/Pose", "MSG: builtin_interfaces/Time"):
        assert dep in text
    assert text.count("MSG: std_msgs/Header") == 1


def test_interrupted_write_leaves_no_bag(tmp_path):
    folder = tmp_path / "bags" / "iteration_01"
    with pytest.raises(RuntimeError, match="stop"):
        with BagWriter(folder) as w:
            w.add_topic("/clock", "rosgraph_msgs/msg/Clock")
            w.write("/clock", 1, b"\x00\x01\x00\x00" + bytes(8))
            assert (tmp_path / "bags" / PARTIAL / "iteration_01").is_dir()
            raise RuntimeError("stop")
    assert not folder.exists()
    assert sorted(p.name for p in (tmp_path / "bags").iterdir()) == []


def test_disk_full_on_close_leaves_no_bag(tmp_path, monkeypatch):
    import errno
    import os

    folder = tmp_path / "bags" / "iteration_02"
    w = BagWriter(folder)
    w.add_topic("/clock", "rosgraph_msgs/msg/Clock")

    def full(fd):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(os, "fsync", full)
    with pytest.raises(OSError, match="No space left"):
        w.close()
    assert not folder.exists() and not (tmp_path / "bags" / PARTIAL).exists()


def test_errors(tmp_path):
    with pytest.raises(BagError, match="'nope_msgs/msg/Nothing' is not in the Jazzy typestore"):
        type_hash("nope_msgs/msg/Nothing")
    with pytest.raises(BagError, match="must be 'pkg/msg/Type', got 'JointState'"):
        type_hash("JointState")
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
