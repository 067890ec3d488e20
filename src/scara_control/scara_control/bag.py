"""rosbag2 MCAP bags written from serialized (CDR) messages with rosbags' writer; ROS-free.

A bag is a folder with `metadata.yaml` (rosbag2 bagfile information, version 9) and one
`.mcap` file: profile "ros2", schemas `pkg/msg/Type` in "ros2msg" encoding, channels with
message encoding "cdr" and metadata `offered_qos_profiles`, chunk indexes, summary and
statistics. Message definitions and RIHS01 type hashes come from rosbags' Jazzy typestore.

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

from rosbags.interfaces import (Qos, QosDurability, QosHistory, QosLiveliness,
                                QosReliability, QosTime)
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.rosbag2.errors import WriterError
from rosbags.typesys import Stores, get_typestore

PARTIAL = ".partial"
_INFINITE = QosTime(sec=9223372036, nsec=854775807)


class BagError(ValueError):
    """A bag could not be written (unknown type, bad topic, existing folder, use after
    close)."""


@lru_cache(maxsize=1)
def typestore() -> Any:
    return get_typestore(Stores.ROS2_JAZZY)


def normalize_type(type_name: str) -> str:
    parts = type_name.split("/")
    if len(parts) == 2:
        return f"{parts[0]}/msg/{parts[1]}"
    if len(parts) == 3 and parts[1] == "msg":
        return type_name
    raise BagError(f"message type must be 'pkg/msg/Type', got '{type_name}'")


def type_hash(type_name: str) -> str:
    """RIHS01 type description hash of `type_name` (rosbags' typestore)."""
    name = normalize_type(type_name)
    if name not in typestore().fielddefs:
        raise BagError(f"message type '{name}' is not in the Jazzy typestore")
    return str(typestore().hash_rihs01(name))


@dataclass(frozen=True)
class QosInfo:
    """The offered QoS of a topic, as rosbag2 records it."""

    history: str = "keep_last"  # keep_last | keep_all
    depth: int = 10
    reliability: str = "reliable"  # reliable | best_effort
    durability: str = "volatile"  # volatile | transient_local

    def to_rosbags(self) -> Qos:
        return Qos(history=QosHistory[self.history.upper()], depth=self.depth,
                   reliability=QosReliability[self.reliability.upper()],
                   durability=QosDurability[self.durability.upper()], deadline=_INFINITE,
                   lifespan=_INFINITE, liveliness=QosLiveliness.AUTOMATIC,
                   liveliness_lease_duration=_INFINITE, avoid_ros_namespace_conventions=False)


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
        self._writer = Writer(self.tmp, version=9, storage_plugin=StoragePlugin.MCAP)
        for key, value in (custom_data or {}).items():
            self._writer.set_custom_data(key, value)
        self._writer.open()
        self._conns: dict[str, Any] = {}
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
        type_hash(type_name)  # a clear error for an unknown type
        self._conns[name] = self._writer.add_connection(
            name, type_name, typestore=typestore(),
            offered_qos_profiles=[(qos or QosInfo()).to_rosbags()])
        self._counts[name] = 0

    def write(self, topic: str, stamp_ns: int, data: bytes) -> None:
        """Append one CDR-serialized message received at `stamp_ns` (log time)."""
        if self._closed:
            raise BagError("bag is closed")
        conn = self._conns.get(topic)
        if conn is None:
            raise BagError(f"topic '{topic}' was not added to the bag")
        self._writer.write(conn, int(stamp_ns), bytes(data))
        self._counts[topic] += 1
        self._start = min(self._start, int(stamp_ns))
        self._end = max(self._end, int(stamp_ns))

    def close(self) -> BagSummary:
        """Finish the MCAP and metadata.yaml, flush them to disk, move the bag in place."""
        if self._closed:
            raise BagError("bag is closed")
        self._closed = True
        try:
            self._writer.close()
            for f in self.tmp.iterdir():
                with open(f, "rb") as fh:
                    os.fsync(fh.fileno())
            if self.folder.exists():
                self.folder.rmdir()  # empty (checked at construction)
            self.tmp.rename(self.folder)
        except BaseException:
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
            try:
                self._writer.abort()
            except (WriterError, OSError):
                pass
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
