"""The arm estimator step: paired motor and joint readings -> the end-effector force.

A reading is one message of either topic: the motor angles (rad; 1m2b: alpha1, phi12, epsilon12; 4m: phi1,
epsilon1, phi2, epsilon2, the ``structure``'s motors) or the joint angles theta (rad), with its stamp. The
step pairs a reading with the first one of the other kind within ``pair_tolerance`` s and computes, for the
later stamp of the two, the joint torques T of the springs ([1m2b] eq. 13-19, or eq. 1-9 for the 4m arm)
and the end-effector force F = J⁻ᵀ T (the force the springs exert through the end effector). It returns
the estimate, ``None`` while the reading waits for its partner, or a :class:`~rdja_control.step.Drop`: a
stamp not later than the last estimate's (stale), a non-finite or wrongly sized reading, or a pose where F
is undefined (malformed).

At 1 kHz the step works on Python floats: each reading's values are read once into floats and checked
there, the torque and the force come from the scalar model (:func:`joint_torque_1m2b_scalar` or
``joint_torque_4m_scalar``, :func:`end_effector_force_scalar`, the same arithmetic as the public array
functions) on the arm's
:class:`~rdja_description.arm.constants.ArmConstants` gathered at construction, and the estimate is
built without the frozen dataclass's per-field ``object.__setattr__`` (:func:`frozen_instance`).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from rdja_control.step import Drop
from rdja_description.arm.constants import ArmConstants
from rdja_description.arm.kinematics import end_effector_force_scalar
from rdja_description.arm.structure import ArmStructure, arm_structure
from rdja_description.fast import all_finite, frozen_instance
from rdja_description.params import ArmParams

__all__ = ["ArmEstimate", "ArmEstimatorStep", "ArmReading"]

Vec = npt.NDArray[np.float64]


@dataclass(frozen=True)
class ArmReading:
    """One arm message: stamp (s and exactly in ns), its positions in the topic's name order, which topic."""

    t: float
    stamp_ns: int
    values: Vec
    motors: bool   # True: motor angles (n,); False: joint angles theta (2,)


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
    """Pairing and the end-effector force of the arm of ``structure`` (see the module)."""

    def __init__(self, params: ArmParams, pair_tolerance: float = 2e-4, structure: str = "1m2b") -> None:
        self.structure: ArmStructure = arm_structure(structure)
        self.p = self.structure.check(params)
        self._torque = self.structure.joint_torque_scalar
        self._n = self.structure.n_motors
        self.pair_tolerance = float(pair_tolerance)
        self.motors: deque[ArmReading] = deque(maxlen=20)
        self.joints: deque[ArmReading] = deque(maxlen=20)
        self.last_t: float | None = None
        self.theta = np.zeros(2)
        self.m = np.zeros(self._n)

    @property
    def p(self) -> ArmParams:
        """The arm's parameters (assigning them gathers their :class:`ArmConstants` anew)."""
        return self._p

    @p.setter
    def p(self, params: ArmParams) -> None:
        self._p = params
        self._constants = ArmConstants.of(params)

    def step(self, r: ArmReading) -> ArmEstimate | Drop | None:
        """The estimate this reading completes, None while it waits for its partner, or why it is dropped."""
        motors = r.motors
        size = self._n if motors else 2
        values = r.values
        if values.shape != (size,):
            return Drop("malformed", f"expected {size} positions, got shape {values.shape}")
        t = r.t
        own_floats: list[float] = values.tolist()
        if not (math.isfinite(t) and all_finite(own_floats)):
            return Drop("malformed", f"non-finite reading at stamp {t}: {own_floats}")
        last_t = self.last_t
        if last_t is not None and t <= last_t:
            return Drop("stale", f"stamp {t:.6f} s is not later than the last sample's {last_t:.6f} s")
        own, other = (self.motors, self.joints) if motors else (self.joints, self.motors)
        tolerance = self.pair_tolerance
        for i, partner in enumerate(other):
            if abs(partner.t - t) <= tolerance:
                for _ in range(i + 1):
                    other.popleft()
                own.clear()
                later = r if t >= partner.t else partner
                if motors:
                    return self._compute(later, partner.values, values, partner.values.tolist(), own_floats)
                return self._compute(later, values, partner.values, own_floats, partner.values.tolist())
        own.append(r)
        return None

    def _compute(self, reading: ArmReading, theta: Vec, m: Vec,
                 theta_floats: list[float], m_floats: list[float]) -> ArmEstimate | Drop:
        """The estimate of a checked pair (theta (2,), m (n,) rad, as arrays and as floats): T of the springs
        (eq. 9 / 19) and F = J⁻ᵀ T, or the Drop of a pose without an end-effector force (singular, or an
        overflowed elongation or torque)."""
        c = self._constants
        theta1, theta2 = theta_floats
        try:
            T1, T2 = self._torque(c, theta1, theta2, *m_floats)
            Fx, Fy = end_effector_force_scalar(c, theta1, theta2, T1, T2)
        except ValueError as exc:
            return Drop("malformed", f"no end-effector force at theta = {np.round(theta, 4).tolist()} rad: {exc}",
                        source="joints")
        self.last_t = reading.t
        self.theta, self.m = theta, m
        return frozen_instance(ArmEstimate, {"stamp_ns": reading.stamp_ns, "theta": theta, "m": m,
                                             "T": np.array((T1, T2)), "F": np.array((Fx, Fy))})
