"""What a measurement plans from the model: push directions and sizes, where to expect a yield.

The plans only place and size the excitation, so that its resolution lies where the measured quantity is;
the measured values come from the arm's motion alone. A push along the expected principal directions of
K (eq. 28) sized for ``deflection`` metres is capped three ways, each from the model at the pose:

* ``cap`` N outright;
* the geometric term of a force at the tip (the Hessian of F·p(theta), |F| |p| at most) stays below
  ``geometric`` of the smallest joint stiffness: a push that large softens the arm in its direction
  enough to bend the ± average (its second order);
* the springs keep ``reserve`` of the force their motors have left at the co-contraction
  (tau_motor_max / r_m − f_cc): with the motors standing, a push changes each spring's force by
  k_i (D Kj⁻¹ Jᵀ F)_i, and a motor at its limit would slip (at f_cc_max every motor is at it already).

The yield plan along a direction is the analysis's maximum force there ([1m2b] section III).
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from rdja_control.arm.analysis import equilibrium_stiffness
from rdja_control.arm.force import max_force_along
from rdja_control.arm.measure.stiffness import Push, StiffnessPlan
from rdja_description.arm.inputs import Structure
from rdja_description.arm.kinematics import forward_kinematics, jacobian
from rdja_description.arm.structure import arm_structure
from rdja_description.params import ArmParams

__all__ = ["largest_push", "plan_stiffness", "yield_plan"]

Vec = npt.NDArray[np.float64]


def largest_push(p: ArmParams, structure: Structure, theta: npt.ArrayLike, f_cc: float, u: npt.ArrayLike, *,
                 cap: float = 1.0, geometric: float = 0.15, reserve: float = 0.5) -> float:
    """The largest push (N) along the unit ``u`` the caps of the module allow at theta with f_cc."""
    s = arm_structure(structure)
    th = np.asarray(theta, dtype=float)
    m = s.motor_angles(p, th, f_cc)
    Kj = s.joint_stiffness(p, th, m)
    tip = np.linalg.norm(forward_kinematics(p, th))
    limit = cap
    limit = min(limit, geometric * float(np.linalg.eigvalsh(Kj)[0]) / max(float(tip), 1e-9))
    D = s.spring_jacobian(p)
    dtheta = np.linalg.solve(Kj, jacobian(p, th).T @ np.asarray(u, dtype=float))
    dl = D @ dtheta                                         # m per N, motors standing
    forces = s.spring_forces(p, th, m)
    k_rates = np.array([p.k3_net if lin else 2.0 * p.k2 * float(x) + p.k1
                        for lin, x in zip(s.linear, s.elongations(p, th, m), strict=True)])
    left = p.tau_motor_max / p.r_m - np.abs(forces)         # N each spring's motor has left
    per_newton = np.abs(k_rates * dl)
    with np.errstate(divide="ignore"):
        allowed = np.where(per_newton > 0.0, reserve * left / per_newton, math.inf)
    return float(min(limit, float(allowed.min())))


def plan_stiffness(p: ArmParams, structure: Structure, theta: npt.ArrayLike, f_cc: float, *, deflection: float = 0.01,
                   cap: float = 1.0, stiff: tuple[float, float, float] = (2.0, 1.2, 1.0),
                   soft: tuple[float, float, float] = (4.0, 2.0, 1.6)) -> StiffnessPlan:
    """Pushes along the expected principal directions, the stiff one first, each sized for ``deflection``
    m within :func:`largest_push`; (transition, hold, average) s of the stiff and the soft push."""
    K = equilibrium_stiffness(p, theta, structure, f_cc)
    lam, V = np.linalg.eigh(K)
    pushes = []
    for j, timing in ((1, stiff), (0, soft)):
        u = V[:, j]
        force = min(deflection * float(lam[j]), largest_push(p, structure, theta, f_cc, u, cap=cap))
        pushes.append(Push((float(u[0]), float(u[1])), force, *timing))
    return StiffnessPlan((pushes[0], pushes[1]))


def yield_plan(p: ArmParams, structure: Structure, theta: npt.ArrayLike, direction: tuple[float, float],
               f_cc: float | None = None) -> float:
    """The analysis's maximum force (N) along the unit ``direction`` at theta (section III, f_cc default the
    minimum)."""
    return float(max_force_along(p, theta, [math.atan2(direction[1], direction[0])], structure, f_cc)[0])
