"""In-process delivery of the 1 kHz topics: the composed cycle's wiring between the nodes of one process.

rclpy has no intra-process transport: a message published and taken in the same process still goes
through the DDS writer and reader, a wait set and a thread hand-off. In the composed container
(``rdja_control.composed``) the driver, the estimator and the controller are separate Nodes in one
process; the container enables :data:`ROUTER` for the mechanism's per-sample topics before it creates
them, and from then on:

* a hot-path subscription (:meth:`rdja_msgs_py.hotpath.HotPath.subscribe`, raw) on one of those topics
  is registered here instead of with DDS;
* a publisher of the publishing helpers (:class:`rdja_msgs_py.publishing.JointStateOut`, ``TorqueOut``)
  on one of them hands the message to those subscribers at once, in its own thread and before it
  publishes to DDS, unserialized (:class:`rdja_msgs_py.conversions.LocalJointState`, ``LocalWrench``,
  which the readers of :mod:`rdja_msgs_py.conversions` take as they take the bytes), then publishes it to
  DDS for observers in other processes (bags, ``rdja-validate``, plots) exactly as in separate mode.

So the driver's publishing of the states of SYNC k, in its CAN cycle thread, runs the estimator's
callback, whose publishing runs the controller's, whose command reaches the driver's command callback:
the command answering SYNC k is with the master before any of those messages is on DDS, and long
before SYNC k+1. Each callback runs holding its node's hot-path lock, as it would on its hot-path
thread; one that raises stops its node as there (:meth:`HotPath.fail`). Matching is by fully resolved
topic name: a hot-path topic remapped to another name leaves the in-process path and flows over DDS.

Taps are the in-process bag recorder's side (``rdja_control.composed.recorder``, rosbag2's composable
recorder pattern): on any topic, enabled or not, a publisher of the publishing helpers registers itself as
a *source* (its node's namespace and name), and a tap on the topic gets the CDR bytes of every message it
publishes, in its thread, with no DDS write for it. A recorder taps a topic only while every publisher the
graph shows on it is a source of this process (:meth:`InProcessRouter.local_only`): a publisher in another
process is recorded over DDS.
"""

from __future__ import annotations

import threading
import weakref
from collections import Counter
from collections.abc import Callable, Iterable
from typing import Any, Protocol

__all__ = ["ROUTER", "InProcessRouter", "Source", "Subscriber"]


class Subscriber(Protocol):
    """What the router needs of a hot path: its lock, and how it fails."""

    lock: threading.RLock

    def fail(self, exc: BaseException) -> None: ...


class Source(Protocol):
    """What the router needs of a tap-capable publisher: its topic and its node's (namespace, name)."""

    topic: str
    node_key: tuple[str, str]


class InProcessRouter:
    """Topic name -> the in-process subscribers of one process (see the module)."""

    def __init__(self) -> None:
        self._topics: frozenset[str] = frozenset()
        self._subs: dict[str, tuple[tuple[Subscriber, Callable[[Any], None]], ...]] = {}
        self._lock = threading.Lock()
        self.delivered = 0
        #: topic -> the taps on it, read by the publishers at every message (replaced, never mutated).
        self.taps: dict[str, tuple[tuple[Subscriber, Callable[[bytes], None]], ...]] = {}
        self._sources: weakref.WeakSet[Any] = weakref.WeakSet()

    def enable(self, topics: Iterable[str]) -> None:
        """Carry these fully resolved topic names in-process (e.g. ``/rdja/actuator_states``)."""
        names = frozenset(topics)
        bad = [t for t in names if not t.startswith("/")]
        if bad:
            raise ValueError(f"in-process topics are fully resolved names (starting with /), got {bad}")
        self._topics = names

    def disable(self) -> None:
        """Carry nothing in-process (every subscriber and tap forgotten)."""
        with self._lock:
            self._topics = frozenset()
            self._subs = {}
            self.taps = {}

    @property
    def topics(self) -> frozenset[str]:
        return self._topics

    def carries(self, name: str) -> bool:
        """Whether ``name`` (a fully resolved topic name) is delivered in-process."""
        return name in self._topics

    def subscribe(self, name: str, owner: Subscriber, callback: Callable[[Any], None]) -> None:
        """Deliver every message published on ``name`` in this process to ``callback`` (holding ``owner.lock``)."""
        if not self.carries(name):
            raise ValueError(f"{name} is not carried in-process (carried: {sorted(self._topics)})")
        with self._lock:
            self._subs[name] = (*self._subs.get(name, ()), (owner, callback))

    def unsubscribe(self, owner: Subscriber) -> None:
        """Forget every subscription of ``owner`` (its node is going away)."""
        with self._lock:
            self._subs = {k: kept for k, v in self._subs.items()
                          if (kept := tuple(s for s in v if s[0] is not owner))}

    def deliver(self, name: str, data: object) -> None:
        """Hand a message on ``name`` (serialized, or in an in-process form) to its in-process subscribers,
        in this thread."""
        subs = self._subs.get(name, ())
        self.delivered += len(subs)
        self.deliver_to(subs, data)

    @staticmethod
    def deliver_to(handlers: tuple[tuple[Subscriber, Callable[[Any], None]], ...], data: object) -> None:
        """Hand ``data`` to each (owner, callback) of ``handlers`` (a topic's subscribers, or its taps as
        ``self.taps[topic]``, which the publishers read), holding the owner's lock, in this thread; a callback
        that raises fails its owner (:meth:`HotPath.fail`)."""
        for owner, callback in handlers:
            try:
                with owner.lock:
                    callback(data)
            except Exception as exc:
                owner.fail(exc)

    # ------------------------------------------------------------------------------------ taps

    def add_source(self, source: Source) -> None:
        """A publisher of this process whose messages taps on its topic get (kept while it lives)."""
        with self._lock:
            self._sources.add(source)

    def local_only(self, name: str, publishers: Iterable[tuple[str, str]]) -> bool:
        """Whether the publishers the graph shows on ``name`` ((namespace, node name) each) are all sources
        of this process, and there is at least one."""
        with self._lock:
            local = Counter(s.node_key for s in self._sources if s.topic == name)
        remote = Counter(publishers)
        return bool(remote) and not remote - local

    def tap(self, name: str, owner: Subscriber, callback: Callable[[bytes], None]) -> None:
        """Hand the CDR bytes of every message this process's sources publish on ``name`` to ``callback``
        (holding ``owner.lock``, in the publisher's thread)."""
        with self._lock:
            self.taps = {**self.taps, name: (*self.taps.get(name, ()), (owner, callback))}

    def untap(self, owner: Subscriber, name: str | None = None) -> None:
        """Forget the taps of ``owner`` (on ``name`` only, if given)."""
        with self._lock:
            self.taps = {k: kept for k, v in self.taps.items()
                         if (kept := tuple(t for t in v if t[0] is not owner or (name is not None and k != name)))}


#: The process's router: disabled (nothing in-process) unless a composed container enables it.
ROUTER = InProcessRouter()
