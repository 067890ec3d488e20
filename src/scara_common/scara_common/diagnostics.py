"""ROS adapter of scara_common.health: a node's health on `diagnostics` at about 1 Hz.

One diagnostic_msgs/DiagnosticArray a second (a steady-clock timer: it ticks while the node
idles and whatever the ROS time does), holding one DiagnosticStatus: name "<node>: <what>",
hardware_id "scara_cell", the level and message of `Health.status`, its key values. The
timer runs where the node's other timers run (LeanLoop's executor turn, at least every
20 ms of a run; a node busy in one long callback, a bag being written, skips a tick).
"""

from __future__ import annotations

import time
from typing import Any, Callable

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.clock import Clock, ClockType
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from scara_common.health import HARDWARE_ID, Health, HealthStatus

DIAGNOSTICS_TOPIC = "diagnostics"
PERIOD = 1.0  # [s]
# [s] plant and controller: a run armed and no sample for this long is a stall (a lockstep
# sample takes well under a millisecond; the coordinator uses its run_timeout)
STALL_TIMEOUT = 2.0
# as diagnostic_updater publishes: reliable, volatile, depth 10
DIAGNOSTICS_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                             reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.VOLATILE)


def diagnostic_array(status: HealthStatus, stamp_ns: int) -> DiagnosticArray:
    msg = DiagnosticArray()
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp_ns, 1_000_000_000)
    msg.status = [DiagnosticStatus(level=bytes([status.level]), name=status.name,
                                   message=status.message, hardware_id=HARDWARE_ID,
                                   values=[KeyValue(key=k, value=v)
                                           for k, v in status.values])]
    return msg


class Diagnostics:
    """Publishes `health` of `node` every PERIOD s; `refresh()` first copies the node's
    current state into it (cheap, once a second)."""

    def __init__(self, node: Any, health: Health,
                 refresh: Callable[[], None] | None = None, period: float = PERIOD) -> None:
        self.health = health
        self.refresh = refresh
        self.pub = node.create_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC, DIAGNOSTICS_QOS)
        self.timer = node.create_timer(period, self.publish,
                                       clock=Clock(clock_type=ClockType.STEADY_TIME))

    def publish(self) -> None:
        if self.refresh is not None:
            self.refresh()
        self.pub.publish(diagnostic_array(self.health.status(), time.time_ns()))
