"""ROS-free core of bag replay: read a rosbag2 MCAP bag and time its messages.

`read_bag` returns every message's topic, log time and CDR bytes (file order, which is log
time order for the coordinator's bags) and each topic's type and offered QoS;
`wall_offsets` maps log times to seconds after the start for a rate factor.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml
from mcap.reader import make_reader


class ReplayError(ValueError):
    """The bag cannot be replayed (missing, not MCAP, bad rate)."""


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


def find_mcap(folder: str | Path) -> Path:
    p = Path(folder)
    if p.is_file() and p.suffix == ".mcap":
        return p
    files = sorted(p.glob("*.mcap")) if p.is_dir() else []
    if not files:
        raise ReplayError(f"no .mcap file in bag {p}")
    return files[0]


def read_bag(folder: str | Path) -> BagContent:
    """All messages of the bag's MCAP file, sorted by log time (stable)."""
    path = find_mcap(folder)
    topics: dict[str, TopicInfo] = {}
    msgs: list[tuple[str, int, bytes]] = []
    with open(path, "rb") as f:
        reader = make_reader(f)
        for schema, channel, message in reader.iter_messages(log_time_order=True):
            if channel.topic not in topics:
                qos_text = channel.metadata.get("offered_qos_profiles", "")
                qos = yaml.safe_load(qos_text) if qos_text else []
                topics[channel.topic] = TopicInfo(channel.topic, schema.name if schema else "",
                                                  qos[0] if qos else {})
            msgs.append((channel.topic, message.log_time, bytes(message.data)))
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
