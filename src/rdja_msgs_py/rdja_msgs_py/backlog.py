"""Samples that waited in a transport backlog: stale states a 1 kHz reader must not act on.

A reader starved of CPU (separate processes on a loaded two-core host) falls behind its stream, and the
samples it has not taken wait in the DDS transport (shared memory, UDP socket buffers), not in the
CONTROL QoS's history of 5: on this host a chain of separate processes kept 75–80 % of the 1 kHz rate
after a stall and answered samples ever older (0.2–0.25 s more every second, 1.7 s after some seconds),
which the driver refuses as stale, so the joint stayed held for 20 s. A state that old is no state.

:class:`BacklogGuard` tells such a sample by its age on the reader's clock, ``now - stamp``, against the
smallest age of the last ``window`` s of samples: a stream's age is its transport latency plus whatever
offset its clock has from the reader's (a bag replayed with its recorded stamps, a simulation's clock),
constant while the reader keeps up; a sample ``max_excess`` s older than that has waited behind others.
Dropping those is fast, so a reader that drops them catches up with its stream at once. A backlog that
grows more slowly than ``max_excess`` per ``window`` (0.05 s a second by default) is not seen: the
window's minimum rises with it. (A 10 s window, tried on 2026-12-17, did not let a starved separate chain
catch up either, and with it a clean-clone run on a loaded host failed the ``rdja-stack --separate``
test, which needs 500 joint states in 40 s, while the estimator dropped samples 0.4-0.9 s old.)
Stamps more than a day from the reader's clock are another clock's (simulated time from zero, an old
bag): not judged.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable

__all__ = ["BacklogGuard"]

_DAY_NS = 86_400 * 1_000_000_000


class BacklogGuard:
    """Whether a sample waited in a backlog (see the module): ``max_excess`` and ``window`` in s."""

    def __init__(self, max_excess: float = 0.1, window: float = 2.0) -> None:
        if not (max_excess > 0.0 and window > 0.0):
            raise ValueError(f"max_excess and window must be > 0 s, got {max_excess}, {window}")
        self.max_excess_ns = round(max_excess * 1e9)
        self.window_ns = round(window * 1e9)
        self._ages: deque[tuple[int, int]] = deque()   # (reader time, age) ns, ages increasing
        self.dropped = 0

    def reason(self, stamp_ns: int, now_ns: int) -> str | None:
        """Why the sample stamped ``stamp_ns``, taken at ``now_ns`` (the reader's clock), is a backlog's
        (None: it is not, or its stamp is another clock's)."""
        age = now_ns - stamp_ns
        if age > _DAY_NS or age < -_DAY_NS:
            return None
        ages = self._ages
        while ages and ages[-1][1] >= age:          # the window's minimum stays at the front
            ages.pop()
        ages.append((now_ns, age))
        oldest = now_ns - self.window_ns
        while ages[0][0] < oldest:
            ages.popleft()
        excess = age - ages[0][1]
        if excess <= self.max_excess_ns:
            return None
        self.dropped += 1
        return (f"stamp {stamp_ns * 1e-9:.6f} s is {age * 1e-9:.3f} s old, {excess * 1e-9:.3f} s more than the "
                f"stream's latency of the last {self.window_ns * 1e-9:g} s: a sample that waited in a backlog")

    def reason_for(self, data: object, stamp_ns: int, now_ns: Callable[[], int]) -> str | None:
        """:meth:`reason` for a sample that came over a transport (``data`` serialized: bytes), at the
        reader's clock ``now_ns()``; a sample handed over in-process (any other object) waited in no
        backlog and is not judged (nor the clock read)."""
        if type(data) is not bytes:
            return None
        return self.reason(stamp_ns, now_ns())
