"""The stamp rules of a user's set-point (``rdja/reference``, ``arm/equilibrium``): what is "now", what is
refused, and what one refusal or acceptance changes for the next.

A set-point's header stamp says when it was given, on the clock of the node that takes it (the wall clock,
or the simulation's ``/clock`` with ``use_sim_time``). :class:`SetpointGate` judges it against that
node's clock ``now``:

* **stamp 0 means now**: an unset header (``ros2 topic pub`` sends one) is a set-point given on arrival;
* **a stamp before 1970** (negative) is refused;
* **a stamp beyond now + max_ahead** (default :data:`MAX_AHEAD`, 0.5 s: clock skew between hosts that
  keep their clocks synchronised is far less) is refused: a clock that is wrong, another clock, or a
  saturated 32-bit stamp (2^31 s, 2038);
* **a stamp older than the last set-point taken** is refused: a copy that arrived late (from a second
  reader, a resent transient-local sample) never undoes a newer set-point. The last set-point taken counts
  at its stamp, but never later than the ``now`` it was taken at: a stamp a little ahead of the clock
  (within ``max_ahead``) does not make the set-points given after it, stamped with a clock a little
  behind, look older than it.

A refusal changes nothing: no stamp is remembered from a set-point that was not taken, so one wrong stamp
never locks out the set-points after it. :meth:`SetpointGate.forget` (a node's ``~/resume``) forgets the
last stamp: a user whose clock went back is taken again. ROS-free: the node passes the stamps and its
clock's time in ns.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = ["MAX_AHEAD", "Admission", "SetpointGate"]

#: How far ahead of the node's clock a set-point may be stamped, s.
MAX_AHEAD = 0.5


@dataclass(frozen=True)
class Admission:
    """A set-point's stamp judged: ``stamp_ns`` the time it counts at (now for an unset stamp), ``reason``
    why it is refused ("" when it is not)."""

    stamp_ns: int
    reason: str = ""


class SetpointGate:
    """The stamp rules of one set-point input (see the module); ``max_ahead`` in s."""

    def __init__(self, what: str = "set-point", max_ahead: float = MAX_AHEAD) -> None:
        if not (math.isfinite(max_ahead) and max_ahead >= 0.0):
            raise ValueError(f"max_ahead must be finite and >= 0 s, got {max_ahead}")
        self.what = what
        self.max_ahead_ns = round(max_ahead * 1e9)
        self.last_ns: int | None = None     # when the last set-point taken counts, ns (None: none yet)
        self.refused = 0

    def judge(self, stamp_ns: int, now_ns: int) -> Admission:
        """The stamp of a set-point that arrives at ``now_ns`` (the node's clock, ns) judged; changes nothing."""
        if stamp_ns == 0:
            return Admission(now_ns)
        if stamp_ns < 0:
            return Admission(stamp_ns, f"stamp {stamp_ns * 1e-9:.9g} s is before 1970")
        ahead = stamp_ns - now_ns
        if ahead > self.max_ahead_ns:
            return Admission(stamp_ns, f"stamp {stamp_ns * 1e-9:.9g} s is {ahead * 1e-9:.4g} s ahead of this "
                             f"node's clock ({now_ns * 1e-9:.9g} s; at most {self.max_ahead_ns * 1e-9:g} s ahead: "
                             "stamp with the node's clock, or leave the stamp 0 for now)")
        last = self.last_ns
        if last is not None and stamp_ns < last:
            return Admission(stamp_ns, f"stamp {stamp_ns * 1e-9:.9g} s is older than the last {self.what}'s "
                             f"{last * 1e-9:.9g} s")
        return Admission(stamp_ns)

    def take(self, admission: Admission, now_ns: int) -> None:
        """The set-point judged ``admission`` (without a reason) was taken at ``now_ns``: later ones must not
        be older than it (counted at most at ``now_ns``)."""
        if admission.reason:
            raise ValueError(f"a refused {self.what} cannot be taken: {admission.reason}")
        self.last_ns = min(admission.stamp_ns, now_ns)

    def offer(self, stamp_ns: int, now_ns: int, value_reason: str | None = None) -> str:
        """Judge a set-point arriving at ``now_ns`` and take it unless its stamp or ``value_reason`` (why its
        values are refused, None if they are not) refuses it; the reason it was refused ("" if taken)."""
        admission = self.judge(stamp_ns, now_ns)
        why = admission.reason or value_reason or ""
        if why:
            self.refuse()
        else:
            self.take(admission, now_ns)
        return why

    def refuse(self) -> None:
        """Count a refusal (the stamp or the set-point's values); nothing else changes."""
        self.refused += 1

    def forget(self) -> None:
        """Forget the last stamp taken: the next set-point is judged against the clock alone."""
        self.last_ns = None
