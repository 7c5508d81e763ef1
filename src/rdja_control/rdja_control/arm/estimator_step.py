"""The 1m2b arm estimator step: paired motor and joint readings -> the end-effector force.

A reading is one message of either topic: the motor angles (alpha1, phi12, epsilon12, rad) or the joint
angles theta (rad), with its stamp. The step pairs a reading with the first one of the other kind within
``pair_tolerance`` s and computes, for the later stamp of the two, the joint torques T of the springs
([1m2b] eq. 13-19) and the end-effector force F = J⁻ᵀ T (the force the springs exert through the end
effector). It returns the estimate, ``None`` while the reading waits for its partner, or a
:class:`~rdja_control.step.Drop`: a stamp not later than the last estimate's (stale), a non-finite or
wrongly sized reading, or a pose where F is undefined (malformed).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from rdja_control.step import Drop
from rdja_description.arm.kinematics import end_effector_force
from rdja_description.arm.torque import joint_torque_1m2b
from rdja_description.params import ArmParams

__all__ = ["ArmEstimate", "ArmEstimatorStep", "ArmReading"]

Vec = npt.NDArray[np.float64]


@dataclass(frozen=True)
class ArmReading:
    """One arm message: stamp (s and exactly in ns), its positions in the topic's name order, which topic."""

    t: float
    stamp_ns: int
    values: Vec
    motors: bool   # True: motor angles (3,); False: joint angles theta (2,)


@dataclass(frozen=True)
class ArmEstimate:
    """One sample's joint torques T (2,) N m of the springs and end-effector force F (2,) N (base frame), with
    the joint and motor angles (rad) they came from."""

    stamp_ns: int
    theta: Vec
    m: Vec
    T: Vec
    F: Vec


class ArmEstimatorStep:
    """Pairing and the end-effector force of the 1m2b arm (see the module)."""

    def __init__(self, params: ArmParams, pair_tolerance: float = 2e-4) -> None:
        self.p = params
        self.pair_tolerance = float(pair_tolerance)
        self.motors: deque[ArmReading] = deque(maxlen=20)
        self.joints: deque[ArmReading] = deque(maxlen=20)
        self.last_t: float | None = None
        self.theta = np.zeros(2)
        self.m = np.zeros(3)

    def step(self, r: ArmReading) -> ArmEstimate | Drop | None:
        """The estimate this reading completes, None while it waits for its partner, or why it is dropped."""
        size = 3 if r.motors else 2
        if r.values.shape != (size,):
            return Drop("malformed", f"expected {size} positions, got shape {r.values.shape}")
        if not (math.isfinite(r.t) and all(math.isfinite(float(x)) for x in r.values)):
            return Drop("malformed", f"non-finite reading at stamp {r.t}: {r.values.tolist()}")
        if self.last_t is not None and r.t <= self.last_t:
            return Drop("stale", f"stamp {r.t:.6f} s is not later than the last sample's {self.last_t:.6f} s")
        own, other = (self.motors, self.joints) if r.motors else (self.joints, self.motors)
        for i, partner in enumerate(other):
            if abs(partner.t - r.t) <= self.pair_tolerance:
                m, theta = (r.values, partner.values) if r.motors else (partner.values, r.values)
                for _ in range(i + 1):
                    other.popleft()
                own.clear()
                later = r if r.t >= partner.t else partner
                return self._compute(later, theta, m)
        own.append(r)
        return None

    def _compute(self, reading: ArmReading, theta: Vec, m: Vec) -> ArmEstimate | Drop:
        p = self.p
        try:
            T = joint_torque_1m2b(p, theta, m)
            F = end_effector_force(p, theta, T)
        except ValueError as exc:
            return Drop("malformed", f"no end-effector force at theta = {np.round(theta, 4).tolist()} rad: {exc}",
                        source="joints")
        self.last_t = reading.t
        self.theta, self.m = theta, m
        return ArmEstimate(stamp_ns=reading.stamp_ns, theta=theta, m=m, T=T, F=F)
