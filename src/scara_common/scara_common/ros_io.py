"""ROS adapter shared by the cell's nodes: QoS profiles and a lean spin loop.

`LeanLoop` serves the per-step ("hot") subscriptions, the services and the clients of its
node(s) from one rcl wait set and takes their messages directly (what
`rclpy.wait_for_message` does), about three times faster than a SingleThreadedExecutor
round trip; timers and the other subscriptions still go through a normal executor, given a
turn when a wait finds nothing and at least every `others_period`. One LeanLoop may serve
all the nodes of a single-process cell.
Size: the wait set, its QoS profiles and the nodes' main() are one hot path, kept together.
"""

from __future__ import annotations

import os
import signal
import stat
import sys
import threading
import time
from typing import Any, Callable

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions

from scara_common.node_help import node_help, wants_help
from scara_common.paths import LIFELINE_ENV, NODE_LOG_ENV

# Per-step topics: reliable and deep enough that an observer draining its queue every few
# tens of ms (recorder, trajectory) never makes a writer drop a sample; deeper histories cost
# measurable latency per publish.
STREAM_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=500,
                        reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.VOLATILE)
# Planned path: published once, kept for late joiners.
LATCHED_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
# /robot_markers (the viewer, and the bags' topic): one durability for every publisher of it;
# the viewer sends the planned path again to each new subscriber instead of latching it
MARKER_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                        reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.VOLATILE)
EVENT_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=2000,
                       reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.TRANSIENT_LOCAL)


def publisher_names(node: Node, topic: str) -> list[str]:
    """Fully qualified names of the nodes publishing `topic` (one entry per publisher)."""
    out = []
    for info in node.get_publishers_info_by_topic(node.resolve_topic_name(topic)):
        ns = info.node_namespace.rstrip("/")
        out.append(f"{ns}/{info.node_name}")
    return sorted(out)


OTHERS_PERIOD = 0.02  # [s] longest time the executor's entities wait behind hot messages
# the same in a single-process cell: its executor scans five nodes' entities (1-3 ms a turn
# here), and hot messages keep coming while the cell runs
SHARED_OTHERS_PERIOD = 0.1
# lockstep passes (about one plant step each) between two drains of the observer queues in
# a single-process cell: a queue holds at most ~OBSERVER_EVERY samples, far below
# STREAM_QOS's depth, so nothing is dropped
OBSERVER_EVERY = 64


class LeanLoop:
    """Spin `node`: hot subscriptions via a wait set, everything else via an executor.

    The wait set is rclpy's C-extension one (`rclpy.impl.implementation_singleton`, what
    rclpy's own `wait_for_message` and executors use; no underscore attribute of an rclpy
    object is touched). Kept for a measured reason: 4,100-4,800 lockstep round trips/s
    between two processes here against 1,400-1,500/s with `SingleThreadedExecutor`.
    """

    def __init__(self, node: Node | None, idle_timeout: float = 0.05,
                 batch_period: float = 0.0, context: Any = None) -> None:
        """`batch_period` > 0: wake at most that often and take every queued message at once
        (for observers off the lockstep path: fewer wake-ups, less CPU taken from it).
        `node` None: a loop of `context` that nodes join with add_node (one thread for a
        single-process cell): spin_once first takes queued lockstep messages without a
        wait, and drains the `observer` subscriptions only every OBSERVER_EVERY passes or
        when no lockstep message is queued."""
        self.node: Any = node
        self.single_process = node is None
        self.others_period = SHARED_OTHERS_PERIOD if node is None else OTHERS_PERIOD
        self.context = node.context if node is not None else context
        self.nodes: list[Node] = []
        self.batch_period = batch_period
        self._last_wake = 0.0
        self._last_others = 0.0
        self.executor = SingleThreadedExecutor(context=self.context)
        self.hot: list[tuple[Any, Callable[[Any], None]]] = []
        self.observers: set[Any] = set()  # hot subscriptions served in batches (add_node)
        self.after_spin: list[Callable[[], None]] = []
        self.idle_ns = int(idle_timeout * 1e9)
        self.stopped = False
        self._ws: Any = None
        self._since_batch = 0
        if node is not None:
            self.add_node(node)

    def add_node(self, node: Node) -> None:
        """Serve (another) node of the loop's context: its hot subscriptions join the wait
        set (add_hot with `node`), its other entities the executor."""
        self.nodes.append(node)
        self.node = self.node or node
        self.executor.add_node(node)
        self._ws = None

    def add_hot(self, msg_type: Any, topic: str, handler: Callable[[Any], None],
                qos: QoSProfile = STREAM_QOS, raw: bool = False, node: Node | None = None,
                observer: bool = False) -> Any:
        """A subscription served on the fast path; the executor path calls the same handler,
        so no message is lost or doubled whichever path takes it. `observer`: off the
        lockstep path (batched in a single-process loop)."""
        sub = (node or self.node).create_subscription(msg_type, topic, handler, qos, raw=raw)
        self.hot.append((sub, handler))
        if observer:
            self.observers.add(sub)
        self._ws = None
        return sub

    def remove_hot(self, sub: Any) -> None:
        """Stop serving (and destroy) a subscription made by `add_hot`."""
        self.hot = [(s, h) for s, h in self.hot if s is not sub]
        self.observers.discard(sub)
        self._ws = None
        for node in self.nodes:
            if sub in node.subscriptions:
                node.destroy_subscription(sub)
                break

    def _wait_set(self) -> Any:
        """The wait set and its entities: the hot subscriptions, every service and client
        of the loop's nodes (rebuilt when a node or hot subscription comes or goes)."""
        if self._ws is None:
            srvs = [srv for n in self.nodes for srv in n.services]
            clis = [cli for n in self.nodes for cli in n.clients]
            self._services = [srv.handle for srv in srvs]
            self._clients = [cli.handle for cli in clis]
            self._by_pointer = {e.handle.pointer: e for e in (*srvs, *clis)}
            self._ws = _rclpy.WaitSet(len(self.hot), 0, 0, len(self._clients),
                                      len(self._services), 0, self.context.handle)
        return self._ws

    def _others(self) -> None:
        """One executor callback: timers, the other subscriptions, anything the wait set
        does not serve."""
        self.executor.spin_once(timeout_sec=0.0)

    def _serve(self, srv: Any) -> None:
        """One request of a ready service, answered here (what the executor does, without
        its per-callback scan of every entity: a Trigger call between the single-process
        cell's nodes took 1.6-2.4 ms that way, 0.7-0.9 ms this way)."""
        with srv.handle:
            got = srv.handle.service_take_request(srv.srv_type.Request)
        if got is None or got[1] is None:
            return  # the executor took it
        request, header = got
        srv.send_response(srv.callback(request, srv.srv_type.Response()), header)

    def _answer(self, client: Any) -> None:
        """One response of a ready client: completes the future of its request."""
        with client.handle:
            got = client.handle.take_response(client.srv_type.Response)
        if got is None or got[0] is None:
            return
        header, response = got
        try:
            future = client.get_pending_request(header.request_id.sequence_number)
        except KeyError:
            return  # cancelled
        future.set_result(response)

    def _drain(self, sub: Any, handler: Callable[[Any], None]) -> int:
        """Take and handle every queued message of `sub`; how many."""
        n = 0
        while True:
            with sub.handle:
                got = sub.handle.take_message(sub.msg_type, sub.raw)
            if got is None:
                return n
            handler(got[0])
            n += 1

    def _lockstep_pass(self) -> int:
        """Single-process cell: take the queued lockstep messages without a wait (publisher
        and reader share the process, so a message is queued when `publish` returns), and
        the observers' queues every OBSERVER_EVERY passes. 0: nothing was queued."""
        handled = 0
        for sub, handler in self.hot:  # one each: lockstep queues hold one message at most
            if sub not in self.observers:
                with sub.handle:
                    got = sub.handle.take_message(sub.msg_type, sub.raw)
                if got is not None:
                    handler(got[0])
                    handled += 1
        if handled:
            self._since_batch += 1
            if self._since_batch >= OBSERVER_EVERY:
                self._since_batch = 0
                handled += sum(self._drain(sub, h) for sub, h in self.hot
                               if sub in self.observers)
            now = time.monotonic()
            if now - self._last_others > self.others_period:
                self._last_others = now
                self._others()
        return handled

    def spin_once(self, timeout_ns: int | None = None) -> int:
        """Wait once; dispatch every ready hot message; return how many were handled."""
        check_interrupted()
        if self.single_process:
            handled = self._lockstep_pass()
            if handled:
                for hook in self.after_spin:
                    hook()
                return handled
        if self.batch_period > 0.0:
            pause = self._last_wake + self.batch_period - time.monotonic()
            if pause > 0.0:
                time.sleep(pause)
            self._last_wake = time.monotonic()
        ws = self._wait_set()
        ws.clear_entities()
        for sub, _ in self.hot:
            ws.add_subscription(sub.handle)
        for srv in self._services:
            ws.add_service(srv)
        for cli in self._clients:
            ws.add_client(cli)
        ws.wait(self.idle_ns if timeout_ns is None else timeout_ns)
        ready = set(ws.get_ready_entities("subscription"))
        handled = 0
        for sub, handler in self.hot:
            if sub.handle.pointer in ready:
                handled += self._drain(sub, handler)
        served = ws.get_ready_entities("service")
        answered = ws.get_ready_entities("client")
        for ptr in served:
            self._serve(self._by_pointer[ptr])
        for ptr in answered:
            self._answer(self._by_pointer[ptr])
        now = time.monotonic()
        # the executor's entities (timers, other subscriptions) get a turn when the wait
        # found nothing, and at least every others_period: a flood on a hot topic (a
        # foreign publisher) must not starve them (it kept a plant from its planned path
        # for 54 s)
        idle = not (ready or served or answered)
        if idle or now - self._last_others > self.others_period:
            self._last_others = now
            self._others()
        for hook in self.after_spin:
            hook()
        return handled

    def spin(self, until: Callable[[], bool] | None = None) -> None:
        """Spin until stop() or `until()` is true or the context shuts down."""
        while not self.stopped and self.context.ok():
            if until is not None and until():
                return
            self.spin_once()

    def stop(self) -> None:
        self.stopped = True


def node_loop(node: Node, shared: LeanLoop | None, **options: Any) -> LeanLoop:
    """A node's loop: its own (`options` as LeanLoop's), or `shared` (a single-process
    cell's one loop, whose options stay), which it then joins."""
    if shared is None:
        return LeanLoop(node, **options)
    shared.add_node(node)
    return shared


class Interrupted(Exception):
    """A stop signal (SIGINT or SIGTERM) arrived; `signum` says which."""

    def __init__(self, signum: int) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


class LauncherGone(Exception):
    """The launcher that started this node died (its lifeline pipe reached end of file)."""


_PENDING: list[int] = []  # the stop signal received, if any
_GONE: list[str] = []  # why the lifeline ended, if it did


def check_interrupted() -> None:
    """Raise `Interrupted` if a stop signal arrived, `LauncherGone` if the launcher died.
    The nodes' loops call this between waits of at most 50 ms (LeanLoop.spin_once, the
    coordinator's service waits)."""
    if _PENDING:
        raise Interrupted(_PENDING[0])
    if _GONE:
        raise LauncherGone(_GONE[0])


def watch_lifeline() -> bool:
    """With SCARA_LIFELINE set and stdin a pipe, a thread waits for its end of file: the
    kernel closes the launcher's write end when the launcher exits, however it dies
    (kill -9, SIGHUP, a crash), and through any wrapper (`ros2 run` passes its stdin on).
    Then this process's output is moved to SCARA_NODE_LOG (its old reader is gone) and the
    next `check_interrupted` raises LauncherGone. Returns whether a watch started."""
    launcher = os.environ.get(LIFELINE_ENV, "")
    try:
        if not launcher or not stat.S_ISFIFO(os.fstat(0).st_mode):
            return False
    except OSError:
        return False

    def wait() -> None:
        while True:
            try:
                if not os.read(0, 512):
                    break
            except InterruptedError:
                continue
            except OSError:
                break
        log = os.environ.get(NODE_LOG_ENV, "")
        if log:
            try:
                fd = os.open(log, os.O_WRONLY | os.O_APPEND | os.O_CREAT | os.O_CLOEXEC, 0o644)
                os.dup2(fd, 1)
                os.dup2(fd, 2)
                os.close(fd)
            except OSError:
                pass
        _GONE.append(f"the launcher (pid {launcher}) is gone")

    threading.Thread(target=wait, name="lifeline", daemon=True).start()
    return True


def install_stop_handlers() -> None:
    """SIGINT and SIGTERM are recorded (later ones ignored) for `check_interrupted`.

    The handler does not raise: an exception raised from a signal handler lands wherever
    the main thread happens to be, and inside rclpy's C++ callbacks (a message being built
    during `take_response`) or a `__del__` it becomes a SystemError or is swallowed (both
    seen here). Restores SIGINT even when it was inherited as ignored (a background child of
    a non-interactive shell), so that a node always stops cleanly on either signal.
    """
    def handler(signum: int, frame: Any) -> None:
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
        _PENDING.append(signum)

    signal.signal(signal.SIGINT, handler)
    signal.signal(signal.SIGTERM, handler)


def init_context(args: list[str] | None) -> Any:
    """rclpy.init with the process's ROS arguments in a context of its own; rclpy installs no
    signal handlers there (see install_stop_handlers)."""
    ctx = rclpy.Context()
    rclpy.init(args=args, context=ctx, signal_handler_options=SignalHandlerOptions.NO)
    return ctx


def run_node(tag: str, args: list[str] | None, build: Callable[[Any], Any],
             spin: Callable[[Any], int | None],
             start_errors: tuple[type[BaseException], ...] = (TypeError, ValueError),
             on_interrupt: Callable[[Any, int], int] | None = None,
             on_orphaned: Callable[[Any, str], int] | None = None) -> int:
    """The nodes' common main(): build the adapter, spin it, always shut the context down.

    A start-up error such as a bad parameter is printed as `[tag] parameter error: ...` and
    exits 2. SIGINT and SIGTERM stop the node cleanly (destroy_node, context shutdown) and
    exit 128 + signal number, or what `on_interrupt(obj, signum)` returns (a coordinator
    writing its partial results). When the launcher dies (`watch_lifeline`) the node stops
    the same way and exits 1, or returns what `on_orphaned(obj, reason)` returns.
    `build(context)` returns an object with a `.node`;
    `spin(obj)` returns the exit code (None for 0). An object with `.nodes` (a
    single-process cell) has all of them destroyed. `--help` (before any --ros-args)
    prints the node's help (scara_common.node_help) and exits 0 without starting it.
    """
    argv = list(args if args is not None else sys.argv)
    if wants_help(argv):
        module = getattr(build, "__module__", "") or ""
        print(node_help(module.split(".")[0], tag, getattr(sys.modules.get(module), "__doc__",
                                                           "")), flush=True)
        return 0
    install_stop_handlers()
    watch_lifeline()
    obj: Any = None
    ctx: Any = None
    try:
        try:
            ctx = init_context(args if args is not None else sys.argv)
        except _rclpy.RCLError as exc:  # a bad --ros-args, an unreadable --params-file
            print(f"[{tag}] parameter error: {exc}", file=sys.stderr, flush=True)
            return 2
        try:
            obj = build(ctx)
        except start_errors as exc:
            print(f"[{tag}] parameter error: {exc}", file=sys.stderr, flush=True)
            return 2
        check_interrupted()
        return spin(obj) or 0
    except Interrupted as stop:
        if on_interrupt is not None and obj is not None:
            return on_interrupt(obj, stop.signum)
        return 128 + stop.signum
    except LauncherGone as gone:
        print(f"[{tag}] {gone}: stopping", file=sys.stderr, flush=True)
        if on_orphaned is not None and obj is not None:
            return on_orphaned(obj, str(gone))
        return 1
    except ExternalShutdownException:
        return 0
    finally:
        signal.signal(signal.SIGINT, signal.SIG_IGN)  # no second signal during clean-up
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
        for node in getattr(obj, "nodes", [obj.node] if obj is not None else []):
            node.destroy_node()
        if ctx is not None:
            ctx.try_shutdown()
