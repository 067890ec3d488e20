"""ROS-free core of bag replay: read a rosbag2 MCAP bag (rosbags' reader) and time it.

`read_bag` checks the bag before anything is replayed: metadata.yaml present and readable,
the MCAP file whole (its summary and indexes readable to the end), and every topic holding
exactly the message count its metadata claims. It returns every message's topic, log time
and CDR bytes in log-time order, and each topic's type and offered QoS; `wall_offsets` maps
log times to seconds after the start for a rate factor.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any


class ReplayError(ValueError):
    """The bag cannot be replayed (missing, truncated, mislabelled, bad rate)."""


@dataclass(frozen=True)
class TopicInfo:
    name: str
    type_name: str
    qos: dict[str, Any] = field(default_factory=dict)


@dataclass
class BagContent:
    topics: dict[str, TopicInfo]
    messages: list[tuple[str, int, bytes]]  # (topic, log time ns, cdr)

    @property
    def duration_ns(self) -> int:
        if not self.messages:
            return 0
        return self.messages[-1][1] - self.messages[0][1]


def _qos_dict(qos: Any) -> dict[str, Any]:
    return {"history": qos.history.name.lower(), "depth": int(qos.depth),
            "reliability": qos.reliability.name.lower(),
            "durability": qos.durability.name.lower()}


def read_bag(folder: str | Path) -> BagContent:
    """All messages of a checked bag, sorted by log time (stable); ReplayError if the bag
    is missing, truncated or its metadata disagrees with its file."""
    from rosbags.rosbag2 import Reader
    from rosbags.rosbag2.errors import ReaderError

    p = Path(folder)
    if not (p / "metadata.yaml").is_file():
        raise ReplayError(f"not a bag: {p} has no metadata.yaml")
    topics: dict[str, TopicInfo] = {}
    msgs: list[tuple[str, int, bytes]] = []
    try:
        with Reader(p) as reader:
            claimed = {c.topic: c.msgcount for c in reader.connections}
            for c in reader.connections:
                profiles = getattr(c.ext, "offered_qos_profiles", [])
                topics[c.topic] = TopicInfo(c.topic, c.msgtype,
                                            _qos_dict(profiles[0]) if profiles else {})
            for conn, stamp, data in reader.messages():
                msgs.append((conn.topic, int(stamp), bytes(data)))
    except (ReaderError, OSError, EOFError, KeyError, ValueError) as exc:
        raise ReplayError(f"bag {p} is unreadable (truncated or damaged?): "
                          f"{' '.join(str(exc).split())}") from exc
    found = Counter(t for t, _, _ in msgs)
    for topic, n in claimed.items():
        if found.get(topic, 0) != n:
            raise ReplayError(f"bag {p} is mislabelled: metadata.yaml claims {n} messages on "
                              f"{topic}, the file holds {found.get(topic, 0)}")
    msgs.sort(key=lambda m: m[1])
    return BagContent(topics, msgs)


def wall_offsets(content: BagContent, rate: float) -> list[float]:
    """Seconds after the replay start at which each message is due (rate 2 = twice as
    fast)."""
    if not rate > 0:
        raise ReplayError(f"rate must be positive, got {rate}")
    if not content.messages:
        return []
    t0 = content.messages[0][1]
    return [(ns - t0) / 1e9 / rate for _, ns, _ in content.messages]
