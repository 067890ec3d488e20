"""A client of a running cell's experiment action on one ROS domain (`sweep.sh --engine ros`,
scara_study.sweep.ros_engine): one goal at a time, polled without blocking, so that one
process drives several cells (one rclpy context per domain).
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

ACTION = "/coordinator/run_experiment"


class GoalClient:
    """An rclpy action client of the cell on ROS_DOMAIN_ID `domain`, one goal at a time."""

    def __init__(self, domain: int) -> None:
        import rclpy
        from rclpy.action import ActionClient
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.signals import SignalHandlerOptions
        from scara_interfaces.action import RunExperiment

        self.domain, self.type = domain, RunExperiment
        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx, domain_id=domain,
                   signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node("sweep_client", context=self.ctx, enable_rosout=False,
                                      start_parameter_services=False)
        self.executor = SingleThreadedExecutor(context=self.ctx)
        self.executor.add_node(self.node)
        self.client = ActionClient(self.node, RunExperiment, ACTION)
        self.point: Any = None  # the caller's tag of the goal in flight (None: idle)
        self.sent: Any = None
        self.result: Any = None
        self.t0 = 0.0
        self.lost = False

    def send(self, tag: Any, controller: str, iterations: int, overrides: list[str],
             out_dir: Path) -> None:
        """Send one goal; `tag` marks the client busy until its result is taken."""
        goal = self.type.Goal(controller=controller, iterations=iterations,
                              overrides=overrides, out_dir=str(out_dir))
        self.point, self.result, self.t0 = tag, None, time.perf_counter()
        self.sent = self.client.send_goal_async(goal)

    def poll(self) -> Any:
        """The goal's result message once it came (None before); RuntimeError when the
        goal was not accepted."""
        self.executor.spin_once(timeout_sec=0.01)
        if self.result is None and self.sent is not None and self.sent.done():
            handle = self.sent.result()
            if not handle.accepted:
                raise RuntimeError(f"cell {self.domain} rejected the goal (its log says why)")
            self.result = handle.get_result_async()
        if self.result is not None and self.result.done():
            return self.result.result().result
        return None

    def close(self) -> None:
        try:
            self.client.destroy()  # before its context (else its participant's files stay)
            self.node.destroy_node()
        finally:
            self.ctx.try_shutdown()
