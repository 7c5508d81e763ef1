"""Smooth force profiles in the arm's time: what a measurement applies at the end effector.

The simulated arm is lightly damped (its modes near 3-9 rad/s ring for seconds), so every force change is
a C² transition (:func:`smootherstep`, zero rate and acceleration at both ends) that excites the modes
little when it lasts longer than their periods, and the yield ramp (:class:`YieldRamp`) joins its fast
approach to its slow part without a kink in the rate. A profile maps a time t (s) to a force (N, x and y,
base frame); :meth:`Profile.end` is when it stops changing.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np
import numpy.typing as npt

__all__ = ["Constant", "Piecewise", "Profile", "Transition", "YieldRamp", "smootherstep"]

Vec = npt.NDArray[np.float64]


def smootherstep(u: float) -> float:
    """6u⁵ − 15u⁴ + 10u³ on [0, 1] (0 before, 1 after): C², zero rate and acceleration at both ends."""
    if u <= 0.0:
        return 0.0
    if u >= 1.0:
        return 1.0
    return u * u * u * (10.0 + u * (6.0 * u - 15.0))


class Profile(Protocol):
    """A force (N, base frame) over the arm's time (s)."""

    def force(self, t: float) -> Vec: ...

    def end(self) -> float: ...


@dataclass(frozen=True)
class Constant:
    """A force held from ``start`` on."""

    value: tuple[float, float]
    start: float = 0.0

    def force(self, t: float) -> Vec:
        return np.array(self.value)

    def end(self) -> float:
        return self.start


@dataclass(frozen=True)
class Transition:
    """From force ``a`` to force ``b`` (N) along a smootherstep over ``duration`` s from ``start`` s."""

    a: tuple[float, float]
    b: tuple[float, float]
    start: float
    duration: float

    def __post_init__(self) -> None:
        if not (math.isfinite(self.duration) and self.duration > 0.0):
            raise ValueError(f"duration: must be > 0 s, got {self.duration}")

    def force(self, t: float) -> Vec:
        s = smootherstep((t - self.start) / self.duration)
        a = np.array(self.a)
        return a + s * (np.array(self.b) - a)

    def end(self) -> float:
        return self.start + self.duration


@dataclass(frozen=True)
class Piecewise:
    """Transitions one after another (each from where the one before ended): before the first the first's
    start force, after the last the last's end force."""

    parts: tuple[Transition, ...]

    def __post_init__(self) -> None:
        if not self.parts:
            raise ValueError("a piecewise profile needs at least one transition")
        for a, b in zip(self.parts, self.parts[1:], strict=False):
            if b.start < a.end() - 1e-9 or b.a != a.b:
                raise ValueError(f"transitions must follow one another: {a} then {b}")

    def force(self, t: float) -> Vec:
        part = self.parts[0]
        for p in self.parts:
            if p.start > t:
                break
            part = p
        return part.force(t)

    def end(self) -> float:
        return self.parts[-1].end()


@dataclass(frozen=True)
class YieldRamp:
    """A force along the unit ``direction``, its magnitude ramped for a yield search (N, s).

    The magnitude rises along a smootherstep to ``approach`` x ``plan`` N over ``approach_time`` s, and a slow
    linear part of ``rate`` x ``plan`` N/s joins it (a quadratic start over ``blend`` s, so the rate has no
    kink) from ``join`` of the approach on, until ``ceiling`` x ``plan`` N: the measurement's resolution is in
    the slow part, which lies where the yield is expected. ``plan`` (N) is where it is expected.
    """

    direction: tuple[float, float]
    plan: float
    start: float
    approach: float = 0.8
    approach_time: float = 3.5
    rate: float = 0.05
    join: float = 0.6
    blend: float = 0.8
    ceiling: float = 1.5

    def __post_init__(self) -> None:
        if not (math.isfinite(self.plan) and self.plan > 0.0):
            raise ValueError(f"plan: the expected yield must be > 0 N, got {self.plan}")
        if not math.isclose(math.hypot(*self.direction), 1.0, rel_tol=1e-9):
            raise ValueError(f"direction: must be a unit vector, got {self.direction}")

    def magnitude(self, t: float) -> float:
        """|F| at t, N (0 before ``start``)."""
        u = t - self.start
        if u <= 0.0:
            return 0.0
        T, tb = self.approach_time, self.blend * self.approach_time
        lin = u - self.join * T
        ramp = 0.0 if lin <= 0.0 else (lin * lin / (2.0 * tb) if lin < tb else lin - 0.5 * tb)
        value = self.plan * (self.approach * smootherstep(u / T) + self.rate * ramp)
        return min(value, self.ceiling * self.plan)

    def force(self, t: float) -> Vec:
        return self.magnitude(t) * np.array(self.direction)

    def slow_from(self) -> float:
        """When the approach is over and the slow part alone raises the force, s."""
        return self.start + self.approach_time

    def end(self) -> float:
        """When the magnitude reaches the ceiling, s."""
        T, tb = self.approach_time, self.blend * self.approach_time
        # after the approach: approach + rate (u - join T - tb / 2) = ceiling
        return self.start + max(T, self.join * T + 0.5 * tb + (self.ceiling - self.approach) / self.rate)
