"""Bumpless gain changes of the impedance controller: targets move to new values along a smoothstep.

A live change of Kd, zeta or zeta1 does not switch the gains: they travel from where they are to the new
targets over ``duration`` seconds of message time (the stamps of the samples the controller steps on, so
a replayed stream ramps identically). The path is the smoothstep s(u) = 3u² - 2u³ of u = (t - t0) /
duration, whose slope is zero at both ends and at most 1.5 / duration in the middle: with the state held,
each control step changes the commanded torque by at most 1.5 h / duration of the step that switching
would give (h the sample interval).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

__all__ = ["GainRamp", "GainTargets", "smoothstep"]

#: Largest slope of :func:`smoothstep`, ds/du at u = 1/2.
SMOOTHSTEP_MAX_SLOPE = 1.5


def smoothstep(u: float) -> float:
    """3u² - 2u³ on [0, 1], clamped outside."""
    if u <= 0.0:
        return 0.0
    if u >= 1.0:
        return 1.0
    return u * u * (3.0 - 2.0 * u)


@dataclass(frozen=True)
class GainTargets:
    """What a user sets: output stiffness Kd (N m/rad) and damping ratios zeta, zeta1."""

    Kd: float
    zeta: float
    zeta1: float

    def towards(self, other: GainTargets, s: float) -> GainTargets:
        """The point s in [0, 1] of the straight path from self to other."""
        return GainTargets(Kd=self.Kd + s * (other.Kd - self.Kd),
                           zeta=self.zeta + s * (other.zeta - self.zeta),
                           zeta1=self.zeta1 + s * (other.zeta1 - self.zeta1))


@dataclass(frozen=True)
class GainRamp:
    """A ramp from ``start`` to ``end`` over ``duration`` s, anchored at the first sample time t0 after it began."""

    start: GainTargets
    end: GainTargets
    duration: float
    t0: float | None = None

    def __post_init__(self) -> None:
        if not (math.isfinite(self.duration) and self.duration > 0.0):
            raise ValueError(f"ramp duration must be finite and > 0 s, got {self.duration}")

    def anchored(self, t: float) -> GainRamp:
        """The ramp with t0 = t if it has not started yet."""
        return self if self.t0 is not None else replace(self, t0=t)

    def progress(self, t: float) -> float:
        """u = (t - t0) / duration clamped to [0, 1] (0 before the ramp is anchored)."""
        if self.t0 is None:
            return 0.0
        u = (t - self.t0) / self.duration
        return 1.0 if u >= 1.0 - 1e-9 else max(0.0, u)   # the last sample ends it despite rounding

    def value(self, t: float) -> GainTargets:
        """The targets at message time t."""
        return self.start.towards(self.end, smoothstep(self.progress(t)))

    def done(self, t: float) -> bool:
        return self.progress(t) >= 1.0
