"""Heartbeats (CiA 301): the master watches every drive's and sends its own.

The bring-up sets each drive's producer heartbeat time (0x1017 = ``heartbeat_period``) and its consumer
(0x1016 sub 1: the master's node :data:`MASTER_NODE_ID`, ``heartbeat_factor`` x ``heartbeat_period``), so
that a drive whose master dies stops by itself (CiA 301 heartbeat event; the emulated drives fault with
EMCY 0x8130). :class:`Heartbeats` is told by the bring-up which drives produce one (:meth:`Heartbeats.watch`)
and, once a SYNC in the cycle (:meth:`Heartbeats.tick`):

* sends the master's heartbeat (0x700 + :data:`MASTER_NODE_ID`, NMT state operational) every period;
* finds a drive whose heartbeat is more than ``heartbeat_factor`` periods overdue: lost, whatever its PDOs
  do (silent in pre-operational, or never sent); the watch of each drive starts at the bring-up, and
  again after a stall of the master's own cycle (its queue of frames is taken first: a host that did not
  run the master is not a drive that stopped);
* finds a drive that rebooted (its boot-up message, NMT state 0x00: its settings and its home are lost)
  or that is not in NMT operational while the cycle runs (a heartbeat that comes more than a heartbeat
  timeout after the cycle started and says pre-operational or stopped: a drive that left operational, or
  never got there).

Each is returned once, as text naming the drive and the figures, for a fault stop. The drives'
heartbeat frames come in by their COB-ID (:meth:`Heartbeats.routes`) with the frame's timestamp (wall
clock) or, in lockstep, the master's clock. A boot-up message counts (:meth:`Heartbeats.boots`) whether
or not the heartbeats are watched.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import can

from rdja_drivers.frame import Frame
from rdja_drivers.master.clock import SyncClock
from rdja_drivers.master.drive import Drive
from rdja_drivers.master.link import Handler

__all__ = ["MASTER_NODE_ID", "Heartbeats"]

#: The master's node id: its heartbeat's COB-ID is 0x700 + this (no drive may use it).
MASTER_NODE_ID = 0x7F
_BOOT_UP = 0x00
_OPERATIONAL = 0x05
_NMT_NAMES = {0x00: "boot-up", 0x04: "stopped", 0x05: "operational", 0x7F: "pre-operational"}


class Heartbeats:
    """The drives' heartbeats the master watches and the one it sends (see the module)."""

    #: Ticks this many SYNC periods apart mean the master itself did not run in between.
    STALL_TICKS = 20

    def __init__(self, drives: list[Drive], clock: SyncClock, period: float, factor: float) -> None:
        self._drives = drives
        self._clock = clock
        self.period = period                 # s (0: off)
        self.factor = factor
        self.timeout = period * factor       # s
        n = len(drives)
        self.watched = [False] * n           # drives whose producer the bring-up set
        self._last = [-math.inf] * n         # s: the last heartbeat of each drive
        self._since = [0.0] * n              # s: the watch's (re)start
        self._state: list[int | None] = [None] * n
        self._boots = [0] * n                # boot-up messages received
        self._boots_seen = [0] * n           # ... of them judged
        self._at: list[float] = [-math.inf] * n   # s: when the last heartbeat came (its state: _state)
        self._lost = [False] * n             # reported lost (once until it comes back)
        self._left = [False] * n             # reported not operational (once)
        self._msg = Frame(arbitration_id=0x700 + MASTER_NODE_ID, data=bytes([_OPERATIONAL]), is_extended_id=False)
        self._next_tx = -math.inf
        self._next_check = math.inf
        self._last_tick = -math.inf          # s: the tick before (a gap of STALL_TICKS periods: the master stalled)
        self._news = False                   # a boot-up or a state other than operational came
        #: A drive rebooted since the cycle started (its settings are gone: the bus must be brought up again).
        self.rebooted = False
        self.running = False                 # the cycle runs: operational is expected, losses judged
        self._expect = math.inf              # s: from then on a heartbeat must say operational

    # ---------------------------------------------------------------------------- receive

    def routes(self) -> dict[int, Handler]:
        """The receive handlers of the drives' heartbeats (0x700 + node id)."""
        return {0x700 + d.spec.node_id: self._handler(i) for i, d in enumerate(self._drives)}

    def _handler(self, i: int) -> Handler:
        clock = self._clock

        def handle(data: bytearray, timestamp: float) -> bool:
            if len(data) < 1:
                return False
            t = clock.now() if clock.lockstep or timestamp <= 0.0 else timestamp
            state = data[0] & 0x7F
            self._last[i] = max(self._last[i], t)
            self._state[i] = state
            self._at[i] = t
            self._lost[i] = False
            if state == _OPERATIONAL:
                return False
            if state == _BOOT_UP:
                self._boots[i] += 1
            self._news = True
            return False
        return handle

    def boots(self, i: int) -> int:
        """Boot-up messages of drive ``i`` received since the master was made."""
        return self._boots[i]

    def age(self, i: int, now: float) -> float:
        """s since drive ``i``'s last heartbeat (inf: none yet)."""
        return now - self._last[i]

    # ------------------------------------------------------------------------------- the watch

    def watch(self, i: int, on: bool, now: float) -> None:
        """The bring-up set drive ``i``'s producer (``on``) or could not: watched from ``now`` on, or not."""
        self.watched[i] = on and self.period > 0.0
        self._since[i] = now
        self._boots_seen[i] = self._boots[i]
        self._lost[i] = self._left[i] = False

    def start(self, now: float) -> None:
        """The cycle starts (at ``now``): the watch restarts, operational is expected from the next heartbeat."""
        self._since = [now] * len(self._drives)
        self._left = [False] * len(self._drives)
        self._expect = now + self.timeout if self.period > 0.0 else now + 1.0
        self._boots_seen = list(self._boots)
        self.rebooted = False
        self._next_tx = -math.inf
        self._next_check = now + self.timeout if self.period > 0.0 else math.inf
        self._last_tick = now
        self.running = True

    def stop(self) -> None:
        """The cycle stops: nothing more is judged (a shutdown's NMT stop is no fault)."""
        self.running = False

    def _news_of_states(self, now: float) -> list[tuple[int, str]] | None:
        """The boot-ups and the drives not in operational since the last look (at ``now``, s)."""
        if now < self._expect:               # (the drives' states just after the NMT start: not yet)
            return None
        self._news = False
        out: list[tuple[int, str]] = []
        boots, seen = self._boots, self._boots_seen
        for i, d in enumerate(self._drives):
            if boots[i] != seen[i]:
                seen[i] = boots[i]
                self.rebooted = True
                out.append((i, f"{d.map.label} rebooted (boot-up message): its settings and its home are lost; "
                               "~/init brings it up again"))
            state = self._state[i]
            if (state is not None and state not in (_OPERATIONAL, _BOOT_UP) and self._at[i] >= self._expect
                    and not self._left[i] and self.running):
                self._left[i] = True
                out.append((i, f"{d.map.label} is not in NMT operational: its heartbeat says "
                               f"{_NMT_NAMES.get(state, hex(state))}"))
        return out or None

    def tick(self, now: float, skipped: int, send: Callable[[can.Message], bool]) -> list[tuple[int, str]] | None:
        """Once a SYNC at ``now`` (s), ``skipped`` SYNCs after the one before (a stall of the cycle): the master's
        heartbeat if due; what the drives' heartbeats say, as (drive index, text) for a fault stop, or None."""
        period = self.period
        if period > 0.0 and now >= self._next_tx:
            send(self._msg)
            nxt = self._next_tx + period
            self._next_tx = nxt if nxt > now else now + period
        # The master did not run (SYNCs it skipped, or a stall inside the SYNC before, between its send and
        # this tick, which only the next SYNC counts): its watch starts again.
        gap = now - self._last_tick
        self._last_tick = now
        if skipped or gap > self.STALL_TICKS * self._clock.period:
            self._since = [max(s, now) for s in self._since]
            self._next_check = now + self.timeout
        out = self._news_of_states(now) if self._news else None
        if now < self._next_check:
            return out
        nxt = math.inf
        timeout = self.timeout
        for i, d in enumerate(self._drives):
            if not self.watched[i]:
                continue
            start = max(self._last[i], self._since[i])
            if now - start > timeout and not self._lost[i]:
                self._lost[i] = True
                seen_at = self._last[i]
                none_for = "none since the bring-up" if seen_at == -math.inf else f"none for {now - seen_at:.3g} s"
                out = (out or []) + [(i, f"heartbeat of {d.map.label} lost: {none_for} (heartbeat_period "
                                         f"{self.period:g} s x heartbeat_factor {self.factor:g})")]
            elif not self._lost[i]:
                nxt = min(nxt, start + timeout)
        self._next_check = nxt if nxt < math.inf else now + timeout
        return out
