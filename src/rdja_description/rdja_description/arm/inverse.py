"""Motor set-points for a desired equilibrium and stiffness level (the arm controller's inverse problem).

At the equilibrium theta the joint torque is zero with each antagonistic spring at the co-contraction
force f_cc and the SEA relaxed (f_alpha = 0). The elongations are then fixed, dl = (0, dl_cc, dl_cc) for
1m2b and dl = dl_cc for every 4m spring, with dl_cc the rising-branch elongation at f_cc; the motors
follow from dl = r_m m + D theta (:mod:`rdja_description.arm.torque`): m = (dl − D theta) / r_m.

Equilibrium and stiffness level are set independently: theta moves the motors together, f_cc pulls
both springs of each pair equally and leaves the equilibrium where it is ([1m2b] section V).

Under a load. An external end-effector force F is held at theta by the joint torques T = −Jᵀ F of the
springs (statics, eq. 29). Each antagonistic pair gives its torque tau = r (f_flexor − f_extensor) with its
slacker spring kept at the co-contraction force and the other at f_cc + |tau| / r (the paper's condition of
the maximum force, section III: the pair's torque is r (f − f_cc) with f at most tau_motor_max / r_m), the
SEA its share f_alpha = tau_alpha / r1 (1m2b: tau_beta = T2, tau_alpha = T1 − (r12 / r2) T2, eq. 19). A load
whose holding needs a motor beyond tau_motor_max (|r_m f|) is refused: :class:`LoadError`.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
import numpy.typing as npt

from rdja_description.arm.inputs import Structure, co_contraction, structure_of, vector
from rdja_description.arm.kinematics import DEFAULT_SINGULARITY_MARGIN, inverse_kinematics, jacobian
from rdja_description.arm.springs import quadratic_elongation
from rdja_description.arm.torque import MOTORS_1M2B, MOTORS_4M, spring_jacobian_1m2b, spring_jacobian_4m
from rdja_description.params import ArmParams

__all__ = ["LoadError", "equilibrium_1m2b", "equilibrium_4m", "equilibrium_setpoints", "holding_torque",
           "loaded_motor_angles", "loaded_spring_forces", "motor_angles_1m2b", "motor_angles_4m"]


class LoadError(ValueError):
    """A load the arm cannot hold at a pose: a motor would need more than its torque limit."""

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


def equilibrium_4m(p: ArmParams, m: npt.ArrayLike) -> tuple[Vec, float]:
    """(theta (2,) rad, dl_cc m): the equilibrium that motor angles m = (phi1, epsilon1, phi2, epsilon2) rad
    hold, and the elongation of the springs there, the mean of both pairs' (the inverse of
    :func:`motor_angles_4m`; each pair's own common elongation is r_m (phi_i + epsilon_i) / 2).

    With each pair at a common elongation (dl = r_m m + D theta): theta_i = r_m (phi_i − epsilon_i) / (2 r_i).
    ValueError for non-finite motor angles.
    """
    phi1, epsilon1, phi2, epsilon2 = vector(m, 4, "motor angles (phi1, epsilon1, phi2, epsilon2)").tolist()
    theta = np.array([0.5 * p.r_m * (phi1 - epsilon1) / p.r1, 0.5 * p.r_m * (phi2 - epsilon2) / p.r2])
    return theta, 0.25 * p.r_m * (phi1 + epsilon1 + phi2 + epsilon2)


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


def holding_torque(p: ArmParams, theta: npt.ArrayLike, force: npt.ArrayLike) -> Vec:
    """Joint torques T (N m) the springs must give at theta (rad) to hold the external end-effector force
    ``force`` (N, base frame) still: T = −Jᵀ F (eq. 29)."""
    th = vector(theta, 2, "theta")
    F = vector(force, 2, "force")
    return -(jacobian(p, th).T @ F)


def _pair(f_cc: float, torque: float, r: float) -> tuple[float, float]:
    """(f_flexor, f_extensor), N, of a pair giving ``torque`` N m on pulley r m, its slacker spring at f_cc."""
    d = torque / r
    return (f_cc + d, f_cc) if d >= 0.0 else (f_cc, f_cc - d)


def loaded_spring_forces(p: ArmParams, structure: Structure, torque: npt.ArrayLike, f_cc: float) -> Vec:
    """Spring forces (N, the structure's spring order) giving the joint torques ``torque`` (N m) at the
    co-contraction f_cc (N): each pair's slacker spring at f_cc (see the module).

    Raises :class:`LoadError` naming the motor when holding them needs more than tau_motor_max, and ValueError
    for a non-finite torque or f_cc outside [f_cc_min, f_cc_max].
    """
    s = structure_of(p, structure)
    T1, T2 = (float(x) for x in vector(torque, 2, "torque"))
    f = co_contraction(p, f_cc)
    names: tuple[str, ...] = MOTORS_1M2B
    if s == "1m2b":
        tau_alpha = T1 - p.r12 / p.r2 * T2
        forces = np.array([tau_alpha / p.r1, *_pair(f, T2, p.r2)])
    else:
        forces = np.array([*_pair(f, T1, p.r1), *_pair(f, T2, p.r2)])
        names = MOTORS_4M
    loads = np.abs(p.r_m * forces)
    worst = int(np.argmax(loads - p.tau_motor_max))
    if loads[worst] > p.tau_motor_max * (1.0 + 1e-12):
        raise LoadError(f"holding joint torques ({T1:.4g}, {T2:.4g}) N m at co-contraction {f:g} N needs motor "
                        f"{names[worst]} to hold {loads[worst]:.4g} N m, above its limit {p.tau_motor_max:g} N m")
    return forces


def loaded_motor_angles(p: ArmParams, structure: Structure, theta: npt.ArrayLike, f_cc: float,
                        torque: npt.ArrayLike = (0.0, 0.0)) -> Vec:
    """Motor angles (rad, the structure's motor order) at which the springs give the joint torques ``torque``
    (N m) at theta (rad) with co-contraction f_cc (N); with zero torque those of :func:`motor_angles_1m2b` /
    :func:`motor_angles_4m`. Raises :class:`LoadError` or ValueError as :func:`loaded_spring_forces`."""
    th = vector(theta, 2, "theta")
    s = structure_of(p, structure)
    forces = loaded_spring_forces(p, s, torque, f_cc)
    if s == "1m2b":
        dl = np.array([forces[0] / p.k3_net, *quadratic_elongation(p, forces[1:])])
        D = spring_jacobian_1m2b(p)
    else:
        dl = np.asarray(quadratic_elongation(p, forces))
        D = spring_jacobian_4m(p)
    return (dl - D @ th) / p.r_m
