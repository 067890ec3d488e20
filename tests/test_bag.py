"""The rosbag2 MCAP writer, read back by independent readers (rosbags, mcap); type hashes
against the installed interface packages' own .json type descriptions."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest
import yaml

from scara_cell.bag import PARTIAL, BagError, BagWriter, QosInfo, type_hash


INSTALL = Path(__file__).resolve().parents[1] / "ros_ws" / "install"


def installed_hash(type_name: str) -> str:
    """RIHS01 hash of `type_name` as its ROS interface package ships it (share/.../*.json:
    rosidl's; the cell's own from the workspace that scripts/build_ws.sh built)."""
    pkg, _, name = type_name.split("/")
    prefix = INSTALL / pkg if pkg == "scara_interfaces" else Path(sys.prefix)
    doc = json.loads((prefix / "share" / pkg / "msg" / f"{name}.json").read_text())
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
                                 "std_msgs/msg/Float64MultiArray",
                                 "scara_interfaces/msg/IterationErrors",
                                 "scara_interfaces/msg/RunReport"])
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


def _errors_msg(k: int):
    """An IterationErrors as the coordinator publishes it (values that need all 64 bits)."""
    from scara_interfaces.msg import IterationErrors

    m = IterationErrors(iteration=k, true_motion=True, dense_points=8)
    m.header.frame_id = f"5e55a0e1-{k}"
    m.header.stamp.sec, m.header.stamp.nanosec = 1, 250_000_000
    for i, name in enumerate(("e_max_deg", "e_ave_deg", "e_rms_deg", "ev_max_deg_s",
                              "e_true_max_deg", "e_true_rms_deg", "e_cont_max_deg",
                              "e_cont_rms_deg")):
        setattr(m, name, [(i + 1) / 3 + j * 1e-17 + 1e-3 / (j + 7) for j in range(4)])
    return m


def _plain(v):
    """A field value as a plain Python value (arrays as lists)."""
    return v.tolist() if hasattr(v, "tolist") else list(v) if hasattr(v, "__len__") and \
        not isinstance(v, str) else v


def test_iteration_errors_decode_with_the_bags_own_schema(tmp_path):
    """A bag's /iteration_errors (scara_interfaces) read by mcap_ros2 from the schema the
    file carries and by rosbags' AnyReader: every field as sent, bit for bit."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    from rclpy.serialization import serialize_message
    from rosbags.highlevel import AnyReader

    sent = _errors_msg(3)
    with BagWriter(tmp_path / "b") as w:
        w.add_topic("/iteration_errors", "scara_interfaces/msg/IterationErrors")
        w.write("/iteration_errors", 1_250_000_000, serialize_message(sent))
    want = {f: _plain(getattr(sent, f)) for f in sent.get_fields_and_field_types()
            if f != "header"}
    with open(tmp_path / "b" / "b.mcap", "rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        ((schema, _, _, got),) = list(reader.iter_decoded_messages())
    assert schema.name == "scara_interfaces/msg/IterationErrors"
    assert got.header.frame_id == "5e55a0e1-3"
    assert (got.header.stamp.sec, got.header.stamp.nanosec) == (1, 250_000_000)
    assert {f: _plain(getattr(got, f)) for f in want} == want
    with AnyReader([tmp_path / "b"]) as r:
        ((conn, _, raw),) = list(r.messages())
        m = r.deserialize(raw, conn.msgtype)
    assert conn.msgtype == "scara_interfaces/msg/IterationErrors"
    assert {f: _plain(getattr(m, f)) for f in want} == want
    assert m.header.frame_id == "5e55a0e1-3"
