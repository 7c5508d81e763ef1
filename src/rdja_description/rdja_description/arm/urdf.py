"""The two-link arm URDF through Pinocchio: link data, Jacobian ([1m2b] eq. 29), mass matrix, dynamics."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

__all__ = ["ArmLinks", "ArmModel", "read_arm"]

JOINTS = ("joint1", "joint2")
END_EFFECTOR = "end_effector"

Vec = npt.NDArray[np.float64]


@dataclass(frozen=True)
class ArmLinks:
    """Lengths (m), masses (kg) and inertias about the link centres (kg m^2) read from the URDF."""

    L1: float
    L2: float
    m1: float
    m2: float
    I1: float
    I2: float


class ArmModel:
    """A Pinocchio model of the planar two-link arm with the end-effector frame."""

    def __init__(self, urdf: Path) -> None:
        import pinocchio as pin

        self._pin: Any = pin
        self.model: Any = pin.buildModelFromUrdf(str(urdf))
        self.data: Any = self.model.createData()
        names = list(self.model.names)
        for j in JOINTS:
            if j not in names:
                raise ValueError(f"{urdf}: no joint named {j!r}")
        if self.model.nq != 2:
            raise ValueError(f"{urdf}: expected 2 joints, found {self.model.nq}")
        if not self.model.existFrame(END_EFFECTOR):
            raise ValueError(f"{urdf}: no frame named {END_EFFECTOR!r}")
        self.ee = self.model.getFrameId(END_EFFECTOR)

    def _check(self, theta: Vec) -> Vec:
        q = np.asarray(theta, dtype=float).reshape(2)
        if not np.all(np.isfinite(q)):
            raise ValueError(f"joint angles must be finite, got {q}")
        return q

    def end_effector(self, theta: Vec) -> Vec:
        """End-effector position (x, y), m."""
        pin = self._pin
        q = self._check(theta)
        pin.framesForwardKinematics(self.model, self.data, q)
        return np.array(self.data.oMf[self.ee].translation[:2])

    def jacobian(self, theta: Vec) -> Vec:
        """The 2x2 analytical Jacobian d(x, y)/d(theta) ([1m2b] eq. 29)."""
        pin = self._pin
        q = self._check(theta)
        J = pin.computeFrameJacobian(self.model, self.data, q, self.ee, pin.LOCAL_WORLD_ALIGNED)
        return np.array(J[:2, :])

    def mass_matrix(self, theta: Vec) -> Vec:
        """Joint-space mass matrix, kg m^2 (CRBA)."""
        pin = self._pin
        q = self._check(theta)
        M = pin.crba(self.model, self.data, q)
        return np.array(np.triu(M) + np.triu(M, 1).T)

    def forward_dynamics(self, theta: Vec, theta_dot: Vec, torque: Vec) -> Vec:
        """Joint accelerations, rad/s^2, under joint torques (N m): ABA, no gravity in the arm's plane."""
        pin = self._pin
        q = self._check(theta)
        v = np.asarray(theta_dot, dtype=float).reshape(2)
        tau = np.asarray(torque, dtype=float).reshape(2)
        return np.array(pin.aba(self.model, self.data, q, v, tau))


def read_arm(urdf: Path) -> ArmLinks:
    """Link lengths, masses and centre inertias of the two-link arm URDF (through Pinocchio)."""
    arm = ArmModel(urdf)
    m = arm.model
    j1, j2 = (m.getJointId(j) for j in JOINTS)
    L1 = float(np.linalg.norm(m.jointPlacements[j2].translation))
    L2 = float(np.linalg.norm(m.frames[arm.ee].placement.translation))
    I1, I2 = m.inertias[j1], m.inertias[j2]
    return ArmLinks(L1=L1, L2=L2, m1=float(I1.mass), m2=float(I2.mass),
                    I1=float(I1.inertia[2, 2]), I2=float(I2.inertia[2, 2]))
