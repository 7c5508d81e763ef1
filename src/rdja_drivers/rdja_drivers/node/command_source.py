"""Who commands the driver: its controller, and the publishers that are not.

A controller answers the driver's samples: each of its commands carries the stamp of the sample it was
computed from. The driver takes the commands of ``actuator_commands`` from whoever publishes them, so a
second publisher there (an outside command stream, another stack's controller) is a danger the driver
must see and must not obey in its controller's place. :class:`CommandSource` decides, ROS-free:

* **Which commands are taken** (separate processes; composed, the commands come from the loop and the
  driver subscribes nothing). While a controller answers the samples (a command answering one of the last
  :attr:`CommandSource.MEMORY` samples published came within ``command_timeout``), a command that answers
  none of them is refused (counted, logged, on /diagnostics): it is not the controller's, and mixed into
  its stream it would drive the joint open loop between two of its commands. With no controller answering
  (an open-loop user: a test stand, ``ros2 topic pub``, a command stream of one's own), such commands are
  taken as before. The hold after a recovery is released only by a command answering a sample published
  after the recovery once a controller has answered samples
  (:meth:`rdja_drivers.safety.supervisor.Supervisor.releases_hold`).
* **Who else publishes** (both modes): :func:`foreign_publishers` names the publishers the graph shows on
  the command topic that are not the driver's controller: composed, every one that is not a publisher of
  this process (the loop's controller is one, :data:`rdja_msgs_py.taps.TAPS`); separate, all of them as soon
  as there are two or more (the graph cannot tell which one answers the samples). The driver warns with
  their names on /diagnostics (its ``commands`` status) and in its log.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence

from rdja_msgs_py.names import qualified_node_name
from rdja_msgs_py.taps import TAPS

__all__ = ["CommandSource", "foreign_publishers"]


class CommandSource:
    """The driver's judgement of where its commands come from (see the module); ``command_timeout`` s."""

    #: Published sample stamps remembered (2 s at 1 kHz): a command answering an older one answers none.
    MEMORY = 2000

    def __init__(self, command_timeout: float) -> None:
        self.command_timeout = float(command_timeout)
        self._order: deque[int] = deque()
        self._stamps: set[int] = set()
        self._controller_until = -math.inf      # monotonic s: a controller answered the samples until then
        self.refused = 0

    def published(self, stamp_ns: int) -> None:
        """A sample was published with ``stamp_ns`` (the cycle's thread)."""
        order, stamps = self._order, self._stamps
        order.append(stamp_ns)
        stamps.add(stamp_ns)
        if len(order) > self.MEMORY:
            stamps.discard(order.popleft())

    def answers(self, stamp_ns: int | None) -> bool:
        """Whether a command stamped ``stamp_ns`` answers one of the samples remembered."""
        return stamp_ns is not None and stamp_ns in self._stamps

    def refusal(self, stamp_ns: int | None, now: float) -> str:
        """Why a command stamped ``stamp_ns`` arriving at ``now`` (monotonic s) is not taken ("": it is)."""
        if self.answers(stamp_ns):
            self._controller_until = now + self.command_timeout
            return ""
        if now <= self._controller_until:
            self.refused += 1
            return ("it answers no sample of this driver while a controller answers them: a second publisher "
                    "on the topic (its commands would drive the joint between the controller's)")
        return ""


def foreign_publishers(topic: str, publishers: Sequence[tuple[str, str]], composed: bool) -> list[str]:
    """The publishers ((namespace, node name) each, from the graph) of the command topic ``topic`` that are not
    the driver's controller, by fully qualified name (see the module)."""
    if composed:
        return [qualified_node_name(ns, n) for ns, n in TAPS.foreign(topic, publishers)]
    return sorted(qualified_node_name(ns, n) for ns, n in publishers) if len(publishers) > 1 else []
