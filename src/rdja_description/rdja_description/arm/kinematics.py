"""Kinematics and statics of the planar two-link arm ([1m2b] eq. 29).

Joint angles theta = (theta1, theta2) in rad, theta = 0 stretches the arm along +x; positions in m in
the base frame; forces in N. The arm is singular where sin(theta2) = 0 (stretched or folded).

The Jacobian and the force mapping are written once on Python floats (``*_scalar``, for the 1 kHz
estimator) and the public array functions check their input and call them: the 2x2 determinant and
solve are explicit, det J = J11 J22 − J12 J21 and F = adj(Jᵀ) T / det J.
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np
import numpy.typing as npt

from rdja_description.arm.constants import ArmLike
from rdja_description.arm.inputs import finite, floats, vector
from rdja_description.params import ArmParams

__all__ = [
    "DEFAULT_SINGULARITY_MARGIN",
    "UnreachableError",
    "end_effector_force",
    "end_effector_force_scalar",
    "forward_kinematics",
    "inverse_kinematics",
    "jacobian",
    "jacobian_scalar",
]

Vec = npt.NDArray[np.float64]
#: A 2x2 matrix as floats, row by row: (J11, J12, J21, J22).
Matrix2 = tuple[float, float, float, float]

#: Smallest distance, rad, that an inverse-kinematics solution keeps theta2 from 0 and ±π (singularities).
DEFAULT_SINGULARITY_MARGIN = 1e-3


class UnreachableError(ValueError):
    """A target the arm cannot reach, or reaches only at (or too near) a singular configuration."""


def forward_kinematics(p: ArmParams, theta: npt.ArrayLike) -> Vec:
    """End-effector position (x, y), m: L1 (c1, s1) + L2 (c12, s12)."""
    t1, t2 = floats(theta, 2, "theta")
    return np.array([p.L1 * math.cos(t1) + p.L2 * math.cos(t1 + t2),
                     p.L1 * math.sin(t1) + p.L2 * math.sin(t1 + t2)])


def jacobian_scalar(p: ArmLike, theta1: float, theta2: float) -> Matrix2:
    """The Jacobian d(x, y)/d(theta) (m/rad) at finite floats theta (rad), row by row ([1m2b] eq. 29):
    J = [[−L1 s1 − L2 s12, −L2 s12], [L1 c1 + L2 c12, L2 c12]]."""
    L1, L2 = p.L1, p.L2
    t12 = theta1 + theta2
    l2s12, l2c12 = L2 * math.sin(t12), L2 * math.cos(t12)
    return -L1 * math.sin(theta1) - l2s12, -l2s12, L1 * math.cos(theta1) + l2c12, l2c12


def jacobian(p: ArmParams, theta: npt.ArrayLike) -> Vec:
    """Analytical Jacobian d(x, y)/d(theta), m/rad ([1m2b] eq. 29)."""
    t1, t2 = floats(theta, 2, "theta")
    j11, j12, j21, j22 = jacobian_scalar(p, t1, t2)
    return np.array([[j11, j12], [j21, j22]])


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


def end_effector_force_scalar(p: ArmLike, theta1: float, theta2: float, T1: float, T2: float) -> tuple[float, float]:
    """(Fx, Fy), N, that joint torques (T1, T2) N m exert at the end effector at finite floats theta, rad.

    F = J⁻ᵀ T: Jᵀ F = T solved by Cramer's rule, Fx = (J22 T1 − J21 T2) / det J, Fy = (J11 T2 − J12 T1) / det J.
    Raises ValueError for a non-finite torque (naming ``torque``) and at a singular configuration,
    |det J| < 1e-12 L1 L2 (det J = L1 L2 sin(theta2)), where no force balances a general torque.
    """
    if not (math.isfinite(T1) and math.isfinite(T2)):
        raise ValueError(f"torque: must be finite, got {[T1, T2]}")
    j11, j12, j21, j22 = jacobian_scalar(p, theta1, theta2)
    det = j11 * j22 - j12 * j21
    if abs(det) < 1e-12 * p.L1 * p.L2:
        raise ValueError(f"theta = {[theta1, theta2]} is singular (det J = {det:.3g} m^2)")
    return (j22 * T1 - j21 * T2) / det, (j11 * T2 - j12 * T1) / det


def end_effector_force(p: ArmParams, theta: npt.ArrayLike, torque: npt.ArrayLike) -> Vec:
    """Force (N) that joint torques ``torque`` (N m) exert at the end effector: F = J⁻ᵀ T (T = Jᵀ F).

    Raises ValueError at a singular configuration, where no force balances a general torque.
    """
    t1, t2 = floats(theta, 2, "theta")
    T1, T2 = floats(torque, 2, "torque")
    return np.array(end_effector_force_scalar(p, t1, t2, T1, T2))
