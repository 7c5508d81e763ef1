"""Torque-gain and friction compensation: eq. 40-41 of a joint with the identified non-ideal effects.

The joint a calibrated parameter set describes (:mod:`rdja_description.rdja.compensation`) moves by

    M_A q_A'' = G tau_r + tau_Ak + Jᵀ tau_E - F_A(q_A'),    G = diag(g1, g2)                (eq. 40-41)

with tau_r the motor torques the drives report (their commands, N tau_m) and F_A the friction in q_A space:
each motor's N_i F_i(N_i q_Ai') on its actuator (the motor's law at its shaft, seen through its gear) and the
output's Jᵀ F_o(J q_A'), each point's

    F(v) = (F_C + (F_S - F_C) exp(-(v / v_S)²)) sat(v / max(v_eps, |dv| / 2)) + b v

Eq. 42 gives the actuator torque tau_42 the joint of the model needs. Two uses:

* the controller commands tau_r = G⁻¹ (tau_42 + F_A(v)) with v the actuator speeds over the period the
  command acts in (the delay compensation's prediction): the joint then moves as eq. 42's model, the friction
  paid and the torque constants corrected (:meth:`CompensationLaw.command`);
* the estimator takes the net torque G tau_r - F_A(v), v the speeds over the interval the reported torque
  acted in (the position difference), as the motor torque of its observer and velocity filter: what is left
  for the external torque is tau_E, not the friction (:meth:`CompensationLaw.applied`); the controller's
  prediction takes the same net torque of the command in flight.

over a SYNC period of mean speed v in which the speed changes by dv (plant_file's law at v, with the sign
averaged over the period): a torque held over a period (the drives' zero-order hold) cannot follow a
reversal inside it, and the mean of sign(v(t)) over a period of linear v(t) is sat(v / (|dv| / 2)), sat(x) =
min(1, max(-1, x)). The smoothing speed v_eps (the estimate's noise) is its least width: below it the dry
friction is compensated in proportion. At rest a dry contact holds any torque up to its breakaway either
way, which no speed measurement tells: what it holds then is unobservable without a torque sensor, and a
stuck joint stays stuck under a load below its breakaway whatever is compensated (where that limits the
admittance: docs/measurements, the calibration page). Plain floats (1 kHz). ROS-free.
"""

from __future__ import annotations

import math

from rdja_description.rdja.compensation import Compensation, load_compensation
from rdja_description.rdja.model import RdjaModel

__all__ = ["CompensationLaw", "compensation_of"]


class _Point:
    """One friction point in its own coordinate (rad/s), its law in plain floats."""

    __slots__ = ("b", "coulomb", "eps", "inv_vs", "rise")

    def __init__(self, coulomb: float, static: float, v_s: float, viscous: float, eps: float) -> None:
        self.coulomb = coulomb
        self.rise = static - coulomb
        self.inv_vs = 1.0 / v_s if v_s > 0.0 and static > coulomb else 0.0
        self.b = viscous
        self.eps = eps

    def torque(self, v: float, dv: float) -> float:
        """F(v) of the module at the mean speed v of a period over which the speed changes by dv (N m, along v)."""
        dry = self.coulomb
        if self.inv_vs > 0.0:
            x = v * self.inv_vs
            dry += self.rise * math.exp(-x * x)
        half = 0.5 * abs(dv)
        s = v / (half if half > self.eps else self.eps)
        s = 1.0 if s > 1.0 else (-1.0 if s < -1.0 else s)
        return dry * s + self.b * v


class CompensationLaw:
    """The compensation of one joint (see the module); ``compensation.active`` False: the identity."""

    def __init__(self, model: RdjaModel, compensation: Compensation) -> None:
        self.compensation = compensation
        N1, N2 = (float(n) for n in model.N)
        self._N = (N1, N2)
        self._J = (model.J1, model.J2)
        f1, f2, fo = compensation.friction
        e1, e2, eo = compensation.smoothing
        self._points = (_Point(f1.coulomb, f1.static, f1.stribeck_velocity, f1.viscous, e1),
                        _Point(f2.coulomb, f2.static, f2.stribeck_velocity, f2.viscous, e2),
                        _Point(fo.coulomb, fo.static, fo.stribeck_velocity, fo.viscous, eo))
        g1, g2 = compensation.torque_gain
        self._g = (float(g1), float(g2))

    def friction(self, v1: float, v2: float, dv1: float = 0.0, dv2: float = 0.0) -> tuple[float, float]:
        """F_A (N m on the actuators) over a period of mean actuator speeds v1, v2 (rad/s) that change by dv1, dv2
        over it (the module: the sign's mean over the period)."""
        N1, N2 = self._N
        J1, J2 = self._J
        p1, p2, po = self._points
        out = po.torque(J1 * v1 + J2 * v2, J1 * dv1 + J2 * dv2)
        return N1 * p1.torque(N1 * v1, N1 * dv1) + J1 * out, N2 * p2.torque(N2 * v2, N2 * dv2) + J2 * out

    def command(self, tau1: float, tau2: float, v1: float, v2: float, dv1: float = 0.0,
                dv2: float = 0.0) -> tuple[float, float]:
        """The motor torques to command (N m, actuator side) for the net torques tau1, tau2 over a period of mean
        speeds v1, v2 changing by dv1, dv2 (rad/s)."""
        f1, f2 = self.friction(v1, v2, dv1, dv2)
        g1, g2 = self._g
        return (tau1 + f1) / g1, (tau2 + f2) / g2

    def applied(self, u1: float, u2: float, v1: float, v2: float, dv1: float = 0.0,
                dv2: float = 0.0) -> tuple[float, float]:
        """The net torques (N m) of reported motor torques u1, u2 over a period of mean speeds v1, v2 changing
        by dv1, dv2: G u - F_A."""
        f1, f2 = self.friction(v1, v2, dv1, dv2)
        g1, g2 = self._g
        return g1 * u1 - f1, g2 * u2 - f2


def compensation_of(model: RdjaModel) -> CompensationLaw | None:
    """The compensation the model's parameter set turns on (its ``compensation`` section), None if nothing;
    ParameterError for a section that does not fit."""
    comp = load_compensation(model.params.source)
    return CompensationLaw(model, comp) if comp.active else None
