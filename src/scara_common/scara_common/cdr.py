"""The cell's per-step messages in CDR, read and written in place; ROS-free.

rclpy converts every message it takes or publishes between Python objects and C structs;
for the three 1 kHz messages of the lockstep path that conversion cost 11 us per take and
11 us per publish here (tests/test_cdr.py holds these functions to rclpy's own
serialization). Layout (XCDR1, little or big endian): a 4-byte encapsulation header, then
the fields, offsets counted from its end; a uint32 is 4-aligned, a float64 8-aligned (a
sequence's elements only when it has any); a string is a uint32 length including the NUL,
then its bytes.

    std_msgs/Header       int32 sec, uint32 nanosec, string frame_id
    sensor_msgs/JointState Header, string[] name, float64[] position, velocity, effort
    rosgraph_msgs/Clock   int32 sec, uint32 nanosec
    trajectory_msgs/JointTrajectory Header, string[] joint_names, JointTrajectoryPoint[]
"""

from __future__ import annotations

import struct
from functools import lru_cache
from typing import Sequence

import numpy as np

_LE = b"\x00\x01\x00\x00"  # encapsulation CDR_LE, options 0


def cdr_header(data: bytes) -> tuple[int, str]:
    """(stamp ns, frame_id) of a CDR message whose first field is a std_msgs/Header
    (JointState, JointTrajectory), without deserializing the rest."""
    order = "<" if data[1] == 1 else ">"
    sec, nsec, n = struct.unpack_from(order + "iII", data, 4)
    frame = bytes(data[16:16 + max(n - 1, 0)]).decode()
    return sec * 1_000_000_000 + nsec, frame


def cdr_time(data: bytes) -> int:
    """Nanoseconds of a CDR message whose first field is a Time (Clock)."""
    order = "<" if data[1] == 1 else ">"
    sec, nsec = struct.unpack_from(order + "iI", data, 4)
    return sec * 1_000_000_000 + nsec


def with_stamp(data: bytes, stamp_ns: int) -> bytes:
    """A CDR message whose first field is a Header (or a Time), restamped: the same bytes
    but for the stamp's eight."""
    order = "<" if data[1] == 1 else ">"
    sec, nsec = divmod(int(stamp_ns), 1_000_000_000)
    return bytes(data[:4]) + struct.pack(order + "iI", sec, nsec) + bytes(data[12:])


def joint_state_arrays(data: bytes) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(position, velocity, effort) of a CDR sensor_msgs/JointState."""
    order = "<" if data[1] == 1 else ">"
    body = memoryview(data)[4:]
    o = 8  # stamp
    (n,) = struct.unpack_from(order + "I", body, o)
    o += 4 + n
    o += -o % 4
    (count,) = struct.unpack_from(order + "I", body, o)
    o += 4
    for _ in range(count):
        o += -o % 4
        (n,) = struct.unpack_from(order + "I", body, o)
        o += 4 + n
    out = []
    for _ in range(3):
        o += -o % 4
        (n,) = struct.unpack_from(order + "I", body, o)
        o += 4
        o += -o % 8 if n else 0
        out.append(np.frombuffer(body, dtype=np.dtype(float).newbyteorder(order), count=n,
                                 offset=o).astype(float))
        o += 8 * n
    return out[0], out[1], out[2]


class _Out:
    """Little-endian CDR body being written, with its alignment offset."""

    def __init__(self) -> None:
        self.parts = [_LE]
        self.o = 0

    def put(self, raw: bytes) -> None:
        self.parts.append(raw)
        self.o += len(raw)

    def align(self, n: int) -> None:
        if self.o % n:
            self.put(b"\x00" * (-self.o % n))

    def uint32(self, n: int) -> None:
        self.align(4)
        self.put(struct.pack("<I", n))

    def time(self, ns: int) -> None:
        self.align(4)
        self.put(struct.pack("<iI", *divmod(int(ns), 1_000_000_000)))

    def string(self, text: str) -> None:
        raw = text.encode() + b"\x00"
        self.uint32(len(raw))
        self.put(raw)

    def strings(self, items: Sequence[str]) -> None:
        self.uint32(len(items))
        for text in items:
            self.string(text)

    def doubles(self, values: Sequence[float]) -> None:
        n = len(values)
        self.uint32(n)
        if n:
            self.align(8)
            self.put(struct.pack(f"<{n}d", *values))

    def bytes(self) -> bytes:
        return b"".join(self.parts)


@lru_cache(maxsize=64)
def _header_tail(frame_id: str, names: tuple[str, ...]) -> bytes:
    """frame_id and a name sequence as written from body offset 8 (after the stamp)."""
    out = _Out()
    out.o = 8
    out.parts = []
    out.string(frame_id)
    out.strings(names)
    return b"".join(out.parts)


def joint_state_cdr(stamp_ns: int, frame_id: str, names: Sequence[str],
                    position: Sequence[float], velocity: Sequence[float],
                    effort: Sequence[float]) -> bytes:
    """A sensor_msgs/JointState in CDR (little endian), padding zeroed."""
    out = _Out()
    out.time(stamp_ns)
    out.put(_header_tail(frame_id, tuple(names)))
    for values in (position, velocity, effort):
        out.doubles(values)
    return out.bytes()


def trajectory_point_cdr(stamp_ns: int, frame_id: str, names: Sequence[str],
                         positions: Sequence[float], velocities: Sequence[float],
                         accelerations: Sequence[float], effort: Sequence[float],
                         time_from_start_ns: int) -> bytes:
    """A trajectory_msgs/JointTrajectory of one point in CDR (little endian): Header,
    string[] joint_names, JointTrajectoryPoint[] points (float64[] positions, velocities,
    accelerations, effort; Duration time_from_start)."""
    out = _Out()
    out.time(stamp_ns)
    out.put(_header_tail(frame_id, tuple(names)))
    out.uint32(1)
    for values in (positions, velocities, accelerations, effort):
        out.doubles(values)
    out.time(time_from_start_ns)
    return out.bytes()


def clock_cdr(stamp_ns: int) -> bytes:
    """A rosgraph_msgs/Clock in CDR (little endian)."""
    sec, nsec = divmod(int(stamp_ns), 1_000_000_000)
    return _LE + struct.pack("<iI", sec, nsec)
