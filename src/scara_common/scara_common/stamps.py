"""Time stamps as integer nanoseconds: the one conversion between ROS 2 times
(builtin_interfaces Time / Duration: sec, nanosec), seconds and the project's int ns.
Plain Python (no ROS import): the CDR codec, the nodes and the bag tools share it."""

from __future__ import annotations

from typing import Any

NS_PER_S = 1_000_000_000


def join_ns(sec: int, nanosec: int) -> int:
    """(sec, nanosec) -> integer nanoseconds."""
    return int(sec) * NS_PER_S + int(nanosec)


def split_ns(ns: int) -> tuple[int, int]:
    """Integer nanoseconds -> (sec, nanosec), 0 <= nanosec < 1e9."""
    return divmod(int(ns), NS_PER_S)


def stamp_ns(t: Any) -> int:
    """builtin_interfaces Time (or Duration) -> integer nanoseconds."""
    return join_ns(t.sec, t.nanosec)


def seconds_ns(seconds: float) -> int:
    """A time in seconds (a sample time, a period) -> the nearest integer nanoseconds."""
    return int(round(seconds * 1e9))
