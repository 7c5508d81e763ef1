"""Dry friction of the simulated RDJ-DA (Coulomb with a Stribeck breakaway), integrated implicitly.

Each friction point is a coordinate c · q_A (motor i: c = e_i on the actuator side, the motor's friction
seen through its gear N_i; the output: c = J, eq. 3) where a torque F acts along cᵀ. Over one substep h
the plant is stepped by its exact ZOH map (eq. 40-41, viscous friction included there: it is linear),
then each point's friction is the torque, held over the step, that stops the coordinate at the step's end,
capped at what dry friction can give:

    F = clamp(-v_end / a, -F_max, F_max),   a = c · Gamma_v c,   F_max = F_C + (F_S - F_C) exp(-(v0 / v_S)^2)

with v_end the coordinate's speed at the step's end without this friction, a its speed per unit torque
held over the step (Gamma_v: the velocity rows of the ZOH input matrix) and v0 its speed at the step's
start. This is the implicit (time-stepping) Coulomb law: a coordinate the other torques cannot move past
the breakaway F_S stays exactly at rest (stick), one that moves is braked by F_C and is never reversed by
its friction (the torque is at most what stops it), so the step is stable for any friction and any h,
without the stiff smooth-sign law that an explicit 0.1 ms step would need a tiny slope for. The points
are coupled through M_A: a few projected Gauss-Seidel passes settle them together. ROS-free.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from rdja_description.rdja.plant_file import Friction

__all__ = ["DryFriction", "FrictionPoint"]

#: ZOH rows: for each state (q_A1, q_A2e, q_A1', q_A2'), Phi's 4 entries then Gamma's 3 (tau_Am1, tau_Am2, tau_E).
Rows = tuple[tuple[float, ...], ...]


@dataclass(frozen=True)
class FrictionPoint:
    """Where friction acts: ``column`` of the ZOH input (0, 1: actuator torques; 2: the output torque, through
    Jᵀ), the coordinate's speed c1 q_A1' + c2 q_A2', and its friction in the coordinate's units."""

    column: int
    c1: float
    c2: float
    friction: Friction


class DryFriction:
    """The dry-friction correction of one ZOH substep (see the module)."""

    #: Projected Gauss-Seidel passes over the coupled points (one is exact for a single point).
    PASSES = 4

    def __init__(self, points: Sequence[FrictionPoint]) -> None:
        self.points = tuple(p for p in points if p.friction.dry)
        self.passes = 1 if len(self.points) == 1 else self.PASSES

    def __bool__(self) -> bool:
        return bool(self.points)

    def correct(self, rows: Rows, start: list[float], end: list[float]) -> list[float]:
        """The state at the end of a substep with the friction torques held over it: ``end`` is the ZOH step's
        without them (from ``start``), ``rows`` that step's [Phi Gamma]."""
        a, b, c, d = rows
        q1, q2, v1, v2 = end
        w1, w2 = start[2], start[3]
        caps = [p.friction.dry_torque(p.c1 * w1 + p.c2 * w2) for p in self.points]
        applied = [0.0] * len(self.points)
        for _ in range(self.passes):
            for k, p in enumerate(self.points):
                j = 4 + p.column
                gain = p.c1 * c[j] + p.c2 * d[j]       # the coordinate's speed per N m held over the step
                target = applied[k] - (p.c1 * v1 + p.c2 * v2) / gain
                cap = caps[k]
                new = target if -cap <= target <= cap else (cap if target > 0.0 else -cap)
                change = new - applied[k]
                if change != 0.0:
                    applied[k] = new
                    q1 += change * a[j]
                    q2 += change * b[j]
                    v1 += change * c[j]
                    v2 += change * d[j]
        return [q1, q2, v1, v2]
