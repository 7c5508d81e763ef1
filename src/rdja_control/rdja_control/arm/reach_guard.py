"""The 1m2b arm controller's guard on its set-point moves: none may swing a joint beyond its URDF limits.

A move of the set-points from m0 to m1 at the rate limit has a reach, the joint angles the links may swing
to on the way ([1m2b] springs, :mod:`rdja_description.arm.overshoot` eq. 4, from the joints' measured angles
and speeds); :meth:`ReachGuard.check` refuses one whose reach leaves the URDF range with
:class:`UnsafeMoveError`, a sentence naming the joint, the angle, the limit and the margin. A joint measured
outside its range already (on its end stop after a push) is checked against the other limit only: its swing
from there, the stop's side, is the stop's to take, and a move that brings it back is not refused for
where it starts. :meth:`ReachGuard.fitting_speed` finds
the fastest rate limit up to a given one at which a move fits (the reach grows with the speed, eq. 3), for
the move back to the equilibrium after a stop. ROS-free.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import numpy.typing as npt

from rdja_description.arm.overshoot import MoveReach, OvershootModel
from rdja_description.arm.structure import ArmStructure
from rdja_description.arm.urdf import JOINTS, ArmModel
from rdja_description.joint_limits import position_limits
from rdja_description.params import ArmParams

__all__ = ["ReachGuard", "UnsafeMoveError"]

Vec = npt.NDArray[np.float64]

#: Bisection steps of :meth:`ReachGuard.fitting_speed` (the speed to 2^-12 of the rate limit).
SPEED_STEPS = 12


class UnsafeMoveError(ValueError):
    """A move of the set-points whose reach leaves a joint's URDF range."""


class ReachGuard:
    """Checks set-point moves against the joints' URDF ranges (rad) with the overshoot model (see the module)."""

    def __init__(self, model: OvershootModel, names: Sequence[str], lower: Sequence[float],
                 upper: Sequence[float]) -> None:
        if not (len(names) == len(lower) == len(upper) == 2):
            raise ValueError(f"need two joints' names and limits, got {list(names)}, {list(lower)}, {list(upper)}")
        self.model = model
        self.names = tuple(names)
        self.lower = (float(lower[0]), float(lower[1]))
        self.upper = (float(upper[0]), float(upper[1]))
        #: The joints' latest measured angles and speeds (theta1, theta2, theta1', theta2'), rad and rad/s;
        #: None before the first measurement (the links are then taken at rest at the set-points' equilibrium).
        self.measured: tuple[float, float, float, float] | None = None

    @classmethod
    def of_arm(cls, params: ArmParams, structure: ArmStructure) -> ReachGuard:
        """The guard of an arm's moves: its structure's overshoot model and the URDF ranges of its joints
        (ValueError when the URDF gives none)."""
        lower, upper = position_limits(params.urdf, JOINTS)
        return cls(OvershootModel(params, ArmModel(params.urdf), structure), JOINTS, lower, upper)

    def measure(self, theta: Sequence[float] | Vec, theta_dot: Sequence[float] | Vec) -> None:
        """The joints' measured angles (rad) and speeds (rad/s); a non-finite one is ignored."""
        values = (float(theta[0]), float(theta[1]), float(theta_dot[0]), float(theta_dot[1]))
        if all(math.isfinite(x) for x in values):
            self.measured = values

    def reach(self, m0: npt.ArrayLike, m1: npt.ArrayLike, speed: float) -> MoveReach:
        """The reach of moving the set-points from m0 to m1 (rad) at ``speed`` rad/s from the measured state."""
        s = self.measured
        return self.model.reach(m0, m1, speed, None if s is None else s[:2], None if s is None else s[2:])

    def _bounds(self) -> tuple[tuple[float, float], tuple[float, float]]:
        """The URDF range, open on the side of a joint measured beyond it (see the module)."""
        lo, hi = self.lower, self.upper
        s = self.measured
        if s is None:
            return lo, hi
        inf = math.inf
        return ((-inf if s[0] < lo[0] else lo[0], -inf if s[1] < lo[1] else lo[1]),
                (inf if s[0] > hi[0] else hi[0], inf if s[1] > hi[1] else hi[1]))

    def clamped(self, theta: Sequence[float]) -> tuple[float, float]:
        """Joint angles theta (rad) clamped into the URDF range."""
        lo, hi = self.lower, self.upper
        return (min(max(float(theta[0]), lo[0]), hi[0]), min(max(float(theta[1]), lo[1]), hi[1]))

    def why(self, reach: MoveReach) -> str:
        """Why a move of this reach is refused; "" when it fits."""
        lo, hi = self._bounds()
        return reach.beyond(lo, hi, self.names)

    def check(self, m0: npt.ArrayLike, m1: npt.ArrayLike, speed: float) -> MoveReach:
        """The reach of the move, or :class:`UnsafeMoveError` when it leaves the range (ValueError as
        :meth:`OvershootModel.reach`)."""
        reach = self.reach(m0, m1, speed)
        why = self.why(reach)
        if why:
            raise UnsafeMoveError(f"{why} on the way at {speed:g} rad/s per motor (ramp {reach.ramp_time:.2f} s)")
        return reach

    def fitting_speed(self, m0: npt.ArrayLike, m1: npt.ArrayLike, speed: float) -> float | None:
        """The fastest rate limit (rad/s, at most ``speed``) whose move from m0 to m1 fits, to 2^-12 of
        ``speed``; None when none does (the free swing alone leaves the range)."""
        if not self.why(self.reach(m0, m1, speed)):
            return speed
        low, high = 0.0, speed
        for _ in range(SPEED_STEPS):
            mid = 0.5 * (low + high)
            if self.why(self.reach(m0, m1, mid)):
                high = mid
            else:
                low = mid
        return low if low > 0.0 else None
