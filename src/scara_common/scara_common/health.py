"""A node's health, ROS-free: what the node reports on /diagnostics (issue 21, item 4).

`Health` accumulates what a node already knows (its state, the iteration, its step times,
late steps, refused messages, the last sample of an armed run, the controller's E_rms per
iteration and the learning supervisor's events) and `status(now)` turns it into a level,
a message and key values, the content of one diagnostic_msgs/DiagnosticStatus
(scara_common.diagnostics builds the message). Levels are DiagnosticStatus's bytes.

Faults, most severe first in the message:
- a stall (ERROR): a run is armed and no sample came for `stall_timeout` s;
- a stopped run (ERROR, `fault`), a stopped learning supervisor (ERROR);
- a divergence (WARN): E_rms (max over the joints) grew over the last 2 iterations;
- a learning supervisor event (WARN): rollback, raise_w, average (noilc);
- a refused foreign message (WARN), for `hold` s after the last one (the count stays).
"""

from __future__ import annotations

import math
import time
from collections import deque
from dataclasses import dataclass
from typing import Any, Callable, Iterable, Sequence

import numpy as np

OK, WARN, ERROR = 0, 1, 2  # diagnostic_msgs/DiagnosticStatus levels
HARDWARE_ID = "scara_cell"
STEP_WINDOW = 2000  # step times kept for the percentiles (the last run's, at 1 kHz: 2 s)


@dataclass(frozen=True)
class HealthStatus:
    name: str
    level: int
    message: str
    values: tuple[tuple[str, str], ...]


def _fmt(x: float) -> str:
    return f"{x:.1f}"


class Health:
    """The health of one node. `name`: "<node>: <what>"; `stall_timeout` [s]: longest wait
    for a sample while a run is armed; `hold` [s]: how long a refused message keeps WARN;
    `clock`: the time base of `sample`, `refused` and `status` (default perf_counter)."""

    def __init__(self, name: str, stall_timeout: float, hold: float = 10.0,
                 clock: Callable[[], float] = time.perf_counter) -> None:
        if not stall_timeout > 0:
            raise ValueError(f"stall_timeout must be positive, got {stall_timeout!r}")
        self.name = name
        self.stall_timeout = float(stall_timeout)
        self.hold = float(hold)
        self.clock = clock
        self.state = "starting"
        self.iteration = 0
        self.late_steps = 0
        self.steps_us: deque[float] = deque(maxlen=STEP_WINDOW)
        self.n_refused = 0
        self.last_refused = ""
        self._refused_at = -math.inf
        self.armed_since: float | None = None  # None: no run armed
        self.last_sample = -math.inf
        self.e_rms: list[float] = []  # [deg] max over the joints, per iteration
        self.events: list[dict[str, Any]] = []
        self.faults: list[str] = []  # ERROR reasons of the current run
        self.extra: dict[str, str] = {}

    # -- what the node reports ------------------------------------------------------------
    def arm(self, now: float | None = None) -> None:
        """A run is armed: samples are due from now on; the last run's faults are cleared."""
        self.armed_since = self.clock() if now is None else now
        self.last_sample = self.armed_since
        self.faults = []

    def disarm(self) -> None:
        self.armed_since = None

    def sample(self, now: float | None = None) -> None:
        self.last_sample = self.clock() if now is None else now

    def steps(self, durations_us: Iterable[float]) -> None:
        self.steps_us.extend(float(d) for d in durations_us)

    def refused(self, why: str, now: float | None = None) -> None:
        self.n_refused += 1
        self.last_refused = why
        self._refused_at = self.clock() if now is None else now

    def fault(self, why: str) -> None:
        """The node stopped its run (ERROR until the next `arm`)."""
        self.faults.append(why)

    def learnt(self, e_rms_deg: Sequence[float], events: Sequence[dict[str, Any]] = ()
               ) -> None:
        """One finished iteration: its E_rms per joint [deg], the supervisor's new events."""
        self.e_rms.append(float(max(e_rms_deg)))
        self.events = list(events)

    # -- what /diagnostics says -----------------------------------------------------------
    def converging(self) -> str:
        """'yes' (E_rms fell at the last iteration), 'no' (it grew) or 'unknown'."""
        if len(self.e_rms) < 2:
            return "unknown"
        return "yes" if self.e_rms[-1] < self.e_rms[-2] else "no"

    def problems(self, now: float) -> list[tuple[int, str]]:
        out: list[tuple[int, str]] = []
        if self.armed_since is not None and now - self.last_sample > self.stall_timeout:
            out.append((ERROR, f"stalled: no sample for {now - self.last_sample:.1f} s "
                        f"while a run is armed (timeout {self.stall_timeout:g} s)"))
        out += [(ERROR, f"run stopped: {why}") for why in self.faults]
        for ev in self.events:
            level = ERROR if ev.get("action") == "stop_learning" else WARN
            out.append((level, f"learning supervisor at iteration {ev.get('iteration')}: "
                        f"{ev.get('action')}: {ev.get('reason', '')}"))
        e = self.e_rms
        if len(e) >= 3 and e[-3] < e[-2] < e[-1]:
            out.append((WARN, "diverging: E_rms grew over 2 iterations (" + " -> ".join(
                f"{v:.3g}" for v in e[-3:]) + f" deg, iterations {len(e) - 2}-{len(e)})"))
        if now - self._refused_at <= self.hold:
            out.append((WARN, f"refused {self.n_refused} message(s); last: "
                        f"{self.last_refused}"))
        return sorted(out, key=lambda p: -p[0])

    def status(self, now: float | None = None) -> HealthStatus:
        now = self.clock() if now is None else now
        found = self.problems(now)
        level = found[0][0] if found else OK
        message = "; ".join(m for _, m in found) if found else "ok"
        steps = np.array(self.steps_us) if self.steps_us else np.zeros(1)
        values = {"state": self.state, "iteration": str(self.iteration),
                  "late_steps": str(self.late_steps),
                  "step_us_p50": _fmt(float(np.percentile(steps, 50))),
                  "step_us_p99": _fmt(float(np.percentile(steps, 99))),
                  "step_us_max": _fmt(float(steps.max())),
                  "refused_messages": str(self.n_refused)}
        if self.e_rms:
            values["e_rms_deg"] = f"{self.e_rms[-1]:.4g}"
            values["converging"] = self.converging()
        values.update(self.extra)
        return HealthStatus(self.name, level, message, tuple(values.items()))
