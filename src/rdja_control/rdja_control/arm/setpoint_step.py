"""The 1m2b arm set-point step: one drive sample -> motor set-points towards the equilibrium (rate limited).

The target is an immutable :class:`ArmTarget` (equilibrium joint angles theta and end-effector point,
rad and m), swapped in one assignment by :meth:`ArmSetpointStep.set_equilibrium` (inverse kinematics, elbow
branch ``elbow``) or :meth:`ArmSetpointStep.hold_pose` (the measured pose until an equilibrium arrives);
the co-contraction force ``f_cc`` (N) is a float likewise. The target's motor angles alpha1, phi12,
epsilon12 make that pose the arm's equilibrium with both bi-articular springs at f_cc and the SEA relaxed
(:func:`rdja_description.arm.inverse.motor_angles_1m2b`).

Per sample (stamp, measured motor angles (3,) rad) the set-points move towards the target's motor angles
by at most ``max_speed`` rad/s times the sample interval (capped at ``max_interval`` s), all three along
the straight line between the old and new angles (:func:`rate_limited`); the first set-points start from
the measured angles. Returns the set-points, ``None`` while there is no target, or a
:class:`~rdja_control.step.Drop` for a stale stamp or a malformed sample.

With a :class:`~rdja_control.arm.reach_guard.ReachGuard` the step refuses (:class:`UnsafeMoveError`,
nothing changes) an equilibrium, a co-contraction or a rate limit whose move from the set-points sent last
to the target's could swing a joint beyond its URDF range (the overshoot model of
:mod:`rdja_description.arm.overshoot`, from the joints' measured state); :attr:`ArmSetpointStep.reach` is
the accepted move's. While the driver holds the drives (a stop: :meth:`ArmSetpointStep.driver_holds`) the
set-points follow the measured motor angles, so the first one applied after the recovery is where the
motors are; then the move back to the target starts from there, slowed (:attr:`ArmSetpointStep.slowed`)
until its reach fits, or, when none does, the step holds the measured pose (clamped into the URDF range).

At 1 kHz the step works on Python floats: the sample's values are read and checked once, the rate limit
is scalar arithmetic on the three motors, and the set-points are built without the frozen dataclass's
per-field ``object.__setattr__`` (:func:`frozen_instance`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
import numpy.typing as npt

from rdja_control.arm.reach_guard import ReachGuard, UnsafeMoveError
from rdja_control.step import Drop
from rdja_description.arm.inverse import equilibrium_setpoints, motor_angles_1m2b
from rdja_description.arm.kinematics import forward_kinematics
from rdja_description.arm.overshoot import MoveReach
from rdja_description.fast import all_finite, frozen_instance
from rdja_description.params import ArmParams

__all__ = ["SINGULARITY_MARGIN", "ArmSetpointStep", "ArmTarget", "MotorSample", "Setpoints", "UnsafeMoveError",
           "rate_limited"]

Vec = npt.NDArray[np.float64]


#: Default closest approach of theta2 to a singularity (0 or 180 deg), rad: theta2 in [1, 179] deg.
SINGULARITY_MARGIN = math.radians(1.0)


def rate_limited(current: Vec, target: Vec, max_step: float) -> Vec:
    """``current`` moved towards ``target`` by at most ``max_step`` in every component, all together.

    The step is the full difference scaled down so that its largest component is ``max_step``: the
    components arrive together and the path is the straight line between the two vectors. The vectors
    (1-D) hold a few values, so the arithmetic is on Python floats, elementwise the same as numpy's.
    """
    now = current.tolist()
    delta = [b - a for a, b in zip(now, target.tolist(), strict=True)]
    if not delta:
        largest = 0.0
    elif all_finite(delta):
        hi, lo = max(delta), min(delta)
        largest = hi if hi >= -lo else -lo             # max |delta|, exactly
    else:                        # a NaN propagates into the largest component as numpy's max has it
        largest = float(np.max(np.abs(np.array(delta))))
    if largest <= max_step:
        return target.copy()
    scale = max_step / largest
    return np.array([a + d * scale for a, d in zip(now, delta, strict=True)])


@dataclass(frozen=True)
class ArmTarget:
    """An equilibrium: joint angles theta (2,) rad, end-effector point xy (2,) m, and where it came from."""

    theta: Vec
    xy: Vec
    source: str


@dataclass(frozen=True)
class MotorSample:
    """One sample of the arm's drives: stamp (s and exactly in ns), motor angles (3,) rad."""

    t: float
    stamp_ns: int
    motors: Vec


@dataclass(frozen=True)
class Setpoints:
    """The motor position set-points (alpha1, phi12, epsilon12) rad of one sample."""

    stamp_ns: int
    position: Vec


class ArmSetpointStep:
    """Equilibrium + co-contraction -> rate-limited motor set-points (see the module)."""

    def __init__(self, params: ArmParams, f_cc: float, *, elbow: Literal["positive", "negative"] = "positive",
                 max_speed: float = 2.0, max_interval: float = 0.01,
                 singularity_margin: float = SINGULARITY_MARGIN, guard: ReachGuard | None = None) -> None:
        self.p = params
        #: Checks every move against the URDF ranges (None: no check).
        self.guard = guard
        #: The reach of the move accepted last (None: none checked).
        self.reach: MoveReach | None = None
        #: The rate limit of the move back after a stop, rad/s, while it is below ``max_speed`` (None: not slowed).
        self.slowed: float | None = None
        #: Whether the driver holds the drives (the set-points follow the measured motors).
        self.held = False
        #: Closest |theta2| (rad) to a singularity (0 or pi) of an accepted equilibrium: the README's [1, 179] deg.
        self.singularity_margin = float(singularity_margin)
        self.elbow: Literal["positive", "negative"] = elbow
        self.target: ArmTarget | None = None
        self.check_co_contraction(f_cc)
        self.f_cc = float(f_cc)
        self.max_speed = float(max_speed)
        self.max_interval = float(max_interval)
        self.setpoint: Vec | None = None          # motor angles sent last
        self.measured_motors: Vec | None = None
        self.last_t: float | None = None
        self._cache: tuple[tuple[float, float, float], Vec] | None = None

    # ------------------------------------------------------------------------------ settings

    @property
    def speed(self) -> float:
        """The rate limit the set-points move at now, rad/s: ``max_speed``, or less on a slowed move back."""
        slowed = self.slowed
        return self.max_speed if slowed is None else min(slowed, self.max_speed)

    def _move(self, theta: Vec, f_cc: float, speed: float, check: bool = True) -> MoveReach | None:
        """The reach of the move from the set-points to the motor angles of (theta, f_cc) at ``speed``;
        with ``check``, UnsafeMoveError when it leaves the URDF range (None without a guard, or unchecked
        before the first drive sample)."""
        guard = self.guard
        if guard is None:
            return None
        start = self.setpoint if self.setpoint is not None else self.measured_motors
        end = motor_angles_1m2b(self.p, theta, f_cc)
        if not check:
            return None if start is None else guard.reach(start, end, speed)
        if start is None:
            raise UnsafeMoveError("no arm/actuator_states sample yet: the move cannot be checked")
        return guard.check(start, end, speed)

    def check_co_contraction(self, f_cc: float) -> MoveReach | None:
        """Raises ValueError when no equilibrium exists at co-contraction f_cc (N), UnsafeMoveError when the
        move to the target at f_cc would swing a joint beyond its range; the move's reach."""
        motor_angles_1m2b(self.p, (0.0, math.pi / 2), float(f_cc))
        target = self.target
        return None if target is None else self._move(target.theta, float(f_cc), self.speed)

    def set_co_contraction(self, f_cc: float) -> None:
        """Co-contraction f_cc (N) from now on (checked by :meth:`check_co_contraction` before)."""
        motor_angles_1m2b(self.p, (0.0, math.pi / 2), float(f_cc))
        self.f_cc = float(f_cc)
        target = self.target
        if target is not None:
            self.reach = self._move(target.theta, self.f_cc, self.speed, check=False)

    def check_speed(self, max_speed: float) -> MoveReach | None:
        """UnsafeMoveError when the move to the target at the rate limit ``max_speed`` (rad/s) would swing a
        joint beyond its range; the move's reach."""
        target = self.target
        slowed = self.slowed
        speed = float(max_speed) if slowed is None else min(slowed, float(max_speed))
        return None if target is None else self._move(target.theta, self.f_cc, speed)

    def set_equilibrium(self, xy: npt.ArrayLike) -> ArmTarget:
        """Aim at end-effector point xy (m); raises UnreachableError, UnsafeMoveError or ValueError and keeps
        the old target."""
        point = np.array(xy, dtype=float)[:2]
        theta, _ = equilibrium_setpoints(self.p, point, self.f_cc, elbow=self.elbow, margin=self.singularity_margin)
        reach = self._move(theta, self.f_cc, self.max_speed)
        self.target = ArmTarget(theta=theta, xy=point, source="arm/equilibrium")
        self.reach, self.slowed = reach, None
        return self.target

    def driver_holds(self, reason: str) -> str:
        """The driver's drives hold by themselves (``reason``, a stop) or follow commands again (""). While
        they hold, the set-points follow the measured motors; when the hold ends the move back to the target
        starts there, slowed until its reach fits (or the measured pose is held). What it did, for the log."""
        if reason:
            self.held = True
            return ""
        if not self.held:
            return ""
        self.held = False
        guard, target, start = self.guard, self.target, self.setpoint
        if guard is None or target is None or start is None:
            return ""
        end = motor_angles_1m2b(self.p, target.theta, self.f_cc)
        speed = guard.fitting_speed(start, end, self.max_speed)
        if speed is None and guard.measured is not None:
            theta = guard.clamped(guard.measured[:2])
            self.hold_pose(theta, "holding the pose measured after a stop (the move back does not fit)")
            return (f"after the stop: the move back to theta = {target.theta.round(4).tolist()} rad does not fit "
                    f"at any speed; holding the measured pose theta = {[round(x, 4) for x in theta]} rad "
                    f"(inside the URDF range)")
        self.slowed = None if speed is None or speed >= self.max_speed else speed
        self.reach = guard.reach(start, end, self.speed)
        return (f"after the stop: back to theta = {target.theta.round(4).tolist()} rad at {self.speed:.3g} rad/s "
                f"per motor" + ("" if self.slowed is None else f" (slowed from {self.max_speed:g}: its reach fits)"))

    def hold_pose(self, theta: npt.ArrayLike, source: str = "holding the pose measured at start-up") -> ArmTarget:
        """Hold the measured joint angles theta (rad) as the equilibrium."""
        th = np.array(theta, dtype=float)
        self.target = ArmTarget(theta=th, xy=forward_kinematics(self.p, th), source=source)
        self.slowed = None
        return self.target

    def target_motors(self) -> Vec | None:
        """Motor angles (alpha1, phi12, epsilon12) of the current target, rad (cached per target)."""
        target = self.target
        if target is None:
            return None
        theta1, theta2 = target.theta.tolist()
        key = (theta1, theta2, self.f_cc)
        if self._cache is None or self._cache[0] != key:
            self._cache = (key, motor_angles_1m2b(self.p, target.theta, self.f_cc))
        return self._cache[1]

    # ------------------------------------------------------------------------------ the step

    def step(self, s: MotorSample) -> Setpoints | Drop | None:
        """The set-points of one drive sample, None without a target, or why the sample is dropped."""
        motors, t = s.motors, s.t
        if motors.shape != (3,) or not (all_finite(motors.tolist()) and math.isfinite(t)):
            return Drop("malformed", f"expected 3 finite motor angles, got {motors.tolist()} at {t}")
        last_t = self.last_t
        if last_t is not None and t <= last_t:
            return Drop("stale", f"stamp {t:.6f} s is not later than the last sample's {last_t:.6f} s")
        dt = 0.0 if last_t is None else min(t - last_t, self.max_interval)
        self.last_t = t
        if self.setpoint is None or self.held:
            self.measured_motors = motors.copy()
        target = self.target_motors()
        if target is None:
            return None
        if self.held:                            # the drives hold: where the motors are
            self.setpoint = self.measured_motors
        else:
            if self.setpoint is None:
                self.setpoint = self.measured_motors if self.measured_motors is not None else target
            slowed = self.slowed
            speed = self.max_speed if slowed is None else min(slowed, self.max_speed)
            self.setpoint = rate_limited(self.setpoint, target, speed * dt)
            if slowed is not None and self.setpoint.tolist() == target.tolist():
                self.slowed = None               # arrived: the next move goes at max_speed again
        return frozen_instance(Setpoints, {"stamp_ns": s.stamp_ns, "position": self.setpoint})
