"""Motor set-points for a desired equilibrium and stiffness level (the arm controller's inverse problem).

At the equilibrium theta the joint torque is zero with each antagonistic spring at the co-contraction
force f_cc and the SEA relaxed (f_alpha = 0). The elongations are then fixed, dl = (0, dl_cc, dl_cc) for
1m2b and dl = dl_cc for every 4m spring, with dl_cc the rising-branch elongation at f_cc; the motors
follow from dl = r_m m + D theta (:mod:`rdja_description.arm.torque`): m = (dl − D theta) / r_m.

Equilibrium and stiffness level are set independently: theta moves the motors together, f_cc pulls
both springs of each pair equally and leaves the equilibrium where it is ([1m2b] section V).
"""

from __future__ import annotations

from typing import Literal

import numpy as np
import numpy.typing as npt

from rdja_description.arm.inputs import co_contraction, vector
from rdja_description.arm.kinematics import DEFAULT_SINGULARITY_MARGIN, inverse_kinematics
from rdja_description.arm.springs import quadratic_elongation
from rdja_description.arm.torque import spring_jacobian_1m2b, spring_jacobian_4m
from rdja_description.params import ArmParams

__all__ = ["equilibrium_1m2b", "equilibrium_setpoints", "motor_angles_1m2b", "motor_angles_4m"]

Vec = npt.NDArray[np.float64]


def _cc_elongation(p: ArmParams, f_cc: float) -> float:
    """dl_cc, m: the elongation of a quadratic spring at the co-contraction force (validated)."""
    return float(quadratic_elongation(p, co_contraction(p, f_cc)))


def motor_angles_1m2b(p: ArmParams, theta: npt.ArrayLike, f_cc: float) -> Vec:
    """Motor angles (alpha1, phi12, epsilon12), rad, with zero joint torque at theta and f_cc in the pair.

    ValueError for a non-finite theta or f_cc outside [f_cc_min, f_cc_max].
    """
    th = vector(theta, 2, "theta")
    dl_cc = _cc_elongation(p, f_cc)
    dl = np.array([0.0, dl_cc, dl_cc])
    return (dl - spring_jacobian_1m2b(p) @ th) / p.r_m


def equilibrium_1m2b(p: ArmParams, m: npt.ArrayLike) -> tuple[Vec, float]:
    """(theta (2,) rad, dl_cc m): the equilibrium that motor angles m = (alpha1, phi12, epsilon12) rad hold, and
    the elongation of both springs of the pair there (the inverse of :func:`motor_angles_1m2b`).

    With the SEA relaxed and the pair at a common elongation (dl = r_m m + D theta = (0, dl_cc, dl_cc)):
    theta1 = r_m alpha1 / r1, r12 theta1 + r2 theta2 = r_m (phi12 − epsilon12) / 2, dl_cc = r_m (phi12 +
    epsilon12) / 2. ValueError for non-finite motor angles.
    """
    alpha1, phi12, epsilon12 = vector(m, 3, "motor angles (alpha1, phi12, epsilon12)").tolist()
    theta1 = p.r_m * alpha1 / p.r1
    theta2 = (0.5 * p.r_m * (phi12 - epsilon12) - p.r12 * theta1) / p.r2
    return np.array([theta1, theta2]), 0.5 * p.r_m * (phi12 + epsilon12)


def motor_angles_4m(p: ArmParams, theta: npt.ArrayLike, f_cc: float) -> Vec:
    """Motor angles (phi1, epsilon1, phi2, epsilon2), rad, with zero joint torque at theta, f_cc in each pair.

    ValueError for a non-finite theta or f_cc outside [f_cc_min, f_cc_max].
    """
    th = vector(theta, 2, "theta")
    dl = np.full(4, _cc_elongation(p, f_cc))
    return (dl - spring_jacobian_4m(p) @ th) / p.r_m


def equilibrium_setpoints(p: ArmParams, xy: npt.ArrayLike, f_cc: float,
                          elbow: Literal["positive", "negative"] = "positive",
                          margin: float = DEFAULT_SINGULARITY_MARGIN) -> tuple[Vec, Vec]:
    """(theta (2,), motors (3,)) of the 1m2b arm: equilibrium at the end-effector point xy (m), f_cc (N).

    Raises :class:`~rdja_description.arm.kinematics.UnreachableError` for an unreachable or near-singular
    target and ValueError for f_cc outside [f_cc_min, f_cc_max]; nothing is computed then.
    """
    co_contraction(p, f_cc)
    theta = inverse_kinematics(p, xy, elbow=elbow, margin=margin)
    return theta, motor_angles_1m2b(p, theta, f_cc)
