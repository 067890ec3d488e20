"""Replay node: republish a recorded bag with its recorded timing (rate factor, loop).

Topics keep their recorded types and QoS (depth, reliability, durability); /clock is
republished as recorded, so sim-time subscribers see the recorded time line.
"""

from __future__ import annotations

import importlib
import time
from typing import Any

from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

from scara_cell.replay import ReplayError, read_bag, wall_offsets
from scara_common.config import ParameterError
from scara_common.ros_io import check_interrupted, run_node
from scara_common.ros_params import make_node


def get_message(type_name: str) -> Any:
    """The message class of 'pkg/msg/Type'."""
    pkg, _, name = type_name.split("/")
    return getattr(importlib.import_module(f"{pkg}.msg"), name)


def _qos(d: dict[str, Any]) -> QoSProfile:
    return QoSProfile(
        depth=int(d.get("depth", 10)) or 10,
        reliability=ReliabilityPolicy.BEST_EFFORT if d.get("reliability") == "best_effort"
        else ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if d.get("durability") ==
        "transient_local" else DurabilityPolicy.VOLATILE)


class ReplayNode:
    def __init__(self, context: Any) -> None:
        node, p = make_node("replay", context)
        self.node = node
        self.bag = p.declare_value("bag", "", "bag folder (metadata.yaml + .mcap)")
        self.rate = p.declare_value("rate", 1.0, "replay speed factor", 1e-3, 1e3)
        self.loop = p.declare_value("loop", False, "start again at the end")
        self.wait = p.declare_value("wait_subscribers", 0, "wait (at most 10 s) until this "
                                    "many subscriptions, summed over the topics, are "
                                    "matched", 0, 1000)
        p.check_unknown()
        if not self.bag:
            raise ParameterError("missing required parameter 'bag'")
        self.content = read_bag(self.bag)
        self.pubs = {}
        for t in self.content.topics.values():
            self.pubs[t.name] = node.create_publisher(get_message(t.type_name),
                                                      t.name.lstrip("/"), _qos(t.qos))

    def run(self) -> int:
        end = time.monotonic() + 10.0
        while self.wait and time.monotonic() < end and sum(
                p.get_subscription_count() for p in self.pubs.values()) < self.wait:
            check_interrupted()
            time.sleep(0.01)
        offsets = wall_offsets(self.content, self.rate)
        log = self.node.get_logger()
        while self.node.context.ok():
            start = time.monotonic()
            for (topic, _, data), due in zip(self.content.messages, offsets):
                while (delay := start + due - time.monotonic()) > 0:
                    check_interrupted()  # a pause in the recording: stay responsive
                    time.sleep(min(delay, 0.05))
                self.pubs[topic].publish(data)
            log.info(f"replayed {len(self.content.messages)} messages in "
                     f"{time.monotonic() - start:.3f} s")
            if not self.loop:
                break
        check_interrupted()
        time.sleep(0.5)  # let reliable readers fetch the last samples
        return 0


def main(args: list[str] | None = None) -> int:
    return run_node("replay", args, ReplayNode, lambda node: node.run(),
                    start_errors=(ReplayError, TypeError, ValueError))
