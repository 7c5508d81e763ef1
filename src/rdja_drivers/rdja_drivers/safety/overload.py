"""A load the drives cannot balance: a drive holding its torque limit while its actuator runs the other way.

A drive whose measured torque stays at its limit (N tau_max, eq. 46) while its actuator moves against that
torque, and no slower, for :data:`OVERLOAD_TIME` s (or for :data:`OVERLOAD_QUICK` s in which the speed grows
to :data:`OVERLOAD_GROWTH` times what it was: a load far beyond the drive, which may reach the end stop within
the 20 ms), is not braking a motion it will stop: the load beats it. Braking hard in an ordinary motion (a
stop, a reversal) decelerates within its braking distance, so the speed falls; here it does not. An actuator
a spring holds (the RDJ-DA's actuator 2, eq. 39) is judged by the slow rule alone: its spring turns any motion
round within a quarter of its period (5.5 ms), so a quick gain in speed there is the spring's swing. That is
an overload, whatever the drives are doing (following the controller, or holding in a stop): no control can
hold the joint, and only the mechanism (the RDJ-DA's output end stops) ends the motion.
:class:`OverloadMonitor` reports it once per episode, naming the drive, its torque and limit, the speed and,
for the RDJ-DA, the least output torque that beats that actuator ((|tau_A,max| + K_r stroke) / |J_i|, eq. 3
and 39: actuator 1 holds 41.5 N m / (1/3) = 125 N m at the output, actuator 2 with its springs 245 N m).
ROS-free, once a sample.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from rdja_drivers.safety.joint_limits import Channel

__all__ = ["OVERLOAD_GROWTH", "OVERLOAD_QUICK", "OVERLOAD_SHARE", "OVERLOAD_SPEED", "OVERLOAD_TIME",
           "OverloadMonitor"]

#: How long a drive must hold its limit against a motion that does not slow down, s.
OVERLOAD_TIME = 0.02
#: ... or how long, s, while the speed grows to OVERLOAD_GROWTH times its value at the start (at 500 N m on the
#: RDJ-DA's output actuator 1 gains 20-40 rad/s a millisecond, 50 to 170 rad/s in 3 ms, and the output meets
#: its end stop after 30 ms; the drives' hold saturating under 100 N m, which it then holds, gains 40 %).
OVERLOAD_QUICK = 0.005
OVERLOAD_GROWTH = 3.0
#: Sample stamps are whole ns: durations this close to a bound are at it, s.
_STAMP_SLACK = 1e-6
#: Share of the torque limit that counts as at it (the measured torque is quantised to 1/1000 of rated).
OVERLOAD_SHARE = 0.98
#: Actuator speed, rad/s, below which the actuator is not moving (a few encoder counts a SYNC).
OVERLOAD_SPEED = 0.1


@dataclass(frozen=True)
class _Watched:
    """One drive watched: its index in the samples, name, torque limit N m, output coefficient J_i (0: none),
    and what a spring on its actuator holds at the end of its stroke, N m (0: no spring)."""

    index: int
    name: str
    limit: float
    output_coeff: float
    spring: float = 0.0


class OverloadMonitor:
    """Overloads of the drives of one mechanism (see the module)."""

    def __init__(self, channels: Sequence[Channel]) -> None:
        output = next((ch for ch in channels if ch.coeffs and ch.actuator < 0), None)
        self._watched = tuple(
            _Watched(ch.actuator, ch.limit.name, float(ch.limit.effort),
                     float(output.coeffs[ch.actuator]) if output is not None else 0.0,
                     ch.stiffness * max(abs(ch.limit.upper or 0.0), abs(ch.limit.lower or 0.0)))
            for ch in channels if ch.actuator >= 0 and ch.limit.effort is not None and ch.limit.effort > 0.0)
        self._runs: list[tuple[float, float] | None] = [None] * len(self._watched)   # (start s, |v| then)
        self.report = ""               # the overload of this episode, until reset

    def observe(self, stamp: float, velocity: Sequence[float], effort: Sequence[float]) -> str:
        """One sample (stamp s, actuator velocities rad/s, measured torques N m): the overload it completes
        (a sentence), once per episode; "" otherwise."""
        found = ""
        runs = self._runs
        for k, w in enumerate(self._watched):
            tau, v = float(effort[w.index]), float(velocity[w.index])
            against = abs(tau) >= OVERLOAD_SHARE * w.limit and abs(v) >= OVERLOAD_SPEED and tau * v < 0.0
            run = runs[k]
            if not against:
                runs[k] = None
            elif run is None or abs(v) < run[1]:     # (slower than at its start: braking a motion it stops)
                runs[k] = (stamp, abs(v))
            elif not self.report and not found:
                lasted = stamp - run[0] + _STAMP_SLACK
                if lasted >= OVERLOAD_TIME or (not w.spring and lasted >= OVERLOAD_QUICK
                                               and abs(v) >= OVERLOAD_GROWTH * run[1]):
                    found = self._say(w, tau, v, stamp - run[0])
        if found:
            self.report = found
        return found

    @staticmethod
    def _say(w: _Watched, tau: float, v: float, lasted: float) -> str:
        text = (f"overload: {w.name} holds {tau:+.4g} N m, its torque limit {w.limit:g} N m (eq. 46), and moves the "
                f"other way at {v:+.3g} rad/s, no slower for {lasted * 1e3:.0f} ms: the load exceeds what the joint "
                "can hold")
        if w.output_coeff:
            held = "its limit" if not w.spring else "its limit and its springs"
            text += f" (at the output more than {(w.limit + w.spring) / abs(w.output_coeff):.4g} N m, {held} / J)"
        return text + "; the mechanism's end stop takes it"

    def reset(self) -> None:
        """A new episode (after a recovery): nothing reported, nothing running."""
        self._runs = [None] * len(self._watched)
        self.report = ""
