"""The coordinator's experiment action, ~/run_experiment (scara_interfaces/action/RunExperiment).

A running cell (coordinator `serve:=true`, scripts/start_cell.sh) takes experiments one after
another as goals, its processes staying up. One goal at a time: a goal that comes while one
is accepted or running is rejected, and the reason logged (an action's goal response carries
no text). Goals are rejected too when the coordinator is not active, and when their run
folder exists and is not empty.

A goal's `controller` and `overrides` ("key=value" as --set takes them) are applied the way
of managed nodes (`goal_params`): the coordinator writes the goal's params folder (the run
folder's params/: the cell's params with the goal's overrides.yaml, as the launcher writes
it), checks it with the launcher's preflight (scara_cell.preflight.check_params) and
refuses what a running cell cannot change: parameters of the trajectory (its path is fixed
while its nodes live), of the coordinator or the viewer (the cell's), and any override with
an external controller. A refused goal is aborted, status 'rejected' and result.reason
saying why, before any node changes. Otherwise plant and controller are cleaned up, their
live `params_dir` set to that folder, configured from it (their own declare() on its
values), the goal run; afterwards they are left unconfigured with `params_dir` '' (the next
goal configures them: from its own folder, or from their command line, the cell's params).
Between goals without overrides they stay configured (inactive) on the cell's params, so
such a goal starts at once.

Every goal received is kept (`log`: its content, when it came, accepted or why not;
rclpy tells nothing of the sender): a run's summary.json holds its own goal and the goals
refused while it ran.

The goal is run by the coordinator's own loop, not inside the executor: the execute callback
only awaits a future that the loop completes, so an experiment's service waits spin the
node as a single run's do. A cancel request stops the experiment at the next wait (within a
batch period), keeps the finished iterations (summary.json `interrupted`, as Ctrl-C does)
and ends the goal canceled.
"""

from __future__ import annotations

import math
import time
from pathlib import Path
from typing import Any

from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.task import Future

from scara_common.config import ParameterError
from scara_common.reports import errors_msg


class GoalCancelled(Exception):
    """The running goal's client asked to cancel it."""


class GoalRefused(Exception):
    """The goal asks what this running cell cannot do (its reason: one line)."""


FIXED_NODES = ("trajectory", "coordinator", "viewer")  # their values are the cell's


def goal_record(goal: Any) -> dict[str, Any]:
    """A goal's content, as summary.json keeps it."""
    return {"controller": goal.controller, "iterations": int(goal.iterations),
            "overrides": list(goal.overrides), "out_dir": goal.out_dir}


def goal_sets(goal: Any, cell_law: str) -> dict[str, Any]:
    """The goal's flat overrides (--set's parsing), with controller.name when it names
    another law than the cell's; ParameterError for a malformed or launcher-owned one."""
    from scara_control.config import check_controller_name
    from scara_control.overrides import parse_sets, route

    sets = parse_sets(list(goal.overrides))
    if goal.controller and goal.controller != cell_law:
        sets["controller.name"] = check_controller_name(goal.controller)
    route(sets)  # a name no node declares
    return sets


def goal_params(cell: Path, out: Path, sets: dict[str, Any], iterations: int, mode: str,
                external: bool = False) -> Path:
    """Write and check the goal's params folder out/params (the cell's params `cell` with
    `sets` over its overrides); ParameterError saying why a running cell refuses it."""
    from scara_cell.run_folder import check_params, write_params
    from scara_control.overrides import node_params

    if external:
        raise ParameterError("this cell's controller is external: a goal takes no overrides "
                             "or other law (restart the cell with --set)")
    if not str(cell) or str(cell) == ".":
        raise ParameterError("this cell's coordinator has no params_dir: a goal takes no "
                             "overrides")
    if (out / "params").exists():
        raise ParameterError(f"run folder {out} already has params/: a goal with overrides "
                             "writes its own")
    folder = write_params(out, cell, sets)
    for node in FIXED_NODES:
        mine, theirs = node_params(folder, node), node_params(cell, node)
        changed = sorted(k for k in {*mine, *theirs} if mine.get(k) != theirs.get(k))
        if changed:
            why = ("the path is fixed while the cell's nodes live" if node == "trajectory"
                   else "they are the cell's own")
            raise ParameterError(f"overrides of {', '.join(changed)} change /{node}'s "
                                 f"parameters, which a running cell cannot change ({why}): "
                                 "start a cell with --set instead")
    check_params(folder, iterations, mode)  # the launcher's preflight, one line
    return folder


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
        self.log: list[dict[str, Any]] = []  # every goal received (goal_record), in order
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
        self.log.append({"received": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
                         "goal": goal_record(goal), "accepted": not why,
                         **({"reason": why} if why else {})})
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
