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

Where the force may be ramped (:func:`measured_directions`). The analysis is first order: it holds a
force at the pose with the springs alone. A force at the tip also has a second-order, geometric term: the
arm's stiffness under a held force F is that of its loaded springs plus −∂²(F·p)/∂θ² (:func:`loaded_stiffness`),
which softens the arm under a push towards its base and stiffens it under a pull. At the minimum
co-contraction (5 N: a joint stiffness of 4.45 N m/rad for the 1m2b arm) a push of about 10 N along the
nearly extended or folded arm leaves it unstable, the loaded springs notwithstanding: the arm buckles, long
before a motor reaches its limit (55 N along the extended 1m2b arm), and runs into its joint limit. Such a
yield measures the buckling, not the actuators the polygon is about. The actuator limits are symmetric
(|tau| <= tau_motor_max either way, a pair's r (f − f_cc) for either spring), so the polygon is: the
force the actuators allow along −d is that along d. Of each opposite pair of directions the one where the
loaded arm stays stable up to the plan is measured: the ``n`` directions 180/n deg apart over the half circle
whose least :func:`stability_margin` is the largest, those below ``threshold`` skipped.

How the arm is moved from pose to pose (:func:`move_speed`). The controller's reach guard refuses an
equilibrium whose move could swing a joint beyond its URDF range (:mod:`rdja_control.arm.reach_guard`, the
overshoot model's eq. 4: the swing of a long move grows with the rate limit, 2 |c_i| / omega_i, eq. 3). At
the controller's default 2 rad/s per motor the move of the 1m2b arm from theta2 = 90 deg to 10 deg at 5 N
may swing joint 2 to -0.60 rad (margin 0.78 rad), below its limit 0; it fits at 0.44 rad/s. A chain of
small equilibrium steps is no way round it: they reach the controller as its executor takes them, and in
lockstep the arm's time does not wait for that, so a loaded host turned the steps of a 4 s path into jumps
of 20-36 deg, each moved at 2 rad/s while the arm still swung from the one before (refused: "joint2 may
swing down to -0.198 rad ... (overshoot margin 0.638 rad)"). The move between poses is one equilibrium,
sent with the controller's rate limit lowered to ``share`` of the fastest its guard accepts for that move
from rest (the same model and URDF range), ``limit`` at most: what the guard checks is then the move the
controller makes, whatever the timing.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from rdja_control.arm.analysis import equilibrium_stiffness
from rdja_control.arm.force import max_force_along
from rdja_control.arm.measure.stiffness import Push, StiffnessPlan
from rdja_control.arm.reach_guard import ReachGuard
from rdja_description.arm.inputs import Structure
from rdja_description.arm.inverse import LoadError, holding_torque
from rdja_description.arm.kinematics import forward_kinematics, jacobian
from rdja_description.arm.structure import arm_structure
from rdja_description.params import ArmParams

__all__ = ["largest_push", "loaded_stiffness", "measured_directions", "move_guard", "move_speed",
           "plan_stiffness", "stability_margin", "yield_plan"]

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


def loaded_stiffness(p: ArmParams, structure: Structure, theta: npt.ArrayLike, f_cc: float,
                     force: npt.ArrayLike) -> Vec:
    """The joint stiffness (N m/rad) of the arm holding the end-effector force ``force`` (N) still at theta
    with the controller's load feed-forward at f_cc: its springs' at the loaded motor angles plus the
    geometric term −∂²(F·p)/∂θ² = [[F·p, F·p₂], [F·p₂, F·p₂]], p₂ the second link. Not positive definite:
    the arm holding F there is unstable. LoadError beyond the motors' limits."""
    s = arm_structure(structure)
    th = np.asarray(theta, dtype=float)
    F = np.asarray(force, dtype=float)
    m = s.loaded_motor_angles(p, th, f_cc, holding_torque(p, th, F))
    a = float(F @ forward_kinematics(p, th))
    b = float(F @ (p.L2 * np.array([math.cos(th[0] + th[1]), math.sin(th[0] + th[1])])))
    return np.asarray(s.joint_stiffness(p, th, m)) + np.array([[a, b], [b, b]])


def stability_margin(p: ArmParams, structure: Structure, theta: npt.ArrayLike, f_cc: float,
                     direction: tuple[float, float], samples: int = 24) -> float:
    """The least ratio of the loaded arm's smallest joint stiffness (:func:`loaded_stiffness`) to the unloaded
    one's over forces along the unit ``direction`` from 0 to the plan (:func:`yield_plan`): 1 when the force
    only stiffens the arm, below 0 when the arm buckles before the plan."""
    lowest = float(np.linalg.eigvalsh(loaded_stiffness(p, structure, theta, f_cc, (0.0, 0.0)))[0])
    top = (1.0 - 1e-6) * yield_plan(p, structure, theta, direction, f_cc)
    d = np.asarray(direction, dtype=float)
    ratio = 1.0
    for f in np.linspace(0.0, top, samples + 1)[1:]:
        try:
            K = loaded_stiffness(p, structure, theta, f_cc, f * d)
        except LoadError:
            break
        ratio = min(ratio, float(np.linalg.eigvalsh(K)[0]) / lowest)
    return ratio


def measured_directions(p: ArmParams, structure: Structure, theta: npt.ArrayLike, n: int, f_cc: float | None = None
                        ) -> tuple[list[tuple[float, float]], list[float]]:
    """(the unit directions, their stability margins) of the ``n`` directions 180/n deg apart over the half
    circle with the largest least :func:`stability_margin`, then mean (offsets of a quarter spacing tried,
    ties to the 180/n grid; see the module). f_cc: default the minimum, the level of the maximum force."""
    if n < 2:
        raise ValueError(f"directions: need at least 2, got {n}")
    f = p.f_cc_min if f_cc is None else f_cc
    step = math.pi / n / 4.0
    angles = [k * step for k in range(8 * n)]
    margins = [stability_margin(p, structure, theta, f, (math.cos(a), math.sin(a))) for a in angles]

    def rank(o: int) -> tuple[float, float, bool]:
        half = [margins[(o + 4 * j) % (8 * n)] for j in range(n)]
        return round(min(half), 9), round(sum(half) / n, 9), o % 4 == 0     # ties: on the 180/n grid

    best = max(range(8 * n), key=rank)
    chosen = [(best + 4 * j) % (8 * n) for j in range(n)]
    return [(math.cos(angles[k]), math.sin(angles[k])) for k in chosen], [margins[k] for k in chosen]


def move_guard(p: ArmParams, structure: Structure) -> ReachGuard:
    """The reach guard the arm's controller builds: the structure's overshoot model and the URDF's ranges."""
    return ReachGuard.of_arm(p, arm_structure(structure))


def move_speed(p: ArmParams, structure: Structure, theta_from: npt.ArrayLike, theta_to: npt.ArrayLike, f_cc: float,
               *, limit: float, share: float = 0.7, guard: ReachGuard | None = None) -> float:
    """The rate limit (rad/s per motor) to move the equilibrium from theta_from to theta_to (rad, the arm at
    rest there) at f_cc: ``share`` of the fastest the reach guard accepts for that move, ``limit`` at most
    (see the module). ValueError when the move fits at no speed (its equilibria leave the range)."""
    if not (math.isfinite(limit) and limit > 0.0 and 0.0 < share <= 1.0):
        raise ValueError(f"move speed: need limit > 0 rad/s and share in (0, 1], got {limit}, {share}")
    s = arm_structure(structure)
    g = guard if guard is not None else move_guard(p, structure)
    a, b = np.asarray(theta_from, dtype=float), np.asarray(theta_to, dtype=float)
    m0, m1 = s.motor_angles(p, a, f_cc), s.motor_angles(p, b, f_cc)
    g.measured = (float(a[0]), float(a[1]), 0.0, 0.0)
    fits = g.fitting_speed(m0, m1, limit / share)
    if fits is None:
        raise ValueError(f"the move from theta = {a.round(4).tolist()} to {b.round(4).tolist()} rad fits the joints' "
                         f"range at no rate limit")
    return min(limit, share * fits)
