"""The SYNC clock: the index of the SYNCs sent, when each was sent and stamped, the periods between them.

The master's time (``now``) is computed here and nowhere else: the wall clock (``time.time``, s since
the epoch), or in lockstep (SYNCs sent) x ``period``, the clock of the simulated plant. The rings are
written once a SYNC by :meth:`SyncClock.advance` and :meth:`SyncClock.after_send` (Python lists: a float
in and out of a numpy array costs more) and read by the decoding (the interval a velocity is
differentiated over) and the sample (its stamp).
"""

from __future__ import annotations

import time

__all__ = ["SyncClock"]


class SyncClock:
    """Index, times and stamps of the SYNCs, the period statistics, and ``now`` (see the module)."""

    #: SYNC times kept to pair late TPDOs with the SYNC they sampled.
    RING = 4096
    #: Cycles kept for the period statistics.
    PERIOD_WINDOW = 4096

    def __init__(self, period: float, lockstep: bool) -> None:
        self.period = period                          # s
        self.lockstep = lockstep
        #: The master's time, s: ``time.time`` itself in wall clock (no call layer), else lockstep time.
        self.now = self._lockstep_now if lockstep else time.time
        self.index = 0                                # SYNCs sent (never reset: the lockstep clock)
        self.perf = [0.0] * self.RING                 # perf_counter of SYNC k at k mod RING, s
        self.stamp = [0.0] * self.RING                # stamp of SYNC k (now() at k), s
        self.periods = [0.0] * self.PERIOD_WINDOW     # perf_counter intervals between SYNCs, s
        self.cycles = 0                               # periods measured (SYNCs sent after the first)
        self._t_last: float | None = None

    def _lockstep_now(self) -> float:
        return self.index * self.period

    def restart(self) -> None:
        """A cycle starts: the next SYNC's period is not measured from the last cycle's."""
        self._t_last = None

    def advance(self) -> None:
        """SYNC k+1 is about to be sent: its index, perf_counter time and stamp."""
        index = self.index = self.index + 1
        k = index % self.RING
        self.perf[k] = time.perf_counter()
        self.stamp[k] = self.now()

    def after_send(self, sent: bool) -> float:
        """The SYNC went out (``sent``) or not (its index is taken back); the period since the one before is
        counted; the perf_counter time after the send, s."""
        if not sent:
            self.index -= 1
        t = time.perf_counter()
        last = self._t_last
        if last is not None:
            cycles = self.cycles
            self.periods[cycles % self.PERIOD_WINDOW] = t - last
            self.cycles = cycles + 1
        self._t_last = t
        return t
