"""The damping through the equilibrium, bounded per mode by the sampled loop's stability.

The arm set-point step damps the links by leading the equilibrium: theta_eq = theta_target − tau_d theta'
(:mod:`rdja_control.arm.setpoint_step`). The springs then add −tau_d Kj theta' to the restoring torque:
in the modes of the links at the target (K phi_i = omega_i² M phi_i, phi_iᵀ M phi_j = δ_ij, K = Kj of the
target's motor angles) each coordinate eta_i = phi_iᵀ M e obeys

    eta_i'' + g_i eta_i' + omega_i² eta_i = 0,     g_i = tau_i omega_i²,   zeta_i = tau_i omega_i / 2     (1)

with tau_i = tau_d for every mode when unbounded. The lead is not instantaneous. Its speed comes from the
differences of the sampled joint angles (half a sample interval T late), low-passed over ``filter_time``
tau_f; the set-points of a sample latch at the next SYNC (one SYNC late) and hold for a period (T/2 more on
average): about

    delta = 2 T                                                                                         (2)

of delay. Above the mode's frequency the mode is its mass alone (an integrator from force to speed), and
the loop of its damping is L(s) = g_i e^(−s delta) / (s (1 + s tau_f)): its phase reaches −π at Omega where

    atan(Omega tau_f) + Omega delta = π / 2,                                                           (3)

and it is stable while g_i < g_c = Omega sqrt(1 + (Omega tau_f)²) (the critical gain). A stiff mode with a
long tau_d crosses it: g_i grows with omega_i². The 4m arm nearly extended at the high level (theta2 =
10 deg, 90 N: omega = 42 rad/s) on its 2 ms SYNC has g_c = 265 s⁻¹, tau_i < 0.15 s, and with 0.2 s
(zeta = 4.2) the mode limit-cycled, its motors at their torque limit; at 20 deg (40 rad/s) 0.2 s is just
stable. Each mode's gain is therefore bounded with a gain margin of ``GAIN_MARGIN``:

    tau_i = min(tau_d, g_c / (GAIN_MARGIN omega_i²))                                                   (4)

and the lead is theta_eq = theta_target − Phi diag(tau_i) Phiᵀ M theta' (= tau_d theta' when no mode is
bounded: Phi Phiᵀ M = I). (3) is the high-frequency form of the sampled loop; against the exact one (the
mode's ZOH discretisation, the filter, the one-SYNC delay) it is within 25 % at omega_i T up to 0.2, so (4)
keeps at least a margin of 1.6 there (tests). Slow modes (omega_i of a few rad/s) are never bounded: g_c /
omega_i² is seconds long.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from rdja_description.arm.structure import ArmStructure
from rdja_description.arm.urdf import ArmModel
from rdja_description.params import ArmParams

__all__ = ["GAIN_MARGIN", "DampingLead", "critical_gain", "loop_delay"]

Vec = npt.NDArray[np.float64]

#: The gain margin (4) keeps on every mode's damping loop.
GAIN_MARGIN = 2.0
#: Bisection steps of (3) (Omega to 2^-50 of its bracket).
_STEPS = 50


def loop_delay(period: float) -> float:
    """The damping's delay (2), s, for drive samples ``period`` s apart."""
    return 2.0 * period


def critical_gain(period: float, filter_time: float) -> float:
    """g_c of (3), 1/s: the gain tau_i omega_i² at which a mode's damping loop (samples ``period`` s apart, the
    speed low-passed over ``filter_time`` s) loses its stability."""
    if not (math.isfinite(period) and period > 0.0 and math.isfinite(filter_time) and filter_time >= 0.0):
        raise ValueError(f"need a period > 0 s and a filter time >= 0 s, got {period}, {filter_time}")
    delta = loop_delay(period)
    low, high = 0.0, 0.5 * math.pi / delta
    for _ in range(_STEPS):
        mid = 0.5 * (low + high)
        if math.atan(mid * filter_time) + mid * delta < 0.5 * math.pi:
            low = mid
        else:
            high = mid
    return low * math.sqrt(1.0 + (low * filter_time) ** 2)


class DampingLead:
    """The lead of the equilibrium per unit of joint speed, bounded per mode (see the module).

    :meth:`matrix` gives the (n, 2) matrix that turns the joint speed theta' (rad/s) into the motor angles'
    shift (rad) for the requested tau_d at a target (theta and its motor angles), and :attr:`taus` the
    tau_i it used (slowest mode first), :attr:`omegas` the modes' frequencies (rad/s)."""

    def __init__(self, params: ArmParams, structure: ArmStructure, filter_time: float) -> None:
        self.p = params
        self.structure = structure
        self.filter_time = float(filter_time)
        self._to_motors = structure.spring_jacobian(params) / params.r_m     # d(motors)/d(theta_eq) · −1
        self._arm: ArmModel | None = None                                     # (built when first needed)
        self._gains: dict[float, float] = {}
        self.taus: tuple[float, float] = (0.0, 0.0)
        self.omegas: tuple[float, float] = (0.0, 0.0)

    def gain(self, period: float) -> float:
        """g_c (3) for ``period`` s (cached per period)."""
        g = self._gains.get(period)
        if g is None:
            g = self._gains[period] = critical_gain(period, self.filter_time)
        return g

    def matrix(self, theta: npt.ArrayLike, motors: npt.ArrayLike, tau_d: float, period: float) -> Vec:
        """The lead (n, 2): motor angles (rad) per joint speed (rad/s), tau_i per mode (4) at theta (rad) with
        the springs of ``motors`` (rad), samples ``period`` s apart. Unbounded (tau_d on both modes) when the
        springs hold no stiffness there."""
        if self._arm is None:
            self._arm = ArmModel(self.p.urdf)
        th = np.asarray(theta, dtype=float)
        M = self._arm.mass_matrix(th)
        K = np.asarray(self.structure.joint_stiffness(self.p, th, motors), dtype=float)
        L_inv = np.linalg.inv(np.linalg.cholesky(M))
        w2, V = np.linalg.eigh(L_inv @ K @ L_inv.T)
        if not w2[0] > 0.0:
            self.taus, self.omegas = (tau_d, tau_d), (0.0, 0.0)
            return np.asarray(self._to_motors * tau_d)
        g_c = self.gain(period)
        taus = np.minimum(tau_d, g_c / (GAIN_MARGIN * w2))
        Phi = L_inv.T @ V
        self.taus = (float(taus[0]), float(taus[1]))
        self.omegas = (math.sqrt(float(w2[0])), math.sqrt(float(w2[1])))
        return np.asarray(self._to_motors @ (Phi @ np.diag(taus) @ Phi.T @ M))
