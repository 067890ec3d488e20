"""scripts/run_experiment.sh's side of the experiment action: one goal to a cell's coordinator.

The launcher starts the cell with a serving coordinator, then polls `ExperimentClient.step()`
between its own checks (a node that died, a stop signal): the client waits for
/coordinator/run_experiment, sends the goal, and returns the result when it comes. The
coordinator prints the progress lines and the table itself (the launcher shows its output).
"""

from __future__ import annotations

from typing import Any

ACTION = "coordinator/run_experiment"


class GoalRejected(RuntimeError):
    """The coordinator refused the goal (its log says why)."""


class ExperimentClient:
    def __init__(self, domain: int, iterations: int, out_dir: str, namespace: str = ""
                 ) -> None:
        """A client of `namespace`/coordinator/run_experiment on `domain`."""
        import rclpy
        from rclpy.action import ActionClient
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.signals import SignalHandlerOptions
        from scara_interfaces.action import RunExperiment

        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx, domain_id=domain,
                   signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node("run_experiment_client", context=self.ctx,
                                      enable_rosout=False, start_parameter_services=False)
        self.executor = SingleThreadedExecutor(context=self.ctx)
        self.executor.add_node(self.node)
        action = f"{namespace.rstrip('/')}/{ACTION.lstrip('/')}" if namespace else ACTION
        self.client = ActionClient(self.node, RunExperiment, action)
        self.goal = RunExperiment.Goal(iterations=iterations, out_dir=out_dir)
        self.sent: Any = None
        self.result_future: Any = None

    def step(self) -> Any:
        """One short wait; the action's result once it came, else None."""
        self.executor.spin_once(timeout_sec=0.05)
        if self.sent is None:
            if self.client.server_is_ready():
                self.sent = self.client.send_goal_async(self.goal)
            return None
        if self.result_future is None:
            if self.sent.done():
                handle = self.sent.result()
                if not handle.accepted:
                    raise GoalRejected("the coordinator rejected the goal")
                self.result_future = handle.get_result_async()
            return None
        return self.result_future.result().result if self.result_future.done() else None

    def close(self) -> None:
        try:
            self.client.destroy()
            self.node.destroy_node()
        finally:
            self.ctx.try_shutdown()
