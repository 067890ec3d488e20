"""rosbag2-compliant MCAP bags written from serialized (CDR) messages; ROS-free.

A bag is a folder with `metadata.yaml` (rosbag2 bagfile information, version 9) and one
`<name>_0.mcap` file: profile "ros2", schemas `pkg/msg/Type` in "ros2msg" encoding (the .msg
text plus its dependencies, as rosbag2 writes them), channels with message encoding "cdr" and
metadata `offered_qos_profiles` (YAML) and `topic_type_hash`, chunk indexes, summary and
statistics records. Message definitions and type hashes come from the installed interface
packages (`share/<pkg>/msg/<Type>.msg` and `.json`).
"""

from __future__ import annotations

import json
import os
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml
from mcap.well_known import MessageEncoding, Profile, SchemaEncoding
from mcap.writer import CompressionType, Writer

PRIMITIVES = {"bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16",
              "uint16", "int32", "uint32", "int64", "uint64", "string", "wstring"}
SEPARATOR = "=" * 80
DURATION_INFINITE = {"sec": 9223372036, "nsec": 854775807}
DURATION_ZERO = {"sec": 0, "nsec": 0}


class BagError(ValueError):
    """A bag could not be written (unknown type, bad topic, use after close)."""


def share_dirs() -> list[Path]:
    """Where installed interface packages keep share/<pkg>/msg (AMENT_PREFIX_PATH, venv)."""
    out = [Path(p) / "share" for p in os.environ.get("AMENT_PREFIX_PATH", "").split(":") if p]
    out.append(Path(sys.prefix) / "share")
    return out


def _interface_file(type_name: str, suffix: str) -> Path:
    pkg, _, name = type_name.split("/")
    for d in share_dirs():
        p = d / pkg / "msg" / f"{name}{suffix}"
        if p.is_file():
            return p
    raise BagError(f"message definition of '{type_name}' not found (looked for "
                   f"share/{pkg}/msg/{name}{suffix})")


def _normalize(type_name: str) -> str:
    parts = type_name.split("/")
    if len(parts) == 2:
        return f"{parts[0]}/msg/{parts[1]}"
    if len(parts) == 3 and parts[1] == "msg":
        return type_name
    raise BagError(f"message type must be 'pkg/msg/Type', got '{type_name}'")


def _field_types(text: str, pkg: str) -> list[str]:
    """Nested message types used by a .msg text (as pkg/msg/Type)."""
    out: list[str] = []
    for line in text.splitlines():
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        typ = line.split()[0]
        if "=" in line[len(typ):]:
            continue  # constant
        base = typ.split("[", 1)[0].split("<=", 1)[0]
        if base in PRIMITIVES:
            continue
        if "/" in base:
            dep = _normalize(base)
        elif base == "Header":
            dep = "std_msgs/msg/Header"
        else:
            dep = f"{pkg}/msg/{base}"
        out.append(dep)
    return out


def message_definition(type_name: str) -> str:
    """The ros2msg schema text of `type_name`: its .msg, then each dependency once."""
    type_name = _normalize(type_name)
    main = _interface_file(type_name, ".msg").read_text()
    seen: list[str] = []
    todo = _field_types(main, type_name.split("/")[0])
    parts = [main.rstrip("\n")]
    while todo:
        dep = todo.pop(0)
        if dep in seen or dep == type_name:
            continue
        seen.append(dep)
        text = _interface_file(dep, ".msg").read_text()
        pkg, _, name = dep.split("/")
        parts.append(f"{SEPARATOR}\nMSG: {pkg}/{name}\n{text.rstrip(chr(10))}")
        todo += _field_types(text, pkg)
    return "\n".join(parts) + "\n"


def type_hash(type_name: str) -> str:
    """RIHS01 type description hash of `type_name` from its installed .json."""
    type_name = _normalize(type_name)
    doc = json.loads(_interface_file(type_name, ".json").read_text())
    for item in doc.get("type_hashes", []):
        if item.get("type_name") == type_name:
            return str(item["hash_string"])
    raise BagError(f"no type hash for '{type_name}'")


@dataclass(frozen=True)
class QosInfo:
    """The offered QoS of a topic, as rosbag2 records it."""

    history: str = "keep_last"  # keep_last | keep_all
    depth: int = 10
    reliability: str = "reliable"  # reliable | best_effort
    durability: str = "volatile"  # volatile | transient_local

    def as_dict(self) -> dict[str, Any]:
        return {"history": self.history, "depth": self.depth,
                "reliability": self.reliability, "durability": self.durability,
                "deadline": dict(DURATION_INFINITE), "lifespan": dict(DURATION_INFINITE),
                "liveliness": "automatic",
                "liveliness_lease_duration": dict(DURATION_INFINITE),
                "avoid_ros_namespace_conventions": False}


@dataclass
class _Topic:
    name: str
    type_name: str
    qos: QosInfo
    channel_id: int
    count: int = 0


@dataclass
class BagSummary:
    """What a closed bag holds (also written to metadata.yaml)."""

    path: Path
    counts: dict[str, int] = field(default_factory=dict)
    start_ns: int = 0
    end_ns: int = 0

    @property
    def message_count(self) -> int:
        return sum(self.counts.values())


class BagWriter:
    """Write one rosbag2 MCAP bag: add_topic(...) then write(topic, stamp_ns, cdr_bytes)."""

    def __init__(self, folder: str | Path, distro: str = "jazzy") -> None:
        self.folder = Path(folder)
        if self.folder.exists() and any(self.folder.iterdir()):
            raise BagError(f"bag folder {self.folder} exists and is not empty")
        self.folder.mkdir(parents=True, exist_ok=True)
        self.file_name = f"{self.folder.name}_0.mcap"
        self._stream = open(self.folder / self.file_name, "wb")
        self._writer = Writer(self._stream, compression=CompressionType.NONE)
        self._writer.start(profile=Profile.ROS2, library="scara_control.bag")
        self._topics: dict[str, _Topic] = {}
        self._schemas: dict[str, int] = {}
        self._start = 2 ** 63 - 1
        self._end = 0
        self._distro = distro
        self._closed = False

    def add_topic(self, name: str, type_name: str, qos: QosInfo | None = None) -> None:
        if self._closed:
            raise BagError("bag is closed")
        if not name.startswith("/"):
            raise BagError(f"topic name must be absolute, got '{name}'")
        if name in self._topics:
            return
        type_name = _normalize(type_name)
        qos = qos or QosInfo()
        if type_name not in self._schemas:
            self._schemas[type_name] = self._writer.register_schema(
                type_name, SchemaEncoding.ROS2, message_definition(type_name).encode())
        meta = {"offered_qos_profiles": yaml.safe_dump([qos.as_dict()], sort_keys=False),
                "topic_type_hash": type_hash(type_name)}
        cid = self._writer.register_channel(name, MessageEncoding.CDR,
                                            self._schemas[type_name], meta)
        self._topics[name] = _Topic(name, type_name, qos, cid)

    def write(self, topic: str, stamp_ns: int, data: bytes, publish_ns: int | None = None
              ) -> None:
        """Append one CDR-serialized message received at `stamp_ns` (log time)."""
        if self._closed:
            raise BagError("bag is closed")
        t = self._topics.get(topic)
        if t is None:
            raise BagError(f"topic '{topic}' was not added to the bag")
        self._writer.add_message(t.channel_id, int(stamp_ns), bytes(data),
                                 int(stamp_ns if publish_ns is None else publish_ns),
                                 sequence=t.count)
        t.count += 1
        self._start = min(self._start, int(stamp_ns))
        self._end = max(self._end, int(stamp_ns))

    def close(self) -> BagSummary:
        """Finish the MCAP (summary, statistics, indexes) and write metadata.yaml."""
        if self._closed:
            raise BagError("bag is closed")
        self._writer.finish()
        self._stream.close()
        self._closed = True
        counts = {t.name: t.count for t in self._topics.values()}
        total = sum(counts.values())
        start = self._start if total else 0
        duration = max(0, self._end - start) if total else 0
        info = {
            "version": 9,
            "storage_identifier": "mcap",
            "duration": {"nanoseconds": duration},
            "starting_time": {"nanoseconds_since_epoch": start},
            "message_count": total,
            "topics_with_message_count": [
                {"topic_metadata": {"name": t.name, "type": t.type_name,
                                    "serialization_format": "cdr",
                                    "offered_qos_profiles": [t.qos.as_dict()],
                                    "type_description_hash": type_hash(t.type_name)},
                 "message_count": t.count}
                for t in self._topics.values()],
            "compression_format": "",
            "compression_mode": "",
            "relative_file_paths": [self.file_name],
            "files": [{"path": self.file_name,
                       "starting_time": {"nanoseconds_since_epoch": start},
                       "duration": {"nanoseconds": duration},
                       "message_count": total}],
            "custom_data": None,
            "ros_distro": self._distro,
        }
        text = yaml.safe_dump({"rosbag2_bagfile_information": info}, sort_keys=False)
        (self.folder / "metadata.yaml").write_text(text)
        return BagSummary(self.folder, counts, start, self._end)

    def __enter__(self) -> "BagWriter":
        return self

    def __exit__(self, *exc: Any) -> None:
        if not self._closed:
            self.close()
