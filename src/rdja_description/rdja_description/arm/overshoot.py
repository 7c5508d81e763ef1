"""How far an arm's links swing past a rate-limited move of the motor set-points (linear, undamped).

The springs hang the links on the motors: moving the set-points moves the links' equilibrium u, and the
links follow it through the springs, lagging while it moves and swinging past it when it stops. This
module bounds that swing, so a controller can refuse a move that would take a joint beyond its limits.

**Model.** About an equilibrium the links obey

    M e'' + K e = -M u'',    e = theta - u                                                  (1)

with M the links' mass matrix (Pinocchio, :class:`~rdja_description.arm.urdf.ArmModel`), K = Kj the joint
stiffness of the springs (eq. 22-27, or eq. 10 for the 4m arm: the model serves either structure of
:mod:`rdja_description.arm.structure`; at an equilibrium both springs of a pair sit at the co-contraction
elongation dl_cc and the SEA is relaxed, so K is the same at every pose of one co-contraction) and the
joints' friction left out: it only takes energy out, so the bound holds with it. The set-points move on the
straight line from m0 to m1 at the rate limit v (every motor at most v, all arriving together), so u moves
on a straight line too (m is affine in theta, :func:`~rdja_description.arm.inverse.motor_angles_1m2b`),
from u0 to u1 at the constant speed w = (u1 - u0) / T_r for T_r = max_k |m1_k - m0_k| / v; u'' = w delta(t)
- w delta(t - T_r). In the modes K phi_i = omega_i^2 M phi_i, phi_i^T M phi_j = delta_ij, the coordinates
eta_i = phi_i^T M e decouple, eta_i'' + omega_i^2 eta_i = -phi_i^T M u'', and the motion is the sum of

* the free motion from the measured state (e0 = theta - u0, theta'), of amplitude

      a_i = sqrt(eta_i0^2 + (eta_i0' / omega_i)^2),   eta_i0 = phi_i^T M e0,  eta_i0' = phi_i^T M theta'   (2)

* and the ramp from rest: eta_i = -(c_i / omega_i) sin(omega_i t) while u moves (c_i = phi_i^T M w), then a
  swing of amplitude 2 (|c_i| / omega_i) |sin(omega_i T_r / 2)| about u1; both are at most

      b_i = min(2 |c_i| / omega_i, |c_i| T_r)                                                    (3)

  (|c_i| T_r = |phi_i^T M (u1 - u0)|, the mode's share of the move: a short move swings no further than
  it goes; a long one by twice its speed over the mode's frequency).

With the modes in their worst phases, the overshoot **margin** of joint j and the **reach** of the move are

      mu_j = sum_i |phi_ji| (a_i + b_i),   theta_j(t) in [min(u0_j, u1_j) - mu_j, max(u0_j, u1_j) + mu_j]   (4)

for all t >= 0. M changes with theta2 along the move and K with the co-contraction when it changes too, so
mu is the largest of (4) with M and K at u0, the middle of the path and u1. The slow mode is the SEA's
(about 2.9 rad/s with the URDF's links, whatever the co-contraction), the fast one the pair's (9-30 rad/s
from 5 to 100 N): at the default 2 rad/s a long move's margin reaches 1.3-1.6 rad.

How it compares with the simulated arm (its servo drives, the motors' torque limits, the Coriolis terms and
the hardware file's joint friction) is checked in ``rdja_drivers/test/test_arm_links.py``: over long and
short moves at 5 to 100 N the simulated swing stayed below three quarters of mu (23-72 %). Without any
friction the servo's lag and the motors' torque limit (a spring pulled past what its motor holds drags
the motor along) took frictionless runs up to a quarter beyond it: the bound counts on some friction in
the joints to cover what the rigid linear model leaves out.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from rdja_description.arm.inputs import vector
from rdja_description.arm.structure import STRUCTURE_1M2B, ArmStructure
from rdja_description.arm.urdf import ArmModel
from rdja_description.params import ArmParams

__all__ = ["Modes", "MoveReach", "OvershootModel"]

Vec = npt.NDArray[np.float64]


@dataclass(frozen=True)
class Modes:
    """The undamped modes of the links about a pose: omega (2,) rad/s ascending, Phi (2, 2) with the mode
    shapes as columns (Phi^T M Phi = I), and the mass matrix M (2, 2) kg m^2 they are normalised with."""

    omega: Vec
    Phi: Vec
    M: Vec


@dataclass(frozen=True)
class MoveReach:
    """Where a rate-limited move of the set-points may take the joints, by (4): rad, per joint."""

    low: tuple[float, float]       # min(u0, u1) - mu
    high: tuple[float, float]      # max(u0, u1) + mu
    margin: tuple[float, float]    # mu, the overshoot margin
    ramp_time: float               # T_r, s
    omega: tuple[float, float]     # the modes at the end of the move, rad/s (slowest first)

    def beyond(self, lower: Sequence[float], upper: Sequence[float], names: Sequence[str]) -> str:
        """The first joint whose reach leaves [lower, upper] (rad), as a sentence; "" when none does."""
        for j, name in enumerate(names):
            if self.low[j] < lower[j]:
                return (f"{name} may swing down to {self.low[j]:.3f} rad, below its limit {lower[j]:g} rad "
                        f"(overshoot margin {self.margin[j]:.3f} rad)")
            if self.high[j] > upper[j]:
                return (f"{name} may swing up to {self.high[j]:.3f} rad, above its limit {upper[j]:g} rad "
                        f"(overshoot margin {self.margin[j]:.3f} rad)")
        return ""


class OvershootModel:
    """The linear, undamped link dynamics (1) of an arm of ``structure`` about its equilibria (see the module)."""

    def __init__(self, params: ArmParams, arm: ArmModel, structure: ArmStructure = STRUCTURE_1M2B) -> None:
        self.structure = structure
        self.p = structure.check(params)
        self.arm = arm

    def modes(self, theta: npt.ArrayLike, m: npt.ArrayLike) -> Modes:
        """The modes of the links at joint angles theta (rad) hung on the springs of motor angles m (rad).

        K phi = omega^2 M phi through the Cholesky factor M = L L^T: L^-1 K L^-T = V diag(omega^2) V^T,
        Phi = L^-T V. ValueError unless K is positive definite (a slack pair holds nothing)."""
        th = vector(theta, 2, "theta")
        M = self.arm.mass_matrix(th)
        K = self.structure.joint_stiffness(self.p, th, m)
        L = np.linalg.cholesky(M)
        L_inv = np.linalg.inv(L)
        w2, V = np.linalg.eigh(L_inv @ K @ L_inv.T)
        if not w2[0] > 0.0:
            raise ValueError(f"the springs hold no stiffness at theta = {th.tolist()} rad (joint stiffness "
                             f"{K.tolist()} N m/rad): the pair is slack")
        return Modes(omega=np.sqrt(w2), Phi=L_inv.T @ V, M=M)

    def reach(self, m0: npt.ArrayLike, m1: npt.ArrayLike, max_speed: float, theta: npt.ArrayLike | None = None,
              theta_dot: npt.ArrayLike | None = None) -> MoveReach:
        """The reach (4) of moving the set-points from m0 to m1 (rad) at ``max_speed`` rad/s, from the
        measured joint angles theta (rad) and speeds theta_dot (rad/s); None: at rest at u0.

        ValueError for non-finite input, a speed that is not > 0, or set-points that hold the pair slack."""
        n = self.structure.n_motors
        a0 = vector(m0, n, "m0")
        a1 = vector(m1, n, "m1")
        if not (math.isfinite(max_speed) and max_speed > 0.0):
            raise ValueError(f"max_speed: must be finite and > 0 rad/s, got {max_speed}")
        u0, _ = self.structure.equilibrium(self.p, a0)
        u1, _ = self.structure.equilibrium(self.p, a1)
        e0 = np.zeros(2) if theta is None else vector(theta, 2, "theta") - u0
        v0 = np.zeros(2) if theta_dot is None else vector(theta_dot, 2, "theta_dot")
        travel = float(np.max(np.abs(a1 - a0)))
        T_r = travel / max_speed
        du = u1 - u0
        w = du / T_r if T_r > 0.0 else np.zeros(2)
        mu = np.zeros(2)
        omega = np.zeros(2)
        for s in (0.0, 0.5, 1.0):
            md = self.modes(u0 + s * du, a0 + s * (a1 - a0))
            PhiTM = md.Phi.T @ md.M
            eta0, eta0_dot = PhiTM @ e0, PhiTM @ v0
            a = np.hypot(eta0, eta0_dot / md.omega)                                        # (2)
            c = PhiTM @ w
            b = np.minimum(2.0 * np.abs(c) / md.omega, np.abs(PhiTM @ du))               # (3)
            mu = np.maximum(mu, np.abs(md.Phi) @ (a + b))                                # (4)
            omega = md.omega
        lo, hi = np.minimum(u0, u1) - mu, np.maximum(u0, u1) + mu
        return MoveReach(low=(float(lo[0]), float(lo[1])), high=(float(hi[0]), float(hi[1])),
                         margin=(float(mu[0]), float(mu[1])), ramp_time=T_r,
                         omega=(float(omega[0]), float(omega[1])))
