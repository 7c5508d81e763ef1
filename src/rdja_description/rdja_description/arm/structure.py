"""The two actuation structures behind one interface: their motors, springs and model functions.

:class:`ArmStructure` gathers what differs between the 1m2b arm ([1m2b] eq. 13-27: a mono-articular SEA
and a bi-articular pair, three motors) and the 4m arm (eq. 1-12: a pair on each joint, four motors), so
that the plant, the estimator and the controller are written once and handed the structure they serve:

* ``motors``: the paper's motor symbols, in the order of the springs (each motor pulls one spring);
* ``linear``: which springs are the SEA's linear ones (the rest follow the quadratic law);
* the model functions of :mod:`rdja_description.arm.torque` and :mod:`rdja_description.arm.inverse` of
  that structure (spring Jacobian D, elongations, forces, joint torque and stiffness, motor loads, the
  motor angles of an equilibrium and its inverse, the scalar joint torque of the per-sample estimator).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from rdja_description.arm import torque
from rdja_description.arm.inputs import Structure, structure, structure_of
from rdja_description.arm.inverse import (
    equilibrium_1m2b,
    equilibrium_4m,
    loaded_motor_angles,
    motor_angles_1m2b,
    motor_angles_4m,
)
from rdja_description.params import ArmParams

__all__ = ["STRUCTURE_1M2B", "STRUCTURE_4M", "ArmStructure", "arm_structure"]

Vec = npt.NDArray[np.float64]
#: f(p, theta, m) -> array: a model function of a pose and its motor angles.
PoseFunction = Callable[[ArmParams, npt.ArrayLike, npt.ArrayLike], Vec]


@dataclass(frozen=True)
class ArmStructure:
    """One actuation structure of [1m2b] Fig. 1 (see the module)."""

    name: Structure
    motors: tuple[str, ...]
    linear: tuple[bool, ...]
    spring_jacobian: Callable[[ArmParams], Vec]
    elongations: PoseFunction
    spring_forces: PoseFunction
    joint_torque: PoseFunction
    joint_stiffness: PoseFunction
    motor_loads: PoseFunction
    #: (p, theta1, theta2, *motor angles) -> (T1, T2), N m, on finite floats (the 1 kHz estimator's form).
    joint_torque_scalar: Callable[..., tuple[float, float]]
    #: (p, theta, f_cc) -> motor angles (rad) with zero joint torque at theta and f_cc in every pair.
    motor_angles: Callable[[ArmParams, npt.ArrayLike, float], Vec]
    #: (p, motor angles) -> (theta, dl_cc): where those motors hold the links at rest, the inverse of the above.
    equilibrium: Callable[[ArmParams, npt.ArrayLike], tuple[Vec, float]]

    @property
    def n_motors(self) -> int:
        """Number of motors (and springs)."""
        return len(self.motors)

    def loaded_motor_angles(self, p: ArmParams, theta: npt.ArrayLike, f_cc: float,
                            joint_torque: npt.ArrayLike) -> Vec:
        """Motor angles (rad) at which the springs give ``joint_torque`` (N m) at theta with co-contraction
        f_cc (:func:`rdja_description.arm.inverse.loaded_motor_angles`)."""
        return loaded_motor_angles(p, self.name, theta, f_cc, joint_torque)

    def check(self, p: ArmParams) -> ArmParams:
        """``p`` if it describes this structure (a 1m2b set describes both), else ValueError."""
        structure_of(p, self.name)
        return p


STRUCTURE_1M2B = ArmStructure(
    name="1m2b", motors=torque.MOTORS_1M2B, linear=(True, False, False),
    spring_jacobian=torque.spring_jacobian_1m2b, elongations=torque.elongations_1m2b,
    spring_forces=torque.spring_forces_1m2b, joint_torque=torque.joint_torque_1m2b,
    joint_stiffness=torque.joint_stiffness_1m2b, motor_loads=torque.motor_loads_1m2b,
    joint_torque_scalar=torque.joint_torque_1m2b_scalar, motor_angles=motor_angles_1m2b,
    equilibrium=equilibrium_1m2b)

STRUCTURE_4M = ArmStructure(
    name="4m", motors=torque.MOTORS_4M, linear=(False, False, False, False),
    spring_jacobian=torque.spring_jacobian_4m, elongations=torque.elongations_4m,
    spring_forces=torque.spring_forces_4m, joint_torque=torque.joint_torque_4m,
    joint_stiffness=torque.joint_stiffness_4m, motor_loads=torque.motor_loads_4m,
    joint_torque_scalar=torque.joint_torque_4m_scalar, motor_angles=motor_angles_4m,
    equilibrium=equilibrium_4m)


def arm_structure(name: str) -> ArmStructure:
    """The structure ``"1m2b"`` or ``"4m"`` (ValueError naming the choices otherwise)."""
    return STRUCTURE_1M2B if structure(name) == "1m2b" else STRUCTURE_4M
