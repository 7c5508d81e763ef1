"""Subscriptions to user set-points that every publisher matches.

A node subscribes to a set-point (``reference``, ``equilibrium``) with :func:`subscribe_input`:

* a reliable, volatile reader (:data:`rdja_msgs_py.qos.INPUT`): every reliable publisher matches it,
  volatile (a plain rclpy publisher, depth 10) or transient-local (``ros2 topic pub``'s default);
* with ``best_effort=True`` a best-effort twin (:data:`rdja_msgs_py.qos.BEST_EFFORT_INPUT`), so that a
  best-effort publisher (a teleop or joystick stream) reaches the node too. A reliable publisher reaches
  both readers: the callback sees every publication once, the first copy that arrives (a publication is
  known by its source timestamp and sequence number, the same in both copies). Among publications
  stamped (by their publishers) within :data:`REORDER_WINDOW` of each other the newest wins: a copy
  that arrives late through the other reader never undoes a newer set-point.

The reliable reader's incompatible-QoS warning about a best-effort publisher is dropped (its twin gets
that publisher's messages); the best-effort publisher's own node still logs one about the reliable reader.
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Callable
from typing import Any

from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.node import Node
from rclpy.qos import QoSProfile
from rclpy.subscription import Subscription

from rdja_msgs_py import qos

__all__ = ["REORDER_WINDOW", "InputDeduplicator", "subscribe_input"]

#: Publications stamped this close (ns of the publishers' clocks) are applied newest first only.
REORDER_WINDOW = 1_000_000_000


class InputDeduplicator:
    """Passes each publication to ``callback`` once, whichever of a node's readers brings it first."""

    def __init__(self, callback: Callable[[Any], None], memory: int = 256) -> None:
        self.callback = callback
        self.memory = memory
        self._seen: OrderedDict[tuple[int, int], None] = OrderedDict()
        self._newest = 0
        self.duplicates = 0
        self.reordered = 0

    def __call__(self, msg: Any, info: dict[str, Any]) -> None:
        stamp = int(info.get("source_timestamp") or 0)
        key = (stamp, int(info.get("publication_sequence_number") or 0))
        if stamp and key in self._seen:
            self.duplicates += 1
            return
        if stamp and self._newest - REORDER_WINDOW < stamp < self._newest:
            self.reordered += 1           # an older publication after a newer one: keep the newer
            return
        if stamp:
            self._seen[key] = None
            if len(self._seen) > self.memory:
                self._seen.popitem(last=False)
            self._newest = max(self._newest, stamp)
        self.callback(msg)


def _quiet(_event: Any) -> None:
    """Incompatible-QoS events of a reader whose twin matches that publisher: nothing to report."""


def subscribe_input(node: Node, msg_type: Any, topic: str, callback: Callable[[Any], None], *,
                    best_effort: bool = False, profile: QoSProfile = qos.INPUT) -> list[Subscription]:
    """Subscribe ``callback`` to the set-point ``topic`` (see the module); the subscriptions made."""
    if not best_effort:
        return [node.create_subscription(msg_type, topic, callback, profile)]
    once: Any = InputDeduplicator(callback, memory=max(256, 4 * profile.depth))   # rclpy passes (msg, info)
    twin = QoSProfile(history=profile.history, depth=profile.depth,
                      reliability=qos.BEST_EFFORT_INPUT.reliability, durability=profile.durability)
    return [node.create_subscription(msg_type, topic, once, profile,
                                     event_callbacks=SubscriptionEventCallbacks(incompatible_qos=_quiet)),
            node.create_subscription(msg_type, topic, once, twin)]
