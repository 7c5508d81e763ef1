"""Heartbeats of an emulated drive (the CiA 301 heartbeat protocol): its producer and its consumers.

Producer: with 0x1017 (producer heartbeat time, ms) non-zero, the drive sends its NMT state on COB-ID
0x700 + node id every that many ms. Consumers: each entry of 0x1016 (UNSIGNED32: bits 16-23 a node id,
bits 0-15 its heartbeat time in ms; 0 in either: unused) watches that node's heartbeat; the watch starts
at the first heartbeat received from it (CiA 301: "the monitoring starts after the reception of the
first heartbeat") and a heartbeat overdue by more than the time is a heartbeat event, once until the
node's heartbeat comes back. The drive reacts to it as a fault (EMCY 0x8130 "life guard error or
heartbeat error"), so drives whose master dies stop by themselves. Two entries for the same node are
refused (SDO abort 0x06040043). Times in s on the simulation's clock.
"""

from __future__ import annotations

import math
import struct

from rdja_drivers.sdo import SDO_ABORT
from rdja_drivers.sim.od_server import CanFrame, SdoAbortError, int_of

__all__ = ["HEARTBEAT_EVENT", "Heartbeat"]

#: EMCY error code of a heartbeat event (CiA 301 emergency error codes: life guard error or heartbeat error).
HEARTBEAT_EVENT = 0x8130


class Heartbeat:
    """A drive's heartbeat producer (0x1017) and its consumers (0x1016 sub 1..``consumers``)."""

    def __init__(self, node_id: int, consumers: int) -> None:
        self.id = node_id
        self.size = consumers
        self.reset()

    def reset(self) -> None:
        """After a reset of communication: no heartbeat produced, none consumed."""
        self.producer_ms = 0
        self.entries = [0] * self.size       # 0x1016 sub 1..n as written
        self._last_tx = -math.inf
        self._last_rx: dict[int, float] = {}  # node id -> time of its last heartbeat, from the first one on
        self._expired: set[int] = set()

    # ---------------------------------------------------------------------------------- SDO

    def read(self, index: int, sub: int) -> bytes:
        if index == 0x1017 and sub == 0:
            return struct.pack("<H", self.producer_ms)
        if index == 0x1016 and sub == 0:
            return struct.pack("<B", self.size)
        if index == 0x1016 and 1 <= sub <= self.size:
            return struct.pack("<I", self.entries[sub - 1])
        raise SdoAbortError(SDO_ABORT["no_subindex"])

    def write(self, index: int, sub: int, data: bytes) -> None:
        if index == 0x1017 and sub == 0:
            self.producer_ms = int_of(data, 2, False)
            return
        if index == 0x1016 and sub == 0:
            raise SdoAbortError(SDO_ABORT["read_only"])
        if index == 0x1016 and 1 <= sub <= self.size:
            self.set_consumer(sub, int_of(data, 4, False))
            return
        raise SdoAbortError(SDO_ABORT["no_subindex"])

    def set_consumer(self, sub: int, entry: int) -> None:
        """0x1016 sub ``sub`` = ``entry`` (node id << 16 | time in ms); a second entry for a node is refused."""
        node, ms = (entry >> 16) & 0xFF, entry & 0xFFFF
        if entry >> 24:
            raise SdoAbortError(SDO_ABORT["range"])
        if node and ms and any(i != sub - 1 and (e >> 16) & 0xFF == node and e & 0xFFFF
                               for i, e in enumerate(self.entries)):
            raise SdoAbortError(SDO_ABORT["incompatible"])
        self.entries[sub - 1] = entry
        self._last_rx.pop(node, None)        # the watch starts again at the node's next heartbeat
        self._expired.discard(node)

    def _times(self) -> dict[int, float]:
        """The nodes watched and their heartbeat times, s."""
        return {(e >> 16) & 0xFF: (e & 0xFFFF) * 1e-3 for e in self.entries if (e >> 16) & 0xFF and e & 0xFFFF}

    # ------------------------------------------------------------------------------- frames

    def receive(self, can_id: int, t: float) -> None:
        """A heartbeat (or boot-up) frame on ``can_id`` (0x700 + node id) at ``t``."""
        node = can_id - 0x700
        if node in self._times():
            self._last_rx[node] = t
            self._expired.discard(node)

    def produce(self, t: float, nmt_state: int) -> list[CanFrame]:
        """The drive's own heartbeat, if due at ``t``."""
        if self.producer_ms and t - self._last_tx >= self.producer_ms * 1e-3:
            self._last_tx = t
            return [(0x700 + self.id, bytes([nmt_state]))]
        return []

    def expired(self, t: float) -> list[int]:
        """The nodes whose heartbeat became overdue by ``t`` (each once until it comes back)."""
        if not self._last_rx:
            return []
        out = []
        for node, period in self._times().items():
            last = self._last_rx.get(node)
            if last is not None and node not in self._expired and t - last > period:
                self._expired.add(node)
                out.append(node)
        return out

    def shift(self, gap: float) -> None:
        """Move every timer on by ``gap`` s (the simulation skipped that much time)."""
        self._last_tx += gap
        for node in self._last_rx:
            self._last_rx[node] += gap
