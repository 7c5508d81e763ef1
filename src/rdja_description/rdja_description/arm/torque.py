"""Spring elongations, forces, joint torques, joint stiffness and motor loads of both arm structures.

1m2b ([1m2b] eq. 13-27): motors m = (alpha1, phi12, epsilon12), rad — the mono-articular SEA motor on
joint 1 and the flexor/extensor motors of the bi-articular pair (free pulley r12 about joint 1, pulley r2
on joint 2). Springs in the same order: (alpha, phi12, epsilon12).

4m ([1m2b] eq. 1-12): motors m = (phi1, epsilon1, phi2, epsilon2), rad — a flexor/extensor pair on each
joint, springs in the same order.

Every spring elongation is affine, dl = r_m m + D theta, with D = d(dl)/d(theta) the spring Jacobian
(−Jt of eq. 11, 26). From it, with forces f and rates k = df/d(dl) of :mod:`rdja_description.arm.springs`:

* joint torque T = −Dᵀ f, N m (the torque the springs apply to the joints; eq. 9 corrected, eq. 19),
* joint stiffness Kj = −∂T/∂theta = Dᵀ diag(k) D, N m/rad (eq. 10; eq. 22-27 corrected: the entries of
  the bi-articular pair are r²(k_phi + k_eps) = 2 r² (k2 (dl_phi + dl_eps) + k1), without the spurious r_m;
  the SEA adds k3_net r1²),
* motor load = r_m f, N m: the torque each motor must produce, positive in its own positive angle
  direction, to hold its spring still. The spring acts on the motor shaft with −r_m f (dl grows with
  m), so a motor model reads J_m m'' = tau_m − r_m f; the limit is |r_m f| <= tau_motor_max.

The torque is the full nonlinear model, not the linearisation of eq. 20-21.

The 1m2b model is written once on Python floats (the ``*_scalar`` functions, unchecked: the caller has
checked its floats) and the public array functions check their input and call it: on two joints and three
springs scalar arithmetic is several times cheaper than numpy, and the 1 kHz estimator uses it directly.
The 4m estimator's scalar form (``joint_torque_4m_scalar``) is the same arithmetic as the array functions.
The products and sums are those of the matrix form r_m m + D theta and −Dᵀ f, each written out (numpy's
matrix product may fuse or reorder them: the two agree to rounding, ~1e-16 of the terms).
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from rdja_description.arm.constants import ArmLike
from rdja_description.arm.inputs import floats, vector
from rdja_description.arm.springs import quadratic_force, quadratic_law, quadratic_stiffness, sea_stiffness
from rdja_description.fast import all_finite
from rdja_description.params import ArmParams

__all__ = [
    "MOTORS_1M2B",
    "MOTORS_4M",
    "elongations_1m2b",
    "elongations_1m2b_scalar",
    "elongations_4m",
    "elongations_4m_scalar",
    "joint_stiffness_1m2b",
    "joint_stiffness_4m",
    "joint_torque_1m2b",
    "joint_torque_1m2b_scalar",
    "joint_torque_4m",
    "joint_torque_4m_scalar",
    "motor_loads_1m2b",
    "motor_loads_4m",
    "spring_forces_1m2b",
    "spring_forces_1m2b_scalar",
    "spring_forces_4m",
    "spring_jacobian_1m2b",
    "spring_jacobian_4m",
    "spring_rates_1m2b",
    "spring_rates_4m",
]

Vec = npt.NDArray[np.float64]
Pair = tuple[float, float]
Triple = tuple[float, float, float]
Quad = tuple[float, float, float, float]
#: (theta1, theta2, alpha1, phi12, epsilon12), rad: a 1m2b pose and its motor angles as floats.
Pose1m2b = tuple[float, float, float, float, float]

MOTORS_1M2B = ("alpha1", "phi12", "epsilon12")
MOTORS_4M = ("phi1", "epsilon1", "phi2", "epsilon2")


# ---------------------------------------------------------------------------------------------- 1m2b


def spring_jacobian_1m2b(p: ArmParams) -> Vec:
    """D = d(dl)/d(theta) of the springs (alpha, phi12, epsilon12), m/rad (eq. 13-15; D = −Jt of eq. 26)."""
    return np.array([[-p.r1, 0.0],
                     [-p.r12, -p.r2],
                     [p.r12, p.r2]])


def _pose_1m2b(theta: npt.ArrayLike, m: npt.ArrayLike) -> Pose1m2b:
    """theta (2,) and the motor angles m (3,) checked (theta first) and as floats."""
    t1, t2 = floats(theta, 2, "theta")
    alpha1, phi12, epsilon12 = floats(m, 3, "motor angles (alpha1, phi12, epsilon12)")
    return t1, t2, alpha1, phi12, epsilon12


def elongations_1m2b_scalar(p: ArmLike, theta1: float, theta2: float,
                            alpha1: float, phi12: float, epsilon12: float) -> Triple:
    """(dl_alpha, dl_phi12, dl_eps12), m, of finite floats theta (rad) and motors m (rad) (eq. 13-15).

    dl = r_m m + D theta with D of :func:`spring_jacobian_1m2b`: the SEA's joint-side term is −r1 theta1,
    the pair's ∓(r12 theta1 + r2 theta2) (the flexor phi12 shortens, the extensor epsilon12 lengthens).
    """
    r_m = p.r_m
    pair = p.r12 * theta1 + p.r2 * theta2
    return r_m * alpha1 - p.r1 * theta1, r_m * phi12 - pair, r_m * epsilon12 + pair


def elongations_1m2b(p: ArmParams, theta: npt.ArrayLike, m: npt.ArrayLike) -> Vec:
    """Spring elongations (dl_alpha, dl_phi12, dl_eps12), m (eq. 13-15)."""
    return np.array(elongations_1m2b_scalar(p, *_pose_1m2b(theta, m)))


def spring_forces_1m2b_scalar(p: ArmLike, theta1: float, theta2: float,
                              alpha1: float, phi12: float, epsilon12: float) -> Triple:
    """(f_alpha, f_phi12, f_eps12), N, of finite floats theta and m, rad (eq. 16-18).

    f_alpha = k3_net dl_alpha (the SEA), the pair's forces k2 dl² + k1 dl + k0. Raises ValueError for an
    elongation that overflowed to infinity (a motor or joint angle beyond any physical value).
    """
    dl = elongations_1m2b_scalar(p, theta1, theta2, alpha1, phi12, epsilon12)
    dl_alpha, dl_phi, dl_eps = dl
    if not all_finite(dl):
        bad = dl_alpha if not math.isfinite(dl_alpha) else [dl_phi, dl_eps]
        raise ValueError(f"elongation: must be finite, got {bad}")
    return p.k3_net * dl_alpha, quadratic_law(p, dl_phi), quadratic_law(p, dl_eps)


def spring_forces_1m2b(p: ArmParams, theta: npt.ArrayLike, m: npt.ArrayLike) -> Vec:
    """Spring forces (f_alpha, f_phi12, f_eps12), N (eq. 16-18)."""
    return np.array(spring_forces_1m2b_scalar(p, *_pose_1m2b(theta, m)))


def spring_rates_1m2b(p: ArmParams, theta: npt.ArrayLike, m: npt.ArrayLike) -> Vec:
    """Spring rates df/d(dl) (k3_net, k_phi12, k_eps12), N/m (the diagonal of Kt, eq. 27)."""
    dl = elongations_1m2b(p, theta, m)
    return np.array([sea_stiffness(p), *quadratic_stiffness(p, dl[1:])])


def joint_torque_1m2b_scalar(p: ArmLike, theta1: float, theta2: float,
                             alpha1: float, phi12: float, epsilon12: float) -> Pair:
    """(T1, T2), N m, of finite floats theta and m, rad: T = −Dᵀ f (eq. 19).

    T1 = r1 f_alpha + r12 (f_phi − f_eps), T2 = r2 (f_phi − f_eps), each product taken separately as in
    the matrix form. ValueError as :func:`spring_forces_1m2b_scalar`.
    """
    f_alpha, f_phi, f_eps = spring_forces_1m2b_scalar(p, theta1, theta2, alpha1, phi12, epsilon12)
    r12, r2 = p.r12, p.r2
    return p.r1 * f_alpha + r12 * f_phi - r12 * f_eps, r2 * f_phi - r2 * f_eps


def joint_torque_1m2b(p: ArmParams, theta: npt.ArrayLike, m: npt.ArrayLike) -> Vec:
    """Joint torques (T1, T2), N m: (r1 f_alpha + r12 (f_phi − f_eps), r2 (f_phi − f_eps)) (eq. 19)."""
    return np.array(joint_torque_1m2b_scalar(p, *_pose_1m2b(theta, m)))


def joint_stiffness_1m2b(p: ArmParams, theta: npt.ArrayLike, m: npt.ArrayLike) -> Vec:
    """Joint stiffness Kj = −∂T/∂theta = Jtᵀ Kt Jt, N m/rad (eq. 22-27 corrected; see the module)."""
    D = spring_jacobian_1m2b(p)
    return D.T @ (spring_rates_1m2b(p, theta, m)[:, None] * D)


def motor_loads_1m2b(p: ArmParams, theta: npt.ArrayLike, m: npt.ArrayLike) -> Vec:
    """Holding torque of each motor (alpha1, phi12, epsilon12), N m: r_m f (sign: see the module)."""
    return p.r_m * spring_forces_1m2b(p, theta, m)


# ------------------------------------------------------------------------------------------------ 4m


def spring_jacobian_4m(p: ArmParams) -> Vec:
    """D = d(dl)/d(theta) of the springs (phi1, eps1, phi2, eps2), m/rad (eq. 1-4; D = −Jt of eq. 11)."""
    return np.array([[-p.r1, 0.0],
                     [p.r1, 0.0],
                     [0.0, -p.r2],
                     [0.0, p.r2]])


def elongations_4m(p: ArmParams, theta: npt.ArrayLike, m: npt.ArrayLike) -> Vec:
    """Spring elongations (dl_phi1, dl_eps1, dl_phi2, dl_eps2), m (eq. 1-4)."""
    th = vector(theta, 2, "theta")
    motors = vector(m, 4, "motor angles (phi1, epsilon1, phi2, epsilon2)")
    return p.r_m * motors + spring_jacobian_4m(p) @ th


def elongations_4m_scalar(p: ArmLike, theta1: float, theta2: float,
                          phi1: float, epsilon1: float, phi2: float, epsilon2: float) -> Quad:
    """(dl_phi1, dl_eps1, dl_phi2, dl_eps2), m, of finite floats theta and motors m, rad (eq. 1-4).

    dl = r_m m + D theta with D of :func:`spring_jacobian_4m`: the flexor of joint i shortens by r_i theta_i,
    the extensor lengthens by it.
    """
    r_m = p.r_m
    j1, j2 = p.r1 * theta1, p.r2 * theta2
    return r_m * phi1 - j1, r_m * epsilon1 + j1, r_m * phi2 - j2, r_m * epsilon2 + j2


def joint_torque_4m_scalar(p: ArmLike, theta1: float, theta2: float,
                           phi1: float, epsilon1: float, phi2: float, epsilon2: float) -> Pair:
    """(T1, T2), N m, of finite floats theta and m, rad: T = −Dᵀ f = (r1 (f_phi1 − f_eps1), r2 (f_phi2 − f_eps2))
    (eq. 5-9). ValueError for an elongation that overflowed to infinity."""
    dl = elongations_4m_scalar(p, theta1, theta2, phi1, epsilon1, phi2, epsilon2)
    if not all_finite(dl):
        raise ValueError(f"elongation: must be finite, got {list(dl)}")
    f1, f2, f3, f4 = (quadratic_law(p, x) for x in dl)
    r1, r2 = p.r1, p.r2
    return r1 * f1 - r1 * f2, r2 * f3 - r2 * f4


def spring_forces_4m(p: ArmParams, theta: npt.ArrayLike, m: npt.ArrayLike) -> Vec:
    """Spring forces (f_phi1, f_eps1, f_phi2, f_eps2), N (eq. 5-8)."""
    return np.asarray(quadratic_force(p, elongations_4m(p, theta, m)))


def spring_rates_4m(p: ArmParams, theta: npt.ArrayLike, m: npt.ArrayLike) -> Vec:
    """Spring rates df/d(dl), N/m (the diagonal of Kt, eq. 12)."""
    return np.asarray(quadratic_stiffness(p, elongations_4m(p, theta, m)))


def joint_torque_4m(p: ArmParams, theta: npt.ArrayLike, m: npt.ArrayLike) -> Vec:
    """Joint torques (r1 (f_phi1 − f_eps1), r2 (f_phi2 − f_eps2)), N m (eq. 9, second row's r1 read r2)."""
    return -spring_jacobian_4m(p).T @ spring_forces_4m(p, theta, m)


def joint_stiffness_4m(p: ArmParams, theta: npt.ArrayLike, m: npt.ArrayLike) -> Vec:
    """Joint stiffness diag(r1² (k_phi1 + k_eps1), r2² (k_phi2 + k_eps2)), N m/rad (eq. 10)."""
    D = spring_jacobian_4m(p)
    return D.T @ (spring_rates_4m(p, theta, m)[:, None] * D)


def motor_loads_4m(p: ArmParams, theta: npt.ArrayLike, m: npt.ArrayLike) -> Vec:
    """Holding torque of each motor (phi1, epsilon1, phi2, epsilon2), N m: r_m f (sign: see the module)."""
    return p.r_m * spring_forces_4m(p, theta, m)
