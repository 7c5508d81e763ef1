"""Separate processes: the hold of a controller's own driver, read from /diagnostics.

Composed, a controller gets its driver's hold with every sample (:attr:`rdja_msgs_py.loop.Sample.hold`). In
separate processes it reads the driver's ``safety`` status (:func:`rdja_msgs_py.drive_status.read_hold`),
and only its own driver's: the one that subscribes the controller's command topic. Every status names its
driver (the ``node`` value, fully qualified), and :class:`DriverWatch` follows a status only when the graph
shows that node among the subscribers of the controller's resolved command topic
(``/left/rdja/actuator_commands`` for a controller in ``/left``), so the halt of a second stack on the same
domain (another namespace, the same hardware id) does not make this controller hold. The graph is looked
at again when a status names a node not known as the controller's driver, at most every
:attr:`DriverWatch.REFRESH` s.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterable
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.node import Node

from rdja_msgs_py.drive_status import read_hold
from rdja_msgs_py.loop import DriveHold
from rdja_msgs_py.names import DIAGNOSTICS, qualified_node_name

__all__ = ["DriverWatch", "watch_own_driver"]


class DriverWatch:
    """The driver hold of a controller's own driver (see the module): ``subscribers`` gives the fully qualified
    names of the nodes subscribing the controller's command topic now (a graph query); ``on_hold`` gets the
    hold of each status of one of them."""

    #: Seconds between two looks at the graph for the command topic's subscribers.
    REFRESH = 0.5

    def __init__(self, subscribers: Callable[[], Iterable[str]], on_hold: Callable[[DriveHold], None]) -> None:
        self._subscribers = subscribers
        self._on_hold = on_hold
        self.drivers: frozenset[str] = frozenset()
        self._looked = -math.inf
        self.ignored = 0            # statuses of drivers that are not this controller's

    def own(self, node: str) -> bool:
        """Whether ``node`` (fully qualified) is the driver of this controller's commands."""
        if node in self.drivers:
            return True
        now = time.monotonic()
        if now - self._looked >= self.REFRESH:
            self._looked = now
            self.drivers = frozenset(self._subscribers())
        return node in self.drivers

    def on_diagnostics(self, msg: Any) -> None:
        """A /diagnostics message (``diagnostic_msgs/DiagnosticArray``)."""
        for status in msg.status:
            got = read_hold(status)
            if got is None:
                continue
            if self.own(got.node):
                self._on_hold(got.hold)
            else:
                self.ignored += 1


def watch_own_driver(node: Node, commands: str, on_hold: Callable[[DriveHold], None],
                     locked: Callable[[Callable[[Any], None]], Callable[[Any], None]]) -> DriverWatch:
    """A :class:`DriverWatch` for ``node``'s controller, whose commands go to ``commands`` (resolved in the
    node's namespace), fed by a /diagnostics subscription whose callback ``locked`` wraps (the hot path's
    lock)."""
    topic = node.resolve_topic_name(commands)
    watch = DriverWatch(lambda: [qualified_node_name(i.node_namespace, i.node_name)
                                 for i in node.get_subscriptions_info_by_topic(topic)], on_hold)
    node.create_subscription(DiagnosticArray, DIAGNOSTICS, locked(watch.on_diagnostics), 10)
    return watch
