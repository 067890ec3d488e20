"""The coordinator's experiment action, ~/run_experiment (scara_interfaces/action/RunExperiment).

A running cell (coordinator `serve:=true`, scripts/start_cell.sh) takes experiments one after
another as goals, its processes staying up. One goal at a time: a goal that comes while one
is accepted or running is rejected, and the reason logged (an action's goal response carries
no text). Goals are refused too when the coordinator is not active, when they name overrides
or another law than the cell's (the nodes read their configuration when they are configured,
from the params files they were started with: read-only parameters; restart the cell with
--set / --controller instead), and when their run folder exists and is not empty.

The goal is run by the coordinator's own loop, not inside the executor: the execute callback
only awaits a future that the loop completes, so an experiment's service waits spin the
node as a single run's do. A cancel request stops the experiment at the next wait (within a
batch period), keeps the finished iterations (summary.json `interrupted`, as Ctrl-C does)
and ends the goal canceled.
"""

from __future__ import annotations

import math

from pathlib import Path
from typing import Any

from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.task import Future

from scara_common.reports import errors_msg


class GoalCancelled(Exception):
    """The running goal's client asked to cancel it."""


class ExperimentServer:
    """~/run_experiment of `coord` (a coordinator_node.Coordinator)."""

    def __init__(self, coord: Any) -> None:
        from scara_interfaces.action import RunExperiment

        self.coord = coord
        self.action = RunExperiment
        self.busy = False
        self.pending: tuple[Any, Future] | None = None
        self.goal: Any = None  # the running goal's handle
        self.rejected: list[str] = []
        self.server = ActionServer(coord.node, RunExperiment, "~/run_experiment",
                                   execute_callback=self._execute,
                                   goal_callback=self._on_goal,
                                   cancel_callback=lambda handle: CancelResponse.ACCEPT)

    def refusal(self, goal: Any) -> str:
        """Why `goal` is refused ('' = accepted)."""
        coord = self.coord
        if self.busy:
            return (f"an experiment is running (iteration {coord.k} of "
                    f"{coord.iterations}): one goal at a time")
        state = coord.node.state()
        if state != "active":
            return f"/coordinator is {state}: goals need it active"
        if list(goal.overrides):
            return (f"overrides {list(goal.overrides)} need a reconfigured cell: the nodes "
                    "read their configuration from the params files they were started with "
                    "(read-only parameters); restart the cell with --set")
        name = coord.experiment.controller.name
        if goal.controller and goal.controller != name:
            return (f"controller '{goal.controller}' is not this cell's ('{name}'): the law "
                    "is read at configure from the controller's params; restart the cell "
                    "with --controller")
        if goal.iterations < 0:
            return f"iterations must be at least 1 (0: the cell's {coord.cfg.iterations})"
        if goal.out_dir:
            out = Path(goal.out_dir).expanduser()
            if out.exists() and (not out.is_dir() or any(
                    e.name not in ("params", "logs") for e in out.iterdir())):
                return f"run folder {out} exists and is not empty"
        return ""

    def _on_goal(self, goal: Any) -> GoalResponse:
        why = self.refusal(goal)
        if why:
            self.rejected.append(why)
            self.coord.node.get_logger().warn(f"goal rejected: {why}")
            return GoalResponse.REJECT
        self.busy = True  # from now: a second goal, even before this one runs, is refused
        return GoalResponse.ACCEPT

    async def _execute(self, handle: Any) -> Any:
        done = Future()
        self.pending = (handle, done)
        return await done

    def check_cancel(self) -> None:
        """GoalCancelled when the running goal's client asked to cancel it."""
        if self.goal is not None and self.goal.is_cancel_requested:
            raise GoalCancelled(f"cancelled during iteration {self.coord.k}"
                                if self.coord.k else "cancelled before the first iteration")

    def feedback(self, errs: Any, wall: float) -> None:
        """One finished iteration: its errors and timing."""
        coord, fb = self.coord, self.action.Feedback()
        fb.iteration, fb.iterations = int(errs.iteration), int(coord.iterations)
        fb.errors = errors_msg(errs, f"{coord.session}-{errs.iteration}")
        fb.wall_s = float(wall)
        t = coord.timing[-1]
        c, plant = t["controller"], t["plant"]
        fb.plant_mode = str(plant.get("mode", coord.mode))
        nan = {"p50": math.nan, "p99": math.nan, "max": math.nan}  # an external controller
        fb.law_p50_us = float(c.get("compute_us", nan)["p50"])
        period = c.get("period_us", nan)
        fb.period_p50_us = float(period["p50"])
        fb.period_p99_us = float(period["p99"])
        fb.period_max_us = float(period["max"])
        fb.late_periods = int(c.get("late_periods", 0))
        fb.late_steps = int(plant.get("late_steps", 0))
        self.goal.publish_feedback(fb)

    def poll(self) -> bool:
        """Run the goal waiting for the loop, if any; whether one ran."""
        if self.pending is None:
            return False
        handle, done = self.pending
        self.pending, self.goal = None, handle
        # (a stop signal propagates with self.goal set: the coordinator saves the
        # iterations done, as a single run does)
        status, reason = self.coord.run_goal(handle.request, self)
        self.goal = None
        result = self.result(status, reason)
        if status == "complete":
            handle.succeed()
        elif status == "interrupted" and handle.is_cancel_requested:
            handle.canceled()
        else:
            handle.abort()
        self.busy = False
        done.set_result(result)
        return True

    def result(self, status: str, reason: str) -> Any:
        coord, res = self.coord, self.action.Result()
        res.success, res.status, res.reason = status == "complete", status, reason
        res.run_folder = str(coord.out)
        res.iterations_done = len(coord.errors)
        res.errors = [errors_msg(e, f"{coord.session}-{e.iteration}") for e in coord.errors]
        summary = coord.out / "summary.json"
        res.summary_json = summary.read_text() if summary.is_file() else ""
        return res
