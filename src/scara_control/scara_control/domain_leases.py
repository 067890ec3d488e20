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

from scara_control.domains import (DomainClaim, graph_nodes, open_private, private_dir,
                                   registry_dir)
from scara_control.processes import CellLaunchError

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


def domain_ports_bound(domain: int) -> list[int]:
    """Local UDP ports of `domain`'s RTPS range (7400 + 250 d .. + 249, the participants'
    discovery and data ports of any RMW on this machine, any user) bound now, from
    /proc/net/udp and udp6."""
    lo = 7400 + 250 * domain
    ports: set[int] = set()
    for table in ("/proc/net/udp", "/proc/net/udp6"):
        try:
            rows = Path(table).read_text().splitlines()[1:]
        except OSError:
            continue
        for row in rows:
            port = int(row.split()[1].rsplit(":", 1)[1], 16)
            if lo <= port < lo + 250:
                ports.add(port)
    return sorted(ports)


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
