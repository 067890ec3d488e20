"""When and where a benchmark ran: the `date` and `machine` every bench/results_*.json
carries, so that a doc quoting a time can say when and on what it was measured (issue 20)."""

from __future__ import annotations

import datetime
import os
import platform


def bench_stamp() -> dict[str, object]:
    """`date` (UTC, ISO 8601 to the second), `machine` (architecture, usable CPUs, OS
    kernel), `cpus`, `python` and the 1-minute load average at the call."""
    cpus = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    return {
        "date": datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ"),
        "machine": f"{platform.machine()}, {cpus} CPUs, {platform.platform()}",
        "cpus": cpus,
        "python": platform.python_version(),
        "load_average_1min_at_stamp": os.getloadavg()[0],
    }
