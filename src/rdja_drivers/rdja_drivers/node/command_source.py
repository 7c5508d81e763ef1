"""Who commands the driver: its controller, and the publishers that are not.

A controller answers the driver's samples: each of its commands carries the stamp of the sample it was
computed from. The driver takes the commands of ``actuator_commands`` from whoever publishes them, so a
second publisher there (an outside command stream, another stack's controller) is a danger the driver
must see and must not obey in its controller's place. :class:`CommandSource` decides, ROS-free:

* **Which commands are taken** (separate processes; composed, the commands come from the loop and the
  driver subscribes nothing). Once a controller has answered the samples (a command answering one of the
  last :attr:`CommandSource.MEMORY` samples published), the driver expects that controller: a command that
  answers none of them is refused (counted, logged with the reason, on /diagnostics) until the driver is
  configured anew (lifecycle deactivate and cleanup, then ``~/init``; or a restart). It is not the
  controller's: mixed into its stream it would drive the joint open loop between two of its commands, and
  with the controller gone it would take the drives over (the driver would follow it seamlessly, or it would
  end the hold after a recovery). A driver that has had no controller since its configure (an open-loop
  user: a test stand, ``ros2 topic pub``, a command stream of one's own) takes such commands as before; an
  open-loop user of a driver that had a controller configures it anew first. The hold after a recovery is
  released only by a command answering a sample published after the recovery once a controller has
  answered samples (:meth:`rdja_drivers.safety.supervisor.Supervisor.releases_hold`), the same rule on the
  master's side.
* **Who else publishes** (both modes): :func:`foreign_publishers` names the publishers the graph shows on
  the command topic that are not the driver's controller: composed, every one that is not a publisher of
  this process (the loop's controller is one, :data:`rdja_msgs_py.taps.TAPS`); separate, all of them as soon
  as there are two or more (the graph cannot tell which one answers the samples). The driver warns with
  their names on /diagnostics (its ``commands`` status) and in its log.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Sequence

from rdja_msgs_py.names import qualified_node_name
from rdja_msgs_py.taps import TAPS

__all__ = ["CommandSource", "foreign_publishers"]


class CommandSource:
    """The driver's judgement of where its commands come from (see the module)."""

    #: Published sample stamps remembered (2 s at 1 kHz): a command answering an older one answers none.
    MEMORY = 2000

    def __init__(self) -> None:
        self._order: deque[int] = deque()
        self._stamps: set[int] = set()
        self.controller = False         # a command answering a published sample came since the configure
        self.refused = 0

    def reset(self) -> None:
        """The driver is configured (a new master): no sample published, no controller expected."""
        self._order.clear()
        self._stamps.clear()
        self.controller = False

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

    def refusal(self, stamp_ns: int | None) -> str:
        """Why a command stamped ``stamp_ns`` is not taken ("": it is)."""
        if self.answers(stamp_ns):
            self.controller = True
            return ""
        if self.controller:
            self.refused += 1
            return ("it answers no sample of this driver, whose commands come from the controller that answers "
                    "them: another publisher on the topic (configure the driver anew to command it open loop)")
        return ""


def foreign_publishers(topic: str, publishers: Sequence[tuple[str, str]], composed: bool) -> list[str]:
    """The publishers ((namespace, node name) each, from the graph) of the command topic ``topic`` that are not
    the driver's controller, by fully qualified name (see the module)."""
    if composed:
        return [qualified_node_name(ns, n) for ns, n in TAPS.foreign(topic, publishers)]
    return sorted(qualified_node_name(ns, n) for ns, n in publishers) if len(publishers) > 1 else []
