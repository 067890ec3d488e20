"""scara_common.stamps: the one conversion between ROS times, seconds and integer ns, against
integer arithmetic written out (Python ints are exact)."""

from types import SimpleNamespace

import pytest

from scara_common.stamps import join_ns, seconds_ns, split_ns, stamp_ns


@pytest.mark.parametrize("sec, nanosec", [(0, 0), (0, 999_999_999), (1, 0), (1_734_480_000, 5),
                                          (2**31 - 1, 123_456_789)])
def test_join_and_split_are_inverse(sec: int, nanosec: int) -> None:
    ns = join_ns(sec, nanosec)
    assert ns == sec * 10**9 + nanosec
    assert split_ns(ns) == (sec, nanosec)
    assert stamp_ns(SimpleNamespace(sec=sec, nanosec=nanosec)) == ns  # a Time or Duration


def test_split_keeps_nanosec_in_range_below_zero() -> None:
    assert split_ns(-1) == (-1, 999_999_999)  # builtin_interfaces: nanosec in [0, 1e9)
    assert split_ns(-10**9) == (-1, 0)


@pytest.mark.parametrize("seconds, ns", [(1e-3, 1_000_000), (0.1, 100_000_000),
                                         (2.5e-4, 250_000), (3.0, 3_000_000_000),
                                         (1e-9 * 0.6, 1)])
def test_seconds_round_to_the_nearest_ns(seconds: float, ns: int) -> None:
    assert seconds_ns(seconds) == ns
