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

from scara_common.stamps import join_ns, split_ns

_LE = b"\x00\x01\x00\x00"  # encapsulation CDR_LE, options 0


def cdr_header(data: bytes) -> tuple[int, str]:
    """(stamp ns, frame_id) of a CDR message whose first field is a std_msgs/Header
    (JointState, JointTrajectory), without deserializing the rest."""
    order = "<" if data[1] == 1 else ">"
    sec, nsec, n = struct.unpack_from(order + "iII", data, 4)
    frame = bytes(data[16:16 + max(n - 1, 0)]).decode()
    return join_ns(sec, nsec), frame


def cdr_time(data: bytes) -> int:
    """Nanoseconds of a CDR message whose first field is a Time (Clock)."""
    order = "<" if data[1] == 1 else ">"
    sec, nsec = struct.unpack_from(order + "iI", data, 4)
    return join_ns(sec, nsec)


def with_stamp(data: bytes, stamp_ns: int) -> bytes:
    """A CDR message whose first field is a Header (or a Time), restamped: the same bytes
    but for the stamp's eight."""
    order = "<" if data[1] == 1 else ">"
    sec, nsec = split_ns(stamp_ns)
    return bytes(data[:4]) + struct.pack(order + "iI", sec, nsec) + bytes(data[12:])


def _js_layout(data: bytes) -> tuple[int, int, bytes, struct.Struct, tuple[int, int, int]]:
    """Where a JointState's numbers are: (length, end of the name block, the bytes from the
    frame_id length to there, a Struct reading the three counts and every double from
    there, the counts)."""
    order = "<" if data[1] == 1 else ">"
    o = 12  # absolute offsets: 4-byte encapsulation + the stamp
    (n,) = struct.unpack_from(order + "I", data, o)
    o += 4 + n
    o += -(o - 4) % 4
    (count,) = struct.unpack_from(order + "I", data, o)
    o += 4
    for _ in range(count):
        o += -(o - 4) % 4
        (n,) = struct.unpack_from(order + "I", data, o)
        o += 4 + n
    end = o
    fmt, counts = order, []
    for _ in range(3):
        pad = -(o - 4) % 4
        (n,) = struct.unpack_from(order + "I", data, o + pad)
        o += pad + 4
        pad8 = -(o - 4) % 8 if n else 0
        fmt += f"{pad}xI{pad8}x{n}d"
        o += pad8 + 8 * n
        counts.append(n)
    return len(data), end, bytes(data[12:end]), struct.Struct(fmt), (counts[0], counts[1],
                                                                       counts[2])


_LAYOUT: dict[int, tuple[int, int, bytes, struct.Struct, tuple[int, int, int]]] = {}


def joint_state_arrays(data: bytes) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(position, velocity, effort) of a CDR sensor_msgs/JointState. The layout of the last
    message of each byte order is kept and reused when the next one has the same frame_id,
    names and counts (one Struct call instead of a parse; the result never depends on it)."""
    lay = _LAYOUT.get(data[1])
    if lay is None or lay[0] != len(data) or data[12:lay[1]] != lay[2]:
        lay = _LAYOUT[data[1]] = _js_layout(data)
    vals = lay[3].unpack_from(data, lay[1])
    n_p, n_v, n_e = lay[4]
    if vals[0] != n_p or vals[1 + n_p] != n_v or vals[2 + n_p + n_v] != n_e:
        lay = _LAYOUT[data[1]] = _js_layout(data)  # same length and names, other counts
        vals = lay[3].unpack_from(data, lay[1])
        n_p, n_v, n_e = lay[4]
    return (np.array(vals[1:1 + n_p], dtype=float),
            np.array(vals[2 + n_p:2 + n_p + n_v], dtype=float),
            np.array(vals[3 + n_p + n_v:], dtype=float))


class CdrWriter:
    """A little-endian CDR message being written: each method aligns its field (classic
    CDR: to the field's primitive size, counted from the end of the encapsulation header)
    and appends it."""

    def __init__(self, at: int | None = None) -> None:
        """`at`: write a piece of a message's body from that offset (no encapsulation
        header; `bytes()` is then that piece alone)."""
        self.parts = [_LE] if at is None else []
        self.o = 0 if at is None else at

    def put(self, raw: bytes) -> None:
        self.parts.append(raw)
        self.o += len(raw)

    def align(self, n: int) -> None:
        if self.o % n:
            self.put(b"\x00" * (-self.o % n))

    def uint32(self, n: int) -> None:
        self.align(4)
        self.put(struct.pack("<I", n))

    def int32s(self, *values: int) -> None:
        self.align(4)
        self.put(struct.pack(f"<{len(values)}i", *values))

    def float32s(self, values: Sequence[float]) -> None:
        self.align(4)
        self.put(struct.pack(f"<{len(values)}f", *values))

    def float64s(self, values: Sequence[float]) -> None:
        """A fixed number of doubles (a struct's fields, no count)."""
        self.align(8)
        self.put(struct.pack(f"<{len(values)}d", *values))

    def boolean(self, value: bool) -> None:
        self.put(b"\x01" if value else b"\x00")

    def time(self, ns: int) -> None:
        self.align(4)
        self.put(struct.pack("<iI", *split_ns(ns)))

    def string(self, text: str) -> None:
        raw = text.encode() + b"\x00"
        self.uint32(len(raw))
        self.put(raw)

    def strings(self, items: Sequence[str]) -> None:
        self.uint32(len(items))
        for text in items:
            self.string(text)

    def doubles(self, values: Sequence[float]) -> None:
        """A float64 sequence: its count, then the values."""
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
    out = CdrWriter(at=8)
    out.string(frame_id)
    out.strings(names)
    return out.bytes()


def joint_state_cdr(stamp_ns: int, frame_id: str, names: Sequence[str],
                    position: Sequence[float], velocity: Sequence[float],
                    effort: Sequence[float]) -> bytes:
    """A sensor_msgs/JointState in CDR (little endian), padding zeroed."""
    head, numbers = _js_writer(frame_id, tuple(names), len(position), len(velocity),
                               len(effort))
    sec, nsec = split_ns(stamp_ns)
    return _LE + struct.pack("<iI", sec, nsec) + head + numbers.pack(
        len(position), *position, len(velocity), *velocity, len(effort), *effort)


@lru_cache(maxsize=64)
def _js_writer(frame_id: str, names: tuple[str, ...], n_p: int, n_v: int, n_e: int
               ) -> tuple[bytes, struct.Struct]:
    """frame_id and names as bytes, and a Struct for the counts and doubles after them."""
    head = _header_tail(frame_id, names)
    o, fmt = 8 + len(head), "<"
    for n in (n_p, n_v, n_e):
        pad4 = -o % 4
        pad8 = -(o + pad4 + 4) % 8 if n else 0
        fmt += f"{pad4}xI{pad8}x{n}d"
        o += pad4 + 4 + pad8 + 8 * n
    return head, struct.Struct(fmt)


def trajectory_point_cdr(stamp_ns: int, frame_id: str, names: Sequence[str],
                         positions: Sequence[float], velocities: Sequence[float],
                         accelerations: Sequence[float], effort: Sequence[float],
                         time_from_start_ns: int) -> bytes:
    """A trajectory_msgs/JointTrajectory of one point in CDR (little endian): Header,
    string[] joint_names, JointTrajectoryPoint[] points (float64[] positions, velocities,
    accelerations, effort; Duration time_from_start)."""
    out = CdrWriter()
    out.time(stamp_ns)
    out.put(_header_tail(frame_id, tuple(names)))
    out.uint32(1)
    for values in (positions, velocities, accelerations, effort):
        out.doubles(values)
    out.time(time_from_start_ns)
    return out.bytes()


def clock_cdr(stamp_ns: int) -> bytes:
    """A rosgraph_msgs/Clock in CDR (little endian)."""
    sec, nsec = split_ns(stamp_ns)
    return _LE + struct.pack("<iI", sec, nsec)
