"""The 1 kHz subscriptions of a node, served by a lean wait loop in a thread of their own.

rclpy's executors rebuild their wait set over every entity of a node on every spin (the parameter and
lifecycle services, timers, guard conditions, event handlers): about 0.1-0.2 ms of Python per message,
more than the work a sample needs. :class:`HotPath` keeps the per-sample subscriptions out of the node's
executor and waits on them alone:

* :meth:`HotPath.subscribe` creates the subscription on the node itself, so topic resolution, remapping
  (``-r``, node-specific ones too), namespaces and QoS overrides apply to it exactly as to any other of
  the node's subscriptions; it belongs to a callback group the executor never runs;
* one thread waits on those subscriptions (and a guard condition that stops it) with one wait set
  built once, takes every message that is ready and calls its callback;
* every callback of the hot path runs holding :attr:`HotPath.lock`; the node's other callbacks (parameter
  callbacks, timers, services, low-rate subscriptions, all still run by the node's executor in its own
  thread) wrap themselves with :meth:`HotPath.locked`, so a node's state is only ever touched by one
  callback at a time, as with a single-threaded executor;
* a callback that raises stops the loop, logs the traceback and shuts the node's context down, so the
  node's ``spin`` ends and ``main()`` re-raises it (:attr:`HotPath.error`): a node never goes deaf quietly.

In a composed process the nodes create no hot-path subscription on the per-sample topics: the composed
loop (``rdja_control.composed.loop``) calls their steps in the driver's cycle thread, holding the same
:attr:`HotPath.lock` while each node's step runs, and a step that raises fails its node's hot path
(:meth:`HotPath.fail`) as a callback here does.

The loop is the one rclpy's own ``wait_for_message`` uses (``WaitSet`` and ``take_message`` of the rclpy
implementation module, which rclpy 7.1 exposes no other way), kept alive across messages.
"""

from __future__ import annotations

import contextlib
import threading
import traceback
from collections.abc import Callable
from functools import wraps
from typing import Any, ParamSpec, TypeVar

from rclpy.callback_groups import CallbackGroup
from rclpy.guard_condition import GuardCondition
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.qos import QoSProfile
from rclpy.subscription import Subscription

__all__ = ["HotPath", "HotPathGroup", "Ticker"]

P = ParamSpec("P")
R = TypeVar("R")


class HotPathGroup(CallbackGroup):
    """The callback group of hot-path subscriptions: a node's executor never waits on or runs them.

    Their QoS event handlers are in the same group and are not run either: letting the executor wait on
    them too (for the incompatible-QoS warning) made it wake with every event of a 1 kHz stream and slowed
    the lockstep loop tenfold. Check a silent hot-path topic with ``ros2 topic info -v``."""

    def can_execute(self, entity: Any) -> bool:
        return False

    def beginning_execution(self, entity: Any) -> bool:
        return False

    def ending_execution(self, entity: Any) -> None:
        pass


class HotPath:
    """A node's per-sample subscriptions and the thread that serves them (see the module)."""

    #: Longest wait without a message before the loop checks the context, s (stop wakes it at once).
    POLL = 0.5

    def __init__(self, node: Node, name: str = "hot-path") -> None:
        self.node = node
        self.name = name
        self.group = HotPathGroup()
        self.lock = threading.RLock()
        self.error: BaseException | None = None
        self.taken = 0
        self._subs: list[tuple[Subscription, bool]] = []   # and whether its callback takes the message info
        self._stop = threading.Event()      # of the running thread (each start makes its own)
        self._guard: GuardCondition | None = None
        self._thread: threading.Thread | None = None

    # ---------------------------------------------------------------------------------- set-up

    def subscribe(self, msg_type: Any, topic: str, callback: Callable[..., None],
                  qos_profile: QoSProfile, *, raw: bool = False, info: bool = False) -> Subscription:
        """A subscription of the node served by this hot path; ``raw``: the callback gets the serialized
        message (bytes); ``info``: it gets the message info too, as a second argument (rclpy's dict:
        ``source_timestamp``, ``received_timestamp``, ns). A running hot path is stopped and started again
        around it (the wait set is built once per start; messages that come meanwhile wait in their
        queues)."""
        running = self._thread is not None
        if running:
            self.stop()
        sub = self.node.create_subscription(msg_type, topic, callback, qos_profile, callback_group=self.group,
                                            raw=raw)
        self._subs.append((sub, info))
        if running:
            self.start()
        return sub

    def locked(self, fn: Callable[P, R]) -> Callable[P, R]:
        """``fn`` run holding :attr:`lock` (for the node's callbacks outside the hot path)."""
        @wraps(fn)
        def run(*args: P.args, **kwargs: P.kwargs) -> R:
            with self.lock:
                return fn(*args, **kwargs)
        return run

    # ---------------------------------------------------------------------------------- thread

    @property
    def running(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    def start(self) -> None:
        """Start serving the subscriptions (idempotent; messages that came meanwhile wait in their queues)."""
        if self._thread is not None or not self._subs:
            return
        self._stop = threading.Event()
        self._guard = GuardCondition(None, None, context=self.node.context)
        self._thread = threading.Thread(target=self._run, args=(self._guard, self._stop), name=self.name,
                                        daemon=True)
        self._thread.start()

    def stop(self, timeout: float = 2.0) -> None:
        """Stop the thread (before the node is destroyed); idempotent."""
        self._stop.set()
        thread, guard = self._thread, self._guard
        if thread is None or guard is None:
            return
        with contextlib.suppress(Exception):
            guard.trigger()
        if thread is not threading.current_thread():
            thread.join(timeout)
        if thread.is_alive() and thread is not threading.current_thread():
            # Still in a callback: it ends at the next message or wake-up (its own stop event is set);
            # the guard condition stays until then, and a new start runs a thread of its own meanwhile.
            self._thread = self._guard = None
            return
        self._thread = self._guard = None
        with contextlib.suppress(Exception):
            guard.destroy()

    def _run(self, stop_guard: GuardCondition, stop: threading.Event) -> None:
        context = self.node.context
        try:
            with contextlib.ExitStack() as held:
                # Hold the handles while the loop runs (a destroy waits until they are released).
                context_handle = context.handle
                if context_handle is None:          # not initialised, or already shut down
                    return
                held.enter_context(context_handle)
                subs = []
                for sub, with_info in self._subs:
                    held.enter_context(sub.handle)
                    subs.append((sub.handle, sub.msg_type, sub.raw, sub.callback, with_info))
                guard = stop_guard.handle
                held.enter_context(guard)
                wait_set = _rclpy.WaitSet(len(subs), 1, 0, 0, 0, 0, context_handle)
                poll_ns = int(self.POLL * 1e9)
                lock = self.lock
                while not stop.is_set():
                    wait_set.clear_entities()
                    for handle, _, _, _, _ in subs:
                        wait_set.add_subscription(handle)
                    wait_set.add_guard_condition(guard)
                    wait_set.wait(poll_ns)
                    if stop.is_set() or not context.ok():
                        return
                    busy = True
                    while busy and not stop.is_set():   # every ready message, one per subscription in turn
                        busy = False
                        for handle, msg_type, raw, callback, with_info in subs:
                            taken = handle.take_message(msg_type, raw)
                            if taken is None:
                                continue
                            busy = True
                            self.taken += 1
                            with lock:
                                if with_info:
                                    callback(taken[0], taken[1])
                                else:
                                    callback(taken[0])
        except Exception as exc:
            if stop.is_set() or not context.ok():
                return                      # the node is going away under the loop
            self.fail(exc)

    def fail(self, exc: BaseException) -> None:
        """A callback raised: log it, keep the error and shut the node's context down (nothing while the
        context is already going down: a publish racing the shutdown)."""
        if not self.node.context.ok():
            return
        self.error = exc
        text = "".join(traceback.format_exception(exc))
        with contextlib.suppress(Exception):
            self.node.get_logger().fatal(f"{self.name}: a callback raised; shutting the node down:\n{text}")
        with contextlib.suppress(Exception):
            self.node.context.try_shutdown()


class Ticker:
    """A periodic check of a node run from a thread of its own, holding its hot path's lock: a node timer
    that does not wake the node's executor. Each executor wake-up rebuilds the wait set over every entity
    of the process's nodes (about a millisecond of Python for the three nodes of a composed process, with
    the GIL held against the 1 kHz cycle); a 50 Hz timeout check on the executor cost a quarter of a core.

    ``fn`` runs every ``period`` s of wall clock (it reads whatever clock it needs itself) until
    :meth:`stop` or the node's context shuts down; one that raises fails the hot path (:meth:`HotPath.fail`).
    ``locked=False``: ``fn`` runs without the lock (it takes what it needs itself, so a long ``fn`` does
    not hold up the hot path's callbacks).
    """

    def __init__(self, hot: HotPath, period: float, fn: Callable[[], None], name: str = "ticker",
                 locked: bool = True) -> None:
        if not period > 0.0:
            raise ValueError(f"a ticker's period must be > 0 s, got {period}")
        self.hot = hot
        self.period = period
        self.fn = fn
        self.locked = locked
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)

    def start(self) -> None:
        """Start ticking (once)."""
        if not self._thread.is_alive() and not self._stop.is_set():
            self._thread.start()

    def stop(self, timeout: float = 2.0) -> None:
        """Stop ticking (idempotent)."""
        self._stop.set()
        if self._thread.is_alive() and self._thread is not threading.current_thread():
            self._thread.join(timeout)

    def _run(self) -> None:
        context = self.hot.node.context
        lock: Any = self.hot.lock if self.locked else contextlib.nullcontext()
        fn, period = self.fn, self.period
        while not self._stop.wait(period):
            if not context.ok():
                return
            try:
                with lock:
                    fn()
            except Exception as exc:
                if self._stop.is_set() or not context.ok():
                    return
                self.hot.fail(exc)
                return
