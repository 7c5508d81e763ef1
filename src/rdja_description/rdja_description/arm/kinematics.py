"""Kinematics and statics of the planar two-link arm ([1m2b] eq. 29).

Joint angles theta = (theta1, theta2) in rad, theta = 0 stretches the arm along +x; positions in m in
the base frame; forces in N. The arm is singular where sin(theta2) = 0 (stretched or folded).
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np
import numpy.typing as npt

from rdja_description.arm.inputs import finite, vector
from rdja_description.params import ArmParams

__all__ = [
    "DEFAULT_SINGULARITY_MARGIN",
    "UnreachableError",
    "end_effector_force",
    "forward_kinematics",
    "inverse_kinematics",
    "jacobian",
]

Vec = npt.NDArray[np.float64]

#: Smallest distance, rad, that an inverse-kinematics solution keeps theta2 from 0 and ±π (singularities).
DEFAULT_SINGULARITY_MARGIN = 1e-3


class UnreachableError(ValueError):
    """A target the arm cannot reach, or reaches only at (or too near) a singular configuration."""


def forward_kinematics(p: ArmParams, theta: npt.ArrayLike) -> Vec:
    """End-effector position (x, y), m: L1 (c1, s1) + L2 (c12, s12)."""
    t1, t2 = vector(theta, 2, "theta")
    return np.array([p.L1 * math.cos(t1) + p.L2 * math.cos(t1 + t2),
                     p.L1 * math.sin(t1) + p.L2 * math.sin(t1 + t2)])


def jacobian(p: ArmParams, theta: npt.ArrayLike) -> Vec:
    """Analytical Jacobian d(x, y)/d(theta), m/rad ([1m2b] eq. 29)."""
    t1, t2 = vector(theta, 2, "theta")
    s1, c1 = math.sin(t1), math.cos(t1)
    s12, c12 = math.sin(t1 + t2), math.cos(t1 + t2)
    return np.array([[-p.L1 * s1 - p.L2 * s12, -p.L2 * s12],
                     [p.L1 * c1 + p.L2 * c12, p.L2 * c12]])


def inverse_kinematics(p: ArmParams, xy: npt.ArrayLike, elbow: Literal["positive", "negative"] = "positive",
                       margin: float = DEFAULT_SINGULARITY_MARGIN) -> Vec:
    """Joint angles (rad) that put the end effector at ``xy`` (m).

    ``elbow="positive"`` gives theta2 in (0, π), ``"negative"`` theta2 in (−π, 0); theta1 in (−π, π].
    Raises :class:`UnreachableError` for a target outside the open annulus |L1 − L2| < r < L1 + L2, or
    one whose theta2 would lie within ``margin`` rad of a singularity (0 or ±π).
    """
    x, y = vector(xy, 2, "xy")
    if elbow not in ("positive", "negative"):
        raise ValueError(f"elbow: must be 'positive' or 'negative', got {elbow!r}")
    margin = finite(margin, "margin")
    if not 0.0 <= margin < math.pi / 2:
        raise ValueError(f"margin: must be in [0, π/2) rad, got {margin}")
    r = math.hypot(x, y)
    r_in, r_out = abs(p.L1 - p.L2), p.L1 + p.L2
    if not r_in < r < r_out:
        raise UnreachableError(
            f"target ({x:.4g}, {y:.4g}) m is {r:.4g} m from the base, outside the reachable annulus "
            f"{r_in:.4g} < r < {r_out:.4g} m")
    c2 = (r * r - p.L1**2 - p.L2**2) / (2.0 * p.L1 * p.L2)
    t2 = math.acos(min(1.0, max(-1.0, c2)))
    if t2 < margin or t2 > math.pi - margin:
        raise UnreachableError(
            f"target ({x:.4g}, {y:.4g}) m needs |theta2| = {math.degrees(t2):.4g} deg, within the singularity "
            f"margin {math.degrees(margin):.4g} deg of {'0' if t2 < margin else '180'} deg")
    if elbow == "negative":
        t2 = -t2
    t1 = math.atan2(y, x) - math.atan2(p.L2 * math.sin(t2), p.L1 + p.L2 * math.cos(t2))
    t1 = math.remainder(t1, 2.0 * math.pi)
    return np.array([t1, t2])


def end_effector_force(p: ArmParams, theta: npt.ArrayLike, torque: npt.ArrayLike) -> Vec:
    """Force (N) that joint torques ``torque`` (N m) exert at the end effector: F = J⁻ᵀ T (T = Jᵀ F).

    Raises ValueError at a singular configuration, where no force balances a general torque.
    """
    J = jacobian(p, theta)
    T = vector(torque, 2, "torque")
    det = float(np.linalg.det(J))
    if abs(det) < 1e-12 * p.L1 * p.L2:
        raise ValueError(f"theta = {np.asarray(theta).tolist()} is singular (det J = {det:.3g} m^2)")
    return np.asarray(np.linalg.solve(J.T, T))
