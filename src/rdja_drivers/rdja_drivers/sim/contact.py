"""A stiff, damped, one-sided contact: a hard stop as the simulated plants model it.

Beyond ``upper`` (below ``lower``) a spring ``stiffness`` and a damper ``damping`` push the coordinate back,
and only back: the torque never pulls it into the stop (a contact cannot hold on), so the energy the stop
takes is its damping's, not a clamp's. Inside the range: no torque.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = ["ContactStop", "contact_torque"]


def contact_torque(x: float, v: float, low: float, high: float, stiffness: float, damping: float) -> float:
    """The stop's torque (N m) on a coordinate at x (rad) moving at v (rad/s): zero inside [low, high], a
    stiff damped contact beyond, which only ever pushes back (the contact law of every stop of the simulation)."""
    if x > high:
        return min(0.0, -stiffness * (x - high) - damping * v)
    if x < low:
        return max(0.0, -stiffness * (x - low) - damping * v)
    return 0.0


@dataclass(frozen=True)
class ContactStop:
    """Stops at ``lower`` and ``upper`` (rad), contact stiffness (N m/rad) and damping (N m s/rad)."""

    lower: float
    upper: float
    stiffness: float
    damping: float

    def __post_init__(self) -> None:
        if not self.lower < self.upper:
            raise ValueError(f"a stop's lower end {self.lower} must be below its upper end {self.upper}")
        if not (math.isfinite(self.stiffness) and self.stiffness > 0.0):
            raise ValueError(f"a stop's stiffness must be finite and > 0, got {self.stiffness}")
        if not (math.isfinite(self.damping) and self.damping >= 0.0):
            raise ValueError(f"a stop's damping must be finite and >= 0, got {self.damping}")

    def torque(self, q: float, v: float) -> float:
        """Contact torque at position ``q`` rad and speed ``v`` rad/s, N m (zero inside the range)."""
        return contact_torque(q, v, self.lower, self.upper, self.stiffness, self.damping)

    def clear(self, q: float, v: float, h: float) -> bool:
        """Whether ``q`` moving at ``v`` stays out of contact for ``h`` s at that speed."""
        reach = abs(v) * h
        return self.lower < q - reach and q + reach < self.upper

    def compliance(self, load: float) -> float:
        """How far beyond the stop a static load of ``load`` N m presses the coordinate, rad."""
        return abs(load) / self.stiffness
