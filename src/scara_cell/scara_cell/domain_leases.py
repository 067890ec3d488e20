"""ROS domains for the tests, the fault drill and the benchmarks, from one setting.

SCARA_TEST_DOMAINS ('FIRST-LAST', default 40-99) names the domains they may use. Each user
of one takes a `lease_domain()`: an flock in this user's private claim directory (so
concurrent suites, drills and benchmarks never share one), refused while a cell of ours
claims the domain, while any RTPS port of it is bound on this machine (anyone's participant,
any RMW: a test's cell is loopback-only, so no other machine can reach it) and, when asked,
while its ROS graph shows a participant. `release()` frees it.
"""

from __future__ import annotations

import fcntl
import os
import random
from pathlib import Path
from typing import Mapping, Sequence

from scara_cell.domains import (DomainClaim, graph_nodes, open_private, private_dir,
                                   registry_dir)
from scara_cell.processes import CellLaunchError

TEST_DOMAINS_ENV = "SCARA_TEST_DOMAINS"
DEFAULT_TEST_DOMAINS = "40-99"


def test_domains(env: Mapping[str, str] | None = None) -> range:
    """The ROS domains that the tests, scripts/fault_drill.py and scripts/bench_ros.py may
    use: SCARA_TEST_DOMAINS, 'FIRST-LAST' or one number (default 40-99), within 0-232."""
    text = ((env if env is not None else os.environ).get(TEST_DOMAINS_ENV, "")
            or DEFAULT_TEST_DOMAINS).strip()
    first, _, last = text.partition("-")
    try:
        lo, hi = int(first), int(last or first)
    except ValueError:
        lo, hi = -1, -1
    if not 0 <= lo <= hi <= 232:
        raise CellLaunchError(f"{TEST_DOMAINS_ENV}={text!r} is not a range FIRST-LAST of "
                              "ROS domains within 0-232 (e.g. 40-99)")
    return range(lo, hi + 1)


def rtps_ports(domain: int) -> range:
    """The UDP ports of `domain` (RTPS: 7400 + 250 d .. + 249, every participant's discovery
    and data ports, any RMW)."""
    lo = 7400 + 250 * domain
    return range(lo, lo + 250)


def udp_table() -> dict[int, tuple[str, int]]:
    """socket inode -> (address, port) of every local UDP socket, from /proc/net/udp and
    udp6 (a table that cannot be read is left out)."""
    import ipaddress

    out: dict[int, tuple[str, int]] = {}
    for table, v6 in (("/proc/net/udp", False), ("/proc/net/udp6", True)):
        try:
            rows = Path(table).read_text().splitlines()[1:]
        except OSError:
            continue
        for row in rows:
            cols = row.split()
            addr, port = cols[1].rsplit(":", 1)
            raw = bytes.fromhex(addr)
            # the kernel prints each 32-bit word in host (little-endian) order
            raw = b"".join(raw[i:i + 4][::-1] for i in range(0, len(raw), 4))
            ip = ipaddress.IPv6Address(raw) if v6 else ipaddress.IPv4Address(raw)
            out[int(cols[9])] = (str(ip), int(port, 16))
    return out


def domain_ports_bound(domain: int) -> list[int]:
    """Local UDP ports of `domain`'s RTPS range bound now (anyone's participant, any RMW)."""
    ours = rtps_ports(domain)
    return sorted({port for _, port in udp_table().values() if port in ours})


class DomainLease:
    """One domain of test_domains() held (flock) by this process until release()."""

    def __init__(self, domain: int, fd: int) -> None:
        self.domain, self._fd = domain, fd

    def release(self) -> None:
        if self._fd >= 0:
            os.close(self._fd)
            self._fd = -1


def lease_domain(graph_wait: float = 0.0, avoid: Sequence[int] = ()) -> DomainLease:
    """A free domain of test_domains(), in random order: not held by another lease (of
    any suite, drill or benchmark of this user), not claimed by a live cell here, no RTPS
    port of it bound on this machine and, with `graph_wait` > 0, no participant seen on
    its ROS graph within that time; not one of `avoid`."""
    domains = test_domains()
    folder = private_dir(registry_dir())
    order = random.sample(list(domains), len(domains))
    for d in order:
        if d in avoid:
            continue
        fd = open_private(folder / f"lease_{d}.lock", os.O_RDWR | os.O_CREAT)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            continue
        claim = DomainClaim(d).read()
        if (DomainClaim.alive(claim) or domain_ports_bound(d)
                or (graph_wait > 0 and graph_nodes(d, graph_wait))):
            os.close(fd)
            continue
        return DomainLease(d, fd)
    raise CellLaunchError(f"no free ROS domain in {TEST_DOMAINS_ENV}="
                          f"{domains.start}-{domains.stop - 1}: each is held by another test "
                          "or has participants; widen the range")
