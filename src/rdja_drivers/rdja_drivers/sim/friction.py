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

import math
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

    #: Most projected Gauss-Seidel passes over the coupled points (one is exact for a single point; the passes
    #: end early once one changes nothing).
    PASSES = 4

    def __init__(self, points: Sequence[FrictionPoint]) -> None:
        self.points = tuple(p for p in points if p.friction.dry)
        self.passes = 1 if len(self.points) == 1 else self.PASSES
        # Per point, as plain floats (this runs every 0.1 ms substep): the ZOH input column, the coordinate's
        # coefficients, F_C, F_S - F_C and 1 / v_S (0: no Stribeck breakaway).
        self._plain = tuple((4 + p.column, p.c1, p.c2, p.friction.coulomb,
                             p.friction.static - p.friction.coulomb,
                             1.0 / p.friction.stribeck_velocity if p.friction.stribeck_velocity > 0.0 else 0.0)
                            for p in self.points)

    def __bool__(self) -> bool:
        return bool(self.points)

    def correct(self, rows: Rows, start: list[float], end: list[float]) -> list[float]:
        """The state at the end of a substep with the friction torques held over it: ``end`` is the ZOH step's
        without them (from ``start``), ``rows`` that step's [Phi Gamma]."""
        a, b, c, d = rows
        q1, q2, v1, v2 = end
        w1, w2 = start[2], start[3]
        exp = math.exp
        caps = []
        for _, c1, c2, coulomb, breakaway, inv_vs in self._plain:     # Friction.dry_torque, written out
            x = (c1 * w1 + c2 * w2) * inv_vs
            caps.append(coulomb + breakaway * exp(-x * x) if breakaway > 0.0 else coulomb)
        applied = [0.0] * len(caps)
        for _ in range(self.passes):
            moved = False
            for k, (j, c1, c2, _, _, _) in enumerate(self._plain):
                gv1, gv2 = c[j], d[j]
                before = applied[k]
                target = before - (c1 * v1 + c2 * v2) / (c1 * gv1 + c2 * gv2)    # the torque that stops it
                cap = caps[k]
                new = target if -cap <= target <= cap else (cap if target > 0.0 else -cap)
                change = new - before
                if change != 0.0:
                    applied[k] = new
                    q1 += change * a[j]
                    q2 += change * b[j]
                    v1 += change * gv1
                    v2 += change * gv2
                    moved = True
            if not moved:
                break
        return [q1, q2, v1, v2]
