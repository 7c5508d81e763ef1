"""The in-process recorder's registry of this process's publishers and its taps on them.

rosbag2's composable recorder pattern: a recorder that is a node of the composed container
(``rdja_control.composed.recorder``) takes a topic's messages from the threads that publish them, with no
DDS write for it. :data:`TAPS` is where the two meet, and nothing else: it delivers no message between
nodes (the composed loop, ``rdja_control.composed.loop``, calls the nodes' steps directly).

* a publisher of the publishing helpers (:class:`rdja_msgs_py.publishing.RawOut` and its subclasses)
  registers itself as a *source* (its topic, its node's namespace and name): :meth:`TapRegistry.local_only`
  tells whether every publisher the graph shows on a topic is one of this process, and
  :meth:`TapRegistry.foreign` which are not;
* a *tap* on a topic (:meth:`TapRegistry.tap`) gets the CDR bytes of every message this process's sources
  publish on it, in the publisher's thread, holding the tap owner's lock; a tap callback that raises fails
  its owner (:meth:`rdja_msgs_py.hotpath.HotPath.fail`), not the publisher.
"""

from __future__ import annotations

import threading
import weakref
from collections import Counter
from collections.abc import Callable, Iterable
from typing import Any, Protocol

__all__ = ["TAPS", "Source", "TapOwner", "TapRegistry"]


class TapOwner(Protocol):
    """What a tap needs of its owner (a hot path): its lock, and how it fails."""

    lock: threading.RLock

    def fail(self, exc: BaseException) -> None: ...


class Source(Protocol):
    """What the registry needs of a tap-capable publisher: its topic and its node's (namespace, name)."""

    topic: str
    node_key: tuple[str, str]


class TapRegistry:
    """Topic name -> this process's sources and the taps on them (see the module)."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        #: topic -> the taps on it, read by the publishers at every message (replaced, never mutated).
        self.taps: dict[str, tuple[tuple[TapOwner, Callable[[bytes], None]], ...]] = {}
        self._sources: weakref.WeakSet[Any] = weakref.WeakSet()

    @staticmethod
    def deliver_to(handlers: tuple[tuple[TapOwner, Callable[[bytes], None]], ...], data: bytes) -> None:
        """Hand ``data`` to each (owner, callback) of ``handlers`` (a topic's taps, ``self.taps[topic]``, which
        the publishers read), holding the owner's lock, in this thread; a callback that raises fails its owner
        (:meth:`HotPath.fail`)."""
        for owner, callback in handlers:
            try:
                with owner.lock:
                    callback(data)
            except Exception as exc:
                owner.fail(exc)

    def clear(self) -> None:
        """Forget every tap."""
        with self._lock:
            self.taps = {}

    # ------------------------------------------------------------------------------------ sources

    def add_source(self, source: Source) -> None:
        """A publisher of this process whose messages taps on its topic get (kept while it lives)."""
        with self._lock:
            self._sources.add(source)

    def _local(self, name: str) -> Counter[tuple[str, str]]:
        with self._lock:
            return Counter(s.node_key for s in self._sources if s.topic == name)

    def has_source(self, name: str) -> bool:
        """Whether a publisher of this process publishes on ``name``."""
        return bool(self._local(name))

    def local_only(self, name: str, publishers: Iterable[tuple[str, str]]) -> bool:
        """Whether the publishers the graph shows on ``name`` ((namespace, node name) each) are all sources
        of this process, and there is at least one."""
        remote = Counter(publishers)
        return bool(remote) and not remote - self._local(name)

    def foreign(self, name: str, publishers: Iterable[tuple[str, str]]) -> list[tuple[str, str]]:
        """The publishers the graph shows on ``name`` that are not sources of this process (one entry per
        publisher beyond this process's own, sorted)."""
        return sorted((Counter(publishers) - self._local(name)).elements())

    # ------------------------------------------------------------------------------------ taps

    def tap(self, name: str, owner: TapOwner, callback: Callable[[bytes], None]) -> None:
        """Hand the CDR bytes of every message this process's sources publish on ``name`` to ``callback``
        (holding ``owner.lock``, in the publisher's thread)."""
        with self._lock:
            self.taps = {**self.taps, name: (*self.taps.get(name, ()), (owner, callback))}

    def untap(self, owner: TapOwner, name: str | None = None) -> None:
        """Forget the taps of ``owner`` (on ``name`` only, if given)."""
        with self._lock:
            self.taps = {k: kept for k, v in self.taps.items()
                         if (kept := tuple(t for t in v if t[0] is not owner or (name is not None and k != name)))}


#: The process's registry: no source and no tap until publishers and a recorder register.
TAPS = TapRegistry()
