"""Managed (lifecycle) nodes of the cell, and the coordinator's client of their services.

`ManagedNode` is an rclpy LifecycleNode (the states and services of ros2_control's and
Nav2's managed nodes: unconfigured -> configure -> inactive -> activate -> active, and back
through deactivate and cleanup). Its transitions call the owner's `configure`, `activate`,
`deactivate`, `cleanup` (each returns None on success or the reason it refuses: then the
transition fails, the state stays and the reason is logged). A ChangeState request for a
transition the current state does not offer fails (success false) and logs why, where rclpy
would raise inside the service callback. `refusal(what)` words a request refused in the
wrong state. `LifecycleClient` is the coordinator's caller of another node's GetState and
ChangeState (`ros2 lifecycle get/set` do the same).
"""

from __future__ import annotations

import traceback

from typing import Any, Callable

from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState, GetAvailableTransitions, GetState
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn

OK = TransitionCallbackReturn.SUCCESS
FAILED = TransitionCallbackReturn.FAILURE
TRANSITIONS = {"configure": Transition.TRANSITION_CONFIGURE,
               "activate": Transition.TRANSITION_ACTIVATE,
               "deactivate": Transition.TRANSITION_DEACTIVATE,
               "cleanup": Transition.TRANSITION_CLEANUP}
# the transition that leads from a stable state towards another one
STEP = {("unconfigured", "inactive"): "configure", ("unconfigured", "active"): "configure",
        ("inactive", "active"): "activate", ("inactive", "unconfigured"): "cleanup",
        ("active", "inactive"): "deactivate", ("active", "unconfigured"): "deactivate"}


class ManagedNode(LifecycleNode):
    """A lifecycle node whose transitions are its owner's (set `owner` after building)."""

    def __init__(self, name: str, context: Any, args: list[str] | None = None) -> None:
        super().__init__(name, context=context, cli_args=args,
                         automatically_declare_parameters_from_overrides=True)
        self.owner: Any = None
        self.last_refusal = ""
        self.transition_error = None  # the exception a transition raised (a bug)
        self._srv: dict[Any, Any] = {}
        for srv in self.services:
            if srv.srv_type in (ChangeState, GetState, GetAvailableTransitions):
                self._srv.setdefault(srv.srv_type, srv)  # (the transition graph comes last)
        change = self._srv[ChangeState]
        change.callback = self._checked(change.callback)

    # -- state ------------------------------------------------------------------------
    def state(self) -> str:
        """The current state's label (what ~/get_state answers)."""
        srv = self._srv[GetState]
        return srv.callback(GetState.Request(), GetState.Response()).current_state.label

    def available(self) -> list[tuple[int, str]]:
        srv = self._srv[GetAvailableTransitions]
        res = srv.callback(GetAvailableTransitions.Request(),
                           GetAvailableTransitions.Response())
        return [(t.transition.id, t.transition.label) for t in res.available_transitions]

    def refusal(self, what: str, needs: str = "active") -> str:
        """Why `what` is refused in the current state (None-free: call when refusing)."""
        state = self.state()
        hint = STEP.get((state, needs))
        return (f"/{self.get_name()} is {state}: {what} needs it {needs}"
                + (f" (ros2 lifecycle set /{self.get_name()} {hint})" if hint else ""))

    def _checked(self, change: Callable[[Any, Any], Any]) -> Callable[[Any, Any], Any]:
        def cb(req: ChangeState.Request, res: ChangeState.Response) -> ChangeState.Response:
            t = req.transition
            avail = self.available()
            if not any((t.label == label) if t.label else (t.id == tid)
                       for tid, label in avail):
                self.last_refusal = (
                    f"transition '{t.label or t.id}' is not available in state "
                    f"'{self.state()}' (available: {', '.join(lb for _, lb in avail)})")
                self.get_logger().error(f"refused: {self.last_refusal}")
                res.success = False
                return res
            return change(req, res)
        return cb

    # -- transitions (rclpy's callbacks) ------------------------------------------------
    def _run(self, name: str) -> TransitionCallbackReturn:
        fn = getattr(self.owner, name, None)
        try:
            why = fn() if fn is not None else None
        except Exception as exc:  # a bug, not a refusal: said with its traceback, never lost
            self.get_logger().error(f"{name} raised:\n{traceback.format_exc()}")
            self.transition_error: BaseException | None = exc
            why = f"{type(exc).__name__}: {exc}"
        if why:
            self.last_refusal = f"{name} failed: {why}"
            self.get_logger().error(self.last_refusal)
            return FAILED
        self.get_logger().debug(f"{name}: done")
        return OK

    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        return self._run("configure")

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        return self._run("activate")

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        return self._run("deactivate")

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        return self._run("cleanup")

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        for name in ("deactivate", "cleanup"):
            fn = getattr(self.owner, name, None)
            if fn is not None:
                fn()
        return OK


class LifecycleClient:
    """Another node's GetState / ChangeState, through `call(client, request, what)`
    (the coordinator's service wait, which raises on a timeout)."""

    def __init__(self, node: Any, target: str,
                 call: Callable[[Any, Any, str], Any]) -> None:
        self.target = target
        self.get = node.create_client(GetState, f"{target}/get_state")
        self.change = node.create_client(ChangeState, f"{target}/change_state")
        self._call = call

    def clients(self) -> list[Any]:
        return [self.get, self.change]

    def state(self) -> str:
        return self._call(self.get, GetState.Request(), self.get.srv_name
                          ).current_state.label

    def transition(self, label: str) -> bool:
        req = ChangeState.Request(transition=Transition(id=TRANSITIONS[label], label=label))
        return bool(self._call(self.change, req, self.change.srv_name).success)

    def bring_to(self, goal: str) -> str:
        """Step towards `goal` ('unconfigured', 'inactive', 'active'); '' when there, else
        the transition that failed and the state it left."""
        for _ in range(4):
            state = self.state()
            if state == goal:
                return ""
            step = STEP.get((state, goal))
            if step is None:
                return f"{self.target} is {state}: no way to {goal}"
            if not self.transition(step):
                return f"{self.target} refused '{step}' in state '{state}' (its log says why)"
        return f"{self.target} did not reach {goal}"
