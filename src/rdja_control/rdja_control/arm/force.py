"""Maximum end-effector force of both structures in every direction ([1m2b] section III, Fig. 2-3).

The paper searches the maximum output force iteratively. Here it is exact: joint torques are
T = S tau, with tau the joint-actuator torques inside the box |tau_i| <= tau_i,max, and in static balance
F = J⁻ᵀ T. The achievable force set is the parallelogram F = A u, ‖u‖∞ <= 1, A = J⁻ᵀ S diag(tau_max):

* along a unit direction d the largest force is |F|(d) = 1 / ‖A⁻¹ d‖∞ (the first actuator to saturate),
* its smallest value over all directions, |FSmin| = min_i tau_i,max / ‖row_i(S⁻¹ Jᵀ)‖, is the distance of
  the nearest facet, reached along that row's direction.

Joint actuators (``actuator_torque_limits``): each antagonistic pair at co-contraction f_cc gives its
joint the torque r_j (f_agonist − f_cc) with the agonist motor at its limit tau_motor_max / r_m, so at
most r_j (tau_motor_max / r_m − f_cc) (9.5 N m at 5 N in Table I); the SEA gives r1 tau_motor_max / r_m
(10 N m). For 1m2b tau = (tau_alpha, tau_beta) with tau_beta the pair's torque about joint 2 and
S = [[1, r12 / r2], [0, 1]] (eq. 19); for 4m tau = (tau_mu1, tau_mu2) and S = I (eq. 9).
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from rdja_description.arm import inputs
from rdja_description.arm.inputs import Structure, co_contraction, vector
from rdja_description.arm.kinematics import jacobian
from rdja_description.params import ArmParams

__all__ = [
    "actuator_torque_limits",
    "fsmin",
    "max_force_along",
    "max_force_polygon",
    "torque_map",
]

Vec = npt.NDArray[np.float64]


def actuator_torque_limits(p: ArmParams, structure: Structure = "1m2b", f_cc: float | None = None) -> Vec:
    """Largest torque of each joint actuator, N m: 1m2b (tau_alpha, tau_beta), 4m (tau_mu1, tau_mu2).

    ``f_cc`` is the co-contraction force of the antagonistic pairs, N, in [f_cc_min, f_cc_max] (default: the
    minimum, the paper's condition for the maximum force); outside it a ValueError names the range.
    """
    s = inputs.structure_of(p, structure)
    f = co_contraction(p, f_cc)
    f_motor = p.tau_motor_max / p.r_m  # N, the largest cable force a motor holds
    pair = f_motor - f
    if s == "1m2b":
        return np.array([p.r1 * f_motor, p.r2 * pair])
    return np.array([p.r1 * pair, p.r2 * pair])


def torque_map(p: ArmParams, structure: Structure = "1m2b") -> Vec:
    """S with joint torques T = S tau of the joint-actuator torques tau (see the module)."""
    if inputs.structure_of(p, structure) == "1m2b":
        return np.array([[1.0, p.r12 / p.r2], [0.0, 1.0]])
    return np.eye(2)


def _force_map(p: ArmParams, theta: npt.ArrayLike, structure: Structure, f_cc: float | None
               ) -> tuple[Vec, Vec, Vec]:
    """(A, G, tau_max): F = A u with ‖u‖∞ <= 1, and tau = G F the actuator torques a force F needs.

    A = J⁻ᵀ S diag(tau_max), G = S⁻¹ Jᵀ. ValueError at a singular configuration.
    """
    J = jacobian(p, theta)
    if abs(float(np.linalg.det(J))) < 1e-12 * p.L1 * p.L2:
        raise ValueError(f"theta = {np.asarray(theta, dtype=float).tolist()} is singular: the maximum force "
                         f"is unbounded along the arm")
    S = torque_map(p, structure)
    tau_max = actuator_torque_limits(p, structure, f_cc)
    return np.linalg.solve(J.T, S) * tau_max[None, :], np.linalg.solve(S, J.T), tau_max


def max_force_polygon(p: ArmParams, theta: npt.ArrayLike, structure: Structure = "1m2b",
                      f_cc: float | None = None) -> Vec:
    """Vertices (4, 2), N, of the maximum end-effector force set at theta, counter-clockwise."""
    A, _, _ = _force_map(p, theta, structure, f_cc)
    corners = np.array([[1.0, 1.0], [-1.0, 1.0], [-1.0, -1.0], [1.0, -1.0]])
    v = corners @ A.T
    order = np.argsort(np.arctan2(v[:, 1], v[:, 0]))
    return np.asarray(v[order])


def max_force_along(p: ArmParams, theta: npt.ArrayLike, directions: npt.ArrayLike,
                    structure: Structure = "1m2b", f_cc: float | None = None) -> Vec:
    """Largest end-effector force |F|(theta_f), N, along each direction theta_f (rad from +x)."""
    try:
        th_f = np.asarray(directions, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"directions: expected angles in rad, got {directions!r}") from None
    if not np.all(np.isfinite(th_f)):
        raise ValueError(f"directions: must be finite, got {th_f.tolist()}")
    _, G, tau_max = _force_map(p, theta, structure, f_cc)
    d = np.stack([np.cos(th_f), np.sin(th_f)], axis=-1)
    per_newton = np.abs(d @ G.T)  # actuator torque per newton along d, N m/N
    tiny = 1e-12 * float(np.abs(G).max())
    with np.errstate(divide="ignore"):
        # An actuator without torque to give (tau_max = 0) allows only the directions it is not needed in.
        load = np.where(per_newton > tiny, per_newton / tau_max, 0.0)
    need = load.max(axis=-1)
    with np.errstate(divide="ignore"):
        return np.asarray(np.where(need > 0.0, 1.0 / need, np.inf))


def fsmin(p: ArmParams, theta: npt.ArrayLike, structure: Structure = "1m2b",
          f_cc: float | None = None) -> tuple[float, Vec]:
    """(|FSmin|, FSmin): the smallest maximum end-effector force over all directions, N, and its vector.

    The force set is symmetric, so −FSmin is a minimum too; the vector returned has y >= 0.
    """
    th = vector(theta, 2, "theta")
    _, G, tau_max = _force_map(p, th, structure, f_cc)
    norms = np.linalg.norm(G, axis=1)
    with np.errstate(divide="ignore"):
        reach = np.where(tau_max > 0.0, tau_max / norms, 0.0)  # distance of each pair of facets, N
    i = int(np.argmin(reach))
    magnitude = float(reach[i])
    direction = G[i] / norms[i]
    if direction[1] < 0.0 or (direction[1] == 0.0 and direction[0] < 0.0):
        direction = -direction
    return magnitude, magnitude * direction
