"""rosbag2 MCAP bags written from serialized (CDR) messages with the `mcap` writer; ROS-free.

A bag is a folder with `metadata.yaml` (rosbag2 bagfile information, version 9) and one
`.mcap` file: profile "ros2", schemas `pkg/msg/Type` in "ros2msg" encoding, channels with
message encoding "cdr" and metadata `offered_qos_profiles`, chunk indexes, summary and
statistics. Message definitions and RIHS01 type hashes come from rosbags' Jazzy typestore
(computed once per type), with the cell's own types (scara_interfaces/msg, the .msg files
of the built workspace on AMENT_PREFIX_PATH, else of the source tree) registered in it. The file is written by `mcap`'s own writer and metadata.yaml by
PyYAML: rosbags' writer, used before, took 57 ms per iteration's bag here (its YAML
emitter), this one ~8 ms; rosbags' reader stays the tests' independent reader.

A bag is written under `<parent>/.partial/<name>` and renamed to `<parent>/<name>` only
once its file and metadata are complete: a bag under its final name is always whole, and an
interrupted or failed write (Ctrl-C, a full disk) leaves no bag under that name.
"""

from __future__ import annotations

import os
import shutil
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any

import yaml
from mcap.writer import CompressionType, Writer
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

PARTIAL = ".partial"
_INFINITE = {"sec": 9223372036, "nsec": 854775807}  # rosbag2's "no deadline/lifespan"
_DUMPER = getattr(yaml, "CSafeDumper", yaml.SafeDumper)
INTERFACES = "scara_interfaces"  # the cell's interface package: its msg/*.msg


class BagError(ValueError):
    """A bag could not be written (unknown type, bad topic, existing folder, use after
    close)."""


@lru_cache(maxsize=1)
def typestore() -> Any:
    """rosbags' Jazzy typestore with the cell's interfaces."""
    store = get_typestore(Stores.ROS2_JAZZY)
    types: dict[str, Any] = {}
    for f in sorted(interface_dir().glob("*.msg")):
        types.update(get_types_from_msg(f.read_text(), f"{INTERFACES}/msg/{f.stem}"))
    store.register(types)
    return store


def interface_dir() -> Path:
    """share/scara_interfaces/msg of the first prefix on AMENT_PREFIX_PATH that has it
    (what the nodes' types were built from), else src/scara_interfaces/msg."""
    for prefix in filter(None, os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep)):
        d = Path(prefix) / "share" / INTERFACES / "msg"
        if d.is_dir():
            return d
    return Path(__file__).resolve().parents[2] / INTERFACES / "msg"


def normalize_type(type_name: str) -> str:
    parts = type_name.split("/")
    if len(parts) == 2:
        return f"{parts[0]}/msg/{parts[1]}"
    if len(parts) == 3 and parts[1] == "msg":
        return type_name
    raise BagError(f"message type must be 'pkg/msg/Type', got '{type_name}'")


def type_hash(type_name: str) -> str:
    """RIHS01 type description hash of `type_name` (rosbags' typestore)."""
    return _type_info(normalize_type(type_name))[1]


@lru_cache(maxsize=64)
def _type_info(name: str) -> tuple[str, str]:
    """(ros2msg definition with its dependencies, RIHS01 hash) of a normalized type."""
    if name not in typestore().fielddefs:
        raise BagError(f"message type '{name}' is not in the Jazzy typestore")
    msgdef, _ = typestore().generate_msgdef(name, ros_version=2)
    return msgdef, str(typestore().hash_rihs01(name))


def prepare(type_names: Any) -> None:
    """Load the typestore and the definitions of `type_names` now (about 0.15 s, once per
    process), not while the first bag is written."""
    for name in type_names:
        type_hash(name)


def _dump(doc: Any) -> str:
    return yaml.dump(doc, Dumper=_DUMPER, default_flow_style=False, sort_keys=False)


@dataclass(frozen=True)
class QosInfo:
    """The offered QoS of a topic, as rosbag2 records it."""

    history: str = "keep_last"  # keep_last | keep_all
    depth: int = 10
    reliability: str = "reliable"  # reliable | best_effort
    durability: str = "volatile"  # volatile | transient_local

    def to_dict(self) -> dict[str, Any]:
        """One entry of rosbag2's (version 9) `offered_qos_profiles`."""
        return {"history": self.history, "depth": self.depth,
                "reliability": self.reliability, "durability": self.durability,
                "deadline": dict(_INFINITE), "lifespan": dict(_INFINITE),
                "liveliness": "automatic", "liveliness_lease_duration": dict(_INFINITE),
                "avoid_ros_namespace_conventions": False}


@dataclass
class BagSummary:
    """What a closed bag holds."""

    path: Path
    counts: dict[str, int] = field(default_factory=dict)
    start_ns: int = 0
    end_ns: int = 0

    @property
    def message_count(self) -> int:
        return sum(self.counts.values())


class BagWriter:
    """Write one bag: add_topic(...) then write(topic, stamp_ns, cdr_bytes), then close()
    (or use as a context manager: an exception inside aborts and removes the partial bag)."""

    def __init__(self, folder: str | Path, custom_data: dict[str, str] | None = None) -> None:
        self.folder = Path(folder)
        if self.folder.exists() and (not self.folder.is_dir() or any(self.folder.iterdir())):
            raise BagError(f"bag folder {self.folder} exists and is not empty")
        self.tmp = self.folder.parent / PARTIAL / self.folder.name
        if self.tmp.exists():  # left by a crash: never a bag of ours
            shutil.rmtree(self.tmp)
        self.tmp.parent.mkdir(parents=True, exist_ok=True)
        self.tmp.mkdir()
        self._file = open(self.tmp / f"{self.folder.name}.mcap", "xb")
        self._writer = Writer(self._file, compression=CompressionType.NONE)
        self._writer.start(profile="ros2", library="scara_cell.bag (mcap writer)")
        self._custom = dict(custom_data or {})
        self._conns: dict[str, int] = {}
        self._topics: list[dict[str, Any]] = []
        self._schemas: dict[str, int] = {}
        self._counts: dict[str, int] = {}
        self._start = 2 ** 63 - 1
        self._end = 0
        self._closed = False

    def add_topic(self, name: str, type_name: str, qos: QosInfo | None = None) -> None:
        if self._closed:
            raise BagError("bag is closed")
        if not name.startswith("/"):
            raise BagError(f"topic name must be absolute, got '{name}'")
        if name in self._conns:
            return
        type_name = normalize_type(type_name)
        msgdef, digest = _type_info(type_name)
        if type_name not in self._schemas:
            self._schemas[type_name] = self._writer.register_schema(
                type_name, "ros2msg", msgdef.encode())
        profiles = [(qos or QosInfo()).to_dict()]
        self._conns[name] = self._writer.register_channel(
            name, "cdr", self._schemas[type_name],
            {"offered_qos_profiles": _dump(profiles).strip()})
        self._topics.append({"name": name, "type": type_name, "serialization_format": "cdr",
                             "offered_qos_profiles": profiles,
                             "type_description_hash": digest})
        self._counts[name] = 0

    def write(self, topic: str, stamp_ns: int, data: bytes) -> None:
        """Append one CDR-serialized message received at `stamp_ns` (log time)."""
        if self._closed:
            raise BagError("bag is closed")
        conn = self._conns.get(topic)
        if conn is None:
            raise BagError(f"topic '{topic}' was not added to the bag")
        stamp = int(stamp_ns)
        self._writer.add_message(conn, stamp, bytes(data), stamp, self._counts[topic])
        self._counts[topic] += 1
        self._start = min(self._start, stamp)
        self._end = max(self._end, stamp)

    def _metadata(self) -> str:
        """metadata.yaml: rosbag2 bagfile information, version 9."""
        total = sum(self._counts.values())
        start = self._start if total else 0
        duration = max(0, self._end - start) if total else 0
        mcap = f"{self.folder.name}.mcap"
        info = {
            "version": 9, "storage_identifier": "mcap", "relative_file_paths": [mcap],
            "duration": {"nanoseconds": duration},
            "starting_time": {"nanoseconds_since_epoch": start}, "message_count": total,
            "topics_with_message_count": [{"topic_metadata": t,
                                           "message_count": self._counts[t["name"]]}
                                          for t in self._topics],
            "compression_format": "", "compression_mode": "",
            "files": [{"path": mcap, "starting_time": {"nanoseconds_since_epoch": start},
                       "duration": {"nanoseconds": duration}, "message_count": total}],
            "custom_data": self._custom or None, "ros_distro": "jazzy"}
        return _dump({"rosbag2_bagfile_information": info})

    def close(self) -> BagSummary:
        """Finish the MCAP and metadata.yaml, flush them to disk, move the bag in place."""
        if self._closed:
            raise BagError("bag is closed")
        self._closed = True
        try:
            self._writer.finish()
            self._file.flush()
            os.fsync(self._file.fileno())
            self._file.close()
            meta = self.tmp / "metadata.yaml"
            with open(meta, "w") as fh:
                fh.write(self._metadata())
                fh.flush()
                os.fsync(fh.fileno())
            if self.folder.exists():
                self.folder.rmdir()  # empty (checked at construction)
            self.tmp.rename(self.folder)
        except BaseException:
            self._file.close()
            self._remove_partial()
            raise
        self._remove_partial()
        total = sum(self._counts.values())
        return BagSummary(self.folder, dict(self._counts), self._start if total else 0,
                          self._end)

    def abort(self) -> None:
        """Drop the partial bag; nothing is left under the final name."""
        if not self._closed:
            self._closed = True
            self._file.close()  # an MCAP without its summary: never renamed into place
        self._remove_partial()

    def _remove_partial(self) -> None:
        shutil.rmtree(self.tmp, ignore_errors=True)
        try:
            self.tmp.parent.rmdir()
        except OSError:
            pass  # not empty, or gone

    def __enter__(self) -> "BagWriter":
        return self

    def __exit__(self, exc_type: Any, *exc: Any) -> None:
        if exc_type is not None:
            self.abort()
        elif not self._closed:
            self.close()
