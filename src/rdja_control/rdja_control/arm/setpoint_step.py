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

from rdja_control.step import Drop
from rdja_description.arm.inverse import equilibrium_setpoints, motor_angles_1m2b
from rdja_description.arm.kinematics import forward_kinematics
from rdja_description.fast import all_finite, frozen_instance
from rdja_description.params import ArmParams

__all__ = ["SINGULARITY_MARGIN", "ArmSetpointStep", "ArmTarget", "MotorSample", "Setpoints", "rate_limited"]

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
                 singularity_margin: float = SINGULARITY_MARGIN) -> None:
        self.p = params
        #: Closest |theta2| (rad) to a singularity (0 or pi) of an accepted equilibrium: the README's [1, 179] deg.
        self.singularity_margin = float(singularity_margin)
        self.elbow: Literal["positive", "negative"] = elbow
        self.check_co_contraction(f_cc)
        self.f_cc = float(f_cc)
        self.max_speed = float(max_speed)
        self.max_interval = float(max_interval)
        self.target: ArmTarget | None = None
        self.setpoint: Vec | None = None          # motor angles sent last
        self.measured_motors: Vec | None = None
        self.last_t: float | None = None
        self._cache: tuple[tuple[float, float, float], Vec] | None = None

    # ------------------------------------------------------------------------------ settings

    def check_co_contraction(self, f_cc: float) -> None:
        """Raises ValueError when no equilibrium exists at co-contraction f_cc (N)."""
        motor_angles_1m2b(self.p, (0.0, math.pi / 2), float(f_cc))

    def set_co_contraction(self, f_cc: float) -> None:
        self.check_co_contraction(f_cc)
        self.f_cc = float(f_cc)

    def set_equilibrium(self, xy: npt.ArrayLike) -> ArmTarget:
        """Aim at end-effector point xy (m); raises UnreachableError or ValueError and keeps the old target."""
        point = np.array(xy, dtype=float)[:2]
        theta, _ = equilibrium_setpoints(self.p, point, self.f_cc, elbow=self.elbow, margin=self.singularity_margin)
        self.target = ArmTarget(theta=theta, xy=point, source="arm/equilibrium")
        return self.target

    def hold_pose(self, theta: npt.ArrayLike) -> ArmTarget:
        """Hold the measured joint angles theta (rad) as the equilibrium."""
        th = np.array(theta, dtype=float)
        self.target = ArmTarget(theta=th, xy=forward_kinematics(self.p, th),
                                source="holding the pose measured at start-up")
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
        if self.setpoint is None:
            self.measured_motors = motors.copy()
        target = self.target_motors()
        if target is None:
            return None
        if self.setpoint is None:
            self.setpoint = self.measured_motors if self.measured_motors is not None else target
        self.setpoint = rate_limited(self.setpoint, target, self.max_speed * dt)
        return frozen_instance(Setpoints, {"stamp_ns": s.stamp_ns, "position": self.setpoint})
