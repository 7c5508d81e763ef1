"""Mechanical end stops of a simulated plant: a stiff, damped contact that only pushes back, and its reports.

:func:`~rdja_drivers.sim.contact.contact_torque` (from :mod:`rdja_drivers.sim.contact`) is the
contact law of every stop of the simulation (the RDJ-DA's spring stroke, the
arm's joints): beyond the range [low, high] a coordinate at x moving at v gets -k (x - high) - c v (above)
or -k (x - low) - c v (below), never pulling it further out, so the energy the stop takes is its damping's.

:class:`JointEndStops` are the arm's: each joint's stops ``margin`` beyond its URDF limits. The plant calls
:meth:`JointEndStops.torques` on a step that finds a joint beyond a stop; it records each contact, and
:meth:`JointEndStops.events` gives, once, a sentence when a joint hits its stop (naming the joint, the
angle, the limit and the speed) and one when it has left it for ``LEAVE_TIME`` s (the deepest angle, the
largest contact torque, how long), for the simulation to report as errors. Angles in rad, torques in N m.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from rdja_drivers.sim.contact import contact_torque

__all__ = ["LEAVE_TIME", "JointEndStops", "contact_torque"]

#: s out of contact before a contact counts as over (a joint bouncing on its stop is one contact).
LEAVE_TIME = 0.2


@dataclass
class _Contact:
    """One joint's contact with a stop: since when (s), the last time in contact, the deepest angle, the most torque."""

    since: float
    last: float
    deepest: float
    torque: float
    limit: float
    reported_end: bool = False


class JointEndStops:
    """End stops of the joints ``names``, ``margin`` rad beyond the URDF limits [lower, upper] (see the module)."""

    def __init__(self, names: Sequence[str], lower: Sequence[float], upper: Sequence[float], margin: float,
                 stiffness: float, damping: float) -> None:
        if not len(names) == len(lower) == len(upper):
            raise ValueError(f"one limit pair per joint: {list(names)}, {list(lower)}, {list(upper)}")
        if not (margin >= 0.0 and stiffness > 0.0 and damping >= 0.0):
            raise ValueError(f"end stops need margin >= 0, stiffness > 0, damping >= 0, got {margin}, {stiffness}, "
                             f"{damping}")
        self.names = tuple(names)
        self.limits = tuple((float(lo), float(hi)) for lo, hi in zip(lower, upper, strict=True))
        self.margin = float(margin)
        #: The stops' positions (low, high) per joint, rad.
        self.stops = tuple((lo - self.margin, hi + self.margin) for lo, hi in self.limits)
        self.stiffness = float(stiffness)
        self.damping = float(damping)
        self._contact: list[_Contact | None] = [None] * len(self.names)
        self._events: list[str] = []
        self.hits = 0

    def torques(self, t: float, theta: Sequence[float], theta_dot: Sequence[float]) -> list[float]:
        """The stops' torques on the joints at time t (s), angles theta (rad) and speeds theta_dot (rad/s)."""
        out = []
        for j, (low, high) in enumerate(self.stops):
            x, v = theta[j], theta_dot[j]
            tau = contact_torque(x, v, low, high, self.stiffness, self.damping)
            out.append(tau)
            if x > high or x < low:
                self._touch(j, t, x, v, tau, low if x < low else high)
        return out

    def _touch(self, j: int, t: float, x: float, v: float, tau: float, stop: float) -> None:
        c = self._contact[j]
        lo, hi = self.limits[j]
        limit = lo if stop < lo else hi
        if c is None or c.reported_end:
            self._contact[j] = _Contact(since=t, last=t, deepest=x, torque=abs(tau), limit=limit)
            self.hits += 1
            self._events.append(f"simulated arm: {self.names[j]} hit its end stop at {x:+.4f} rad moving at "
                                f"{v:+.3g} rad/s (URDF limit {limit:g} rad, the stop {self.margin:g} rad beyond it)")
            return
        c.last = t
        if abs(x - limit) > abs(c.deepest - limit):
            c.deepest = x
        c.torque = max(c.torque, abs(tau))

    def events(self, t: float) -> list[str]:
        """What happened at the stops since the last call, up to time t (s): sentences, each given once."""
        for j, c in enumerate(self._contact):
            if c is not None and not c.reported_end and t - c.last >= LEAVE_TIME:
                c.reported_end = True
                self._events.append(f"simulated arm: {self.names[j]} left its end stop: deepest {c.deepest:+.4f} rad "
                                    f"({abs(c.deepest - c.limit):.4f} rad beyond its URDF limit {c.limit:g} rad), "
                                    f"contact torque up to {c.torque:.3g} N m over {c.last - c.since:.2f} s")
        out, self._events = self._events, []
        return out

    def in_contact(self) -> list[str]:
        """The joints on a stop now (in contact within the last ``LEAVE_TIME`` s)."""
        return [self.names[j] for j, c in enumerate(self._contact) if c is not None and not c.reported_end]
