"""ROS-free check of what one run put on the cell's stream topics (the coordinator's core).

A run of N samples is exactly: N /joint_states and N /clock ticks stamped start + n dt in
order, N /reference samples with the same stamps, and N - 1 /joint_torque_cmd answers
(samples 0 .. N-2); /joint_states and commands carry the run id in header.frame_id. The
plant's held-state samples between runs (frame_id '') and its idle /clock ticks (the held
time: before the run's start, or the last sample's stamp again after it) are ignored.
Anything else (another
run's samples, a duplicate, a gap, a sample after the end) is a `ForeignMessageError`
naming the topic and what was wrong, so a run is never silently mixed with another's.
"""

from __future__ import annotations

from dataclasses import dataclass, field

JOINT_STATES, CLOCK, REFERENCE, COMMAND = ("/joint_states", "/clock", "/reference",
                                           "/joint_torque_cmd")
TAGGED = (JOINT_STATES, COMMAND)  # carry the run id in header.frame_id


class ForeignMessageError(ValueError):
    """A message on a stream topic that does not belong to the run."""


@dataclass
class RunRecord:
    """The validated messages of one run, per topic: (stamp_ns, cdr bytes) in order."""

    run_id: str
    start_ns: int
    dt_ns: int
    samples: int
    messages: dict[str, list[tuple[int, bytes]]] = field(default_factory=dict)
    ignored: int = 0

    def __post_init__(self) -> None:
        if self.samples < 2 or self.dt_ns <= 0:
            raise ValueError(f"a run needs at least 2 samples and dt > 0, got {self.samples}"
                             f" samples, dt {self.dt_ns} ns")
        self.messages = {t: [] for t in (JOINT_STATES, CLOCK, REFERENCE, COMMAND)}

    def expected(self, topic: str) -> int:
        return self.samples - 1 if topic == COMMAND else self.samples

    def add(self, topic: str, stamp_ns: int, frame_id: str, data: bytes) -> None:
        """Record one message; ForeignMessageError when it does not belong to the run."""
        got = self.messages[topic]
        if topic in TAGGED:
            if topic == JOINT_STATES and frame_id == "":
                self.ignored += 1  # the plant's held state between runs
                return
            if frame_id != self.run_id:
                raise ForeignMessageError(
                    f"{topic}: a message of run '{frame_id}' during run '{self.run_id}'")
        n = len(got)
        if topic == CLOCK and (stamp_ns < self.start_ns or (
                n == self.samples and stamp_ns == got[-1][0])):
            self.ignored += 1  # the plant's idle /clock (its held time)
            return
        if n >= self.expected(topic):
            raise ForeignMessageError(f"{topic}: message {n + 1} of a {self.samples}-sample "
                                      f"run (stamp {stamp_ns} ns): a duplicate or another "
                                      "publisher")
        want = self.start_ns + n * self.dt_ns
        if stamp_ns != want:
            raise ForeignMessageError(f"{topic}: sample {n} stamped {stamp_ns} ns, expected "
                                      f"{want} ns: a duplicate, a gap or another publisher")
        got.append((stamp_ns, data))

    def complete(self) -> bool:
        return all(len(m) == self.expected(t) for t, m in self.messages.items())

    def counts(self) -> str:
        return ", ".join(f"{t} {len(m)}/{self.expected(t)}" for t, m in self.messages.items())
