"""The command slot: the latest command, its checks and freshness, and the answers it counts.

``set`` keeps the latest command (its values, arrival time on the master's clock, and the stamp of the
sample it answers) after checking it (one finite value per drive); nothing else reaches the drives. At
each SYNC :meth:`CommandSlot.take` says whether it is fresh (younger than ``command_timeout``), whether it
just went stale (a timeout: counted) and whether it is new since the SYNC before. The slot remembers the
stamps of the samples published (``PUBLISHED_MEMORY`` of them), so that a command applied is counted on
time when it answers the sample published last and late when it answers an earlier one
(:meth:`CommandSlot.count_answer`); and it has the event the lockstep cycle waits on for the answer to
its newest sample. Which command the drives get is the drive states' decision
(:meth:`~rdja_drivers.master.states.DriveStates.command_to_apply`).
"""

from __future__ import annotations

import threading
from collections import deque
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from rdja_description.fast import all_finite
from rdja_drivers.master.clock import SyncClock
from rdja_drivers.master.sample import Values

__all__ = ["CommandCounters", "CommandSlot", "Latest"]

#: The latest command: (values, arrival s on the master's clock, stamp ns of the sample it answers or None).
Latest = tuple[Values, float, int | None]


@dataclass
class CommandCounters:
    """What the command slot counts (never reset)."""

    commands: int = 0
    commands_on_time: int = 0     # SYNCs that applied the answer to the sample of the SYNC before
    commands_late: int = 0        # SYNCs that applied an older command (the answer had not come yet)
    command_timeouts: int = 0


class CommandSlot:
    """The latest command of ``n`` values and what the master knows of its timing (see the module)."""

    #: Samples remembered to tell a late command (one answering an older sample) from one stamped otherwise.
    PUBLISHED_MEMORY = 1000

    def __init__(self, n: int, clock: SyncClock, timeout: float) -> None:
        self.n = n
        self._now = clock.now
        self.timeout = timeout                       # s, command_timeout
        self.latest: Latest | None = None
        self.last_applied: Latest | None = None      # the command of the SYNC before
        self.state = "none"                          # none, fresh, stale: at the last SYNC
        self.published_ns: int | None = None        # stamp of the last sample published, ns
        self._before: deque[int] = deque()           # ... and of the PUBLISHED_MEMORY before it
        self.published: set[int] = set()
        self._event = threading.Event()
        self.counters = CommandCounters()

    def set(self, values: npt.ArrayLike, stamp_ns: int | None = None) -> None:
        """The latest command: ``n`` finite values (N m or rad); ValueError (and nothing kept) otherwise."""
        floats: Values | None = None
        if (type(values) is list or type(values) is tuple) and len(values) == self.n:
            floats = tuple(values)            # n Python floats: what numpy would make of them, without the array
            for x in floats:
                if type(x) is not float:
                    floats = None
                    break
        if floats is None:                    # anything else: through numpy
            v = np.array(values, dtype=float).reshape(-1)
            if v.shape != (self.n,):
                raise ValueError(f"a command has {self.n} values, got {v.shape[0]}")
            floats = tuple(v.tolist())
        if not all_finite(floats):
            raise ValueError(f"a command must be finite, got {list(floats)}")
        self.latest = (floats, self._now(), stamp_ns)
        self.counters.commands += 1
        event = self._event
        if not event.is_set():                # (set already: nobody waits, and the cycle reads latest first)
            event.set()

    def clear(self) -> None:
        """Forget the latest command (an enable or a disable: a controller's next command is the first)."""
        self.latest = None

    def set_timeout(self, timeout: float) -> None:
        """``command_timeout``, s (the driver node sets it live)."""
        self.timeout = timeout

    def present(self, now: float) -> bool:
        """Whether commands are coming: the latest is younger than ``command_timeout`` at ``now`` (s)."""
        cmd = self.latest
        return cmd is not None and now - cmd[1] <= self.timeout

    def take(self, now: float) -> tuple[Latest | None, bool, bool, bool]:
        """At a SYNC at ``now`` (s): (the latest command, whether it is fresh, whether it went stale since the
        SYNC before (a timeout, counted), whether it is new since the SYNC before)."""
        cmd = self.latest
        fresh = cmd is not None and now - cmd[1] <= self.timeout
        state = "none" if cmd is None else ("fresh" if fresh else "stale")
        timed_out = state == "stale" and self.state == "fresh"
        if timed_out:
            self.counters.command_timeouts += 1
        self.state = state
        new = cmd is not self.last_applied
        self.last_applied = cmd
        return cmd, fresh, timed_out, new

    def count_answer(self, stamp_ns: int | None) -> None:
        """A command stamped ``stamp_ns`` is applied: on time if it answers the sample published last, late
        if an earlier one (a command stamped otherwise answers no sample)."""
        if stamp_ns is not None:
            if stamp_ns == self.published_ns:
                self.counters.commands_on_time += 1
            elif stamp_ns in self.published:
                self.counters.commands_late += 1

    def publish(self, stamp: float) -> int:
        """A sample stamped ``stamp`` (s) is published: remembered; its stamp in ns (as the states'
        ``header.stamp`` carries it)."""
        ns = self.published_ns
        if ns is not None:
            before, seen = self._before, self.published
            before.append(ns)
            seen.add(ns)
            if len(before) > self.PUBLISHED_MEMORY:
                seen.discard(before.popleft())
        ns = self.published_ns = round(stamp * 1e9)
        return ns

    def wait(self, timeout: float) -> None:
        """Wait up to ``timeout`` s for a command (or :meth:`wake`)."""
        event = self._event
        event.wait(timeout)
        event.clear()

    def wake(self) -> None:
        """End a :meth:`wait` (the cycle stops)."""
        self._event.set()
