"""The motor power limit (eq. 47) over the SYNC period a command acts in, not at one speed.

The command computed from the sample at SYNC k acts from SYNC k+1 to k+2, held (CiA 402 cyclic synchronous
torque), while the command in flight acts from k to k+1 (:mod:`~rdja_control.rdja.prediction`). eq. 47
bounds |P| = |tau_m q_m'| with the motor speed **at the time the torque acts**, and that speed moves fast:
a motor torque of 0.692 N m changes motor 1's speed by about 460 rad/s in one 1 ms period (M_A of
nagai2011 reflected to the shaft, N1 = 60), against the 72 rad/s at which 0.692 N m makes 50 W. A power clip
at one speed (the sample's, or a prediction's under the command in flight) therefore lets through a torque
whose power, while it acts, is far above P_max: after a braking command of -0.692 N m at +98 rad/s, the
prediction under it has the motor reversed within the horizon, so +0.692 N m counted as braking and was
sent, which is 0.692 x 98 = 67.8 W at the sample it answers and as much again when the motor, reversed and
driven back by it, passes +98 rad/s at the end of its period.

:class:`ActingPower` bounds each motor's motoring power at every speed between the sample and the end of
the period the command acts in:

* v_k, the speed at the sample (the figure a recording pairs the command with, and the one the driver's
  own cut uses);
* v(k+1), the speed when the command starts to act: the state predicted one period ahead under the
  command in flight (exact ZOH of eq. 40-41, :func:`~rdja_description.rdja.dynamics.discretize`);
* v(k+2) = c + G tau, the speed at the end of its period, affine in the command itself (G: the ZOH's speed
  per actuator torque over one period; c: the rest of eq. 40-41, spring and tau_E held). Within the period
  the speed is close to a straight line (the spring mode, 45 Hz, turns it by 0.28 rad a period), so the
  largest tau q' lies at one of its ends.

A torque that opposes the speed at all three (braking) is bounded by the torque limit alone, the rule of
:mod:`rdja_description.rdja.limits`. For the end of the period the bound includes the torque's own
acceleration: tau (b + g tau) <= P_max with b = sign(tau) (c + G_ij tau_j) and g = G_ii > 0, so
|tau| <= 2 P_max / (b + sqrt(b^2 + 4 g P_max)) (the positive root, in the form without cancellation). At rest
and unloaded that is sqrt(P_max / g) = 0.27 N m for motor 1 in the first period (0.692 N m would end it at
461 rad/s and 319 W); under a load the motor balances, c carries the load's acceleration and the holding
torque passes; at speed the bound is P_max / |v(k+2)|. The other motor's torque enters through the
coupling G_ij: two passes take each motor with the other's limited torque.

Pure functions of floats; actuator-side torques (N m) and velocities (rad/s) (the power is the same on
both sides of a lossless gear).
"""

from __future__ import annotations

import math

from rdja_description.rdja.dynamics import discretize, state_space
from rdja_description.rdja.model import RdjaModel

__all__ = ["ActingPower"]


class ActingPower:
    """eq. 47 for a command of one model's actuators over the SYNC period it acts in (see the module)."""

    __slots__ = ("_end", "_start", "period", "power_max1", "power_max2")

    def __init__(self, model: RdjaModel, period: float) -> None:
        if not (math.isfinite(period) and period > 0.0):
            raise ValueError(f"period must be finite and > 0 s, got {period}")
        self.period = float(period)
        self.power_max1, self.power_max2 = (float(p) for p in model.power_max)
        Phi, Gamma = discretize(*state_space(model), self.period)
        # x = [q_A1, q_A2e, q_A1', q_A2'], u = [tau_Am1, tau_Am2, tau_E]; q_A1 moves nothing (A's column 0 is 0)
        self._start = tuple(tuple(float(c) for c in (*Phi[r, 1:], *Gamma[r])) for r in (1, 2, 3))
        self._end = tuple(tuple(float(c) for c in (*Phi[r, 1:], *Gamma[r])) for r in (2, 3))

    def speeds(self, q_A2e: float, v1: float, v2: float, u1: float, u2: float,
               tau_E: float) -> tuple[tuple[float, float, float], tuple[float, float]]:
        """((q_A2e, v1, v2) when the next command starts to act, one period after the sample (q_A2e rad,
        v1, v2 rad/s) under the command in flight u1, u2 (N m); (c1, c2) its end speeds without the next
        command (rad/s)). tau_E N m, held."""
        a, b, c = self._start
        e = a[0] * q_A2e + a[1] * v1 + a[2] * v2 + a[3] * u1 + a[4] * u2 + a[5] * tau_E
        w1 = b[0] * q_A2e + b[1] * v1 + b[2] * v2 + b[3] * u1 + b[4] * u2 + b[5] * tau_E
        w2 = c[0] * q_A2e + c[1] * v1 + c[2] * v2 + c[3] * u1 + c[4] * u2 + c[5] * tau_E
        r1, r2 = self._end
        return ((e, w1, w2), (r1[0] * e + r1[1] * w1 + r1[2] * w2 + r1[5] * tau_E,
                              r2[0] * e + r2[1] * w1 + r2[2] * w2 + r2[5] * tau_E))

    def end_speeds(self, q_A2e: float, v1: float, v2: float, u1: float, u2: float, tau_E: float,
                   tau1: float, tau2: float) -> tuple[float, float]:
        """The actuator speeds at the end of the period the command (tau1, tau2) acts in, rad/s."""
        _, (c1, c2) = self.speeds(q_A2e, v1, v2, u1, u2, tau_E)
        r1, r2 = self._end
        return c1 + r1[3] * tau1 + r1[4] * tau2, c2 + r2[3] * tau1 + r2[4] * tau2

    def limit(self, tau1: float, tau2: float, q_A2e: float, v1: float, v2: float, u1: float, u2: float,
              tau_E: float) -> tuple[float, float, bool]:
        """(tau1, tau2 within eq. 47 over the period they act in, whether that cut one).

        The actuator-side command (tau1, tau2) N m for the sample with spring deflection q_A2e (rad) and
        actuator speeds v1, v2 (rad/s), with (u1, u2) N m in flight and tau_E (N m) at the output.
        """
        a, b, c = self._start               # (speeds(), written out: this runs once a sample)
        e = a[0] * q_A2e + a[1] * v1 + a[2] * v2 + a[3] * u1 + a[4] * u2 + a[5] * tau_E
        s1 = b[0] * q_A2e + b[1] * v1 + b[2] * v2 + b[3] * u1 + b[4] * u2 + b[5] * tau_E
        s2 = c[0] * q_A2e + c[1] * v1 + c[2] * v2 + c[3] * u1 + c[4] * u2 + c[5] * tau_E
        r1, r2 = self._end
        c1 = r1[0] * e + r1[1] * s1 + r1[2] * s2 + r1[5] * tau_E
        c2 = r2[0] * e + r2[1] * s1 + r2[2] * s2 + r2[5] * tau_E
        g11, g12, g21, g22 = r1[3], r1[4], r2[3], r2[4]
        p1, p2 = self.power_max1, self.power_max2
        e1 = c1 + g11 * tau1 + g12 * tau2
        e2 = c2 + g21 * tau1 + g22 * tau2
        if (tau1 * v1 <= p1 and tau1 * s1 <= p1 and tau1 * e1 <= p1
                and tau2 * v2 <= p2 and tau2 * s2 <= p2 and tau2 * e2 <= p2):
            return tau1, tau2, False        # (the common case: within the limit at all three speeds)
        out1, out2 = tau1, tau2
        for _ in range(2):
            new1 = _bound(out1, p1, v1, s1, c1 + g12 * out2, g11)
            new2 = _bound(out2, p2, v2, s2, c2 + g21 * new1, g22)
            if new1 == out1 and new2 == out2:
                break
            out1, out2 = new1, new2
        return out1, out2, out1 != tau1 or out2 != tau2


def _bound(tau: float, power_max: float, v_sample: float, v_start: float, c: float, g: float) -> float:
    """``tau`` (N m) with its motoring power at most ``power_max`` (W) at the speeds ``v_sample``, ``v_start``
    and, with its own acceleration, at the end c + g tau (rad/s)."""
    if tau == 0.0 or not math.isfinite(power_max):
        return tau
    s = 1.0 if tau > 0.0 else -1.0
    w = s * tau
    cap = w
    for v in (v_sample, v_start):
        if s * v > 0.0 and w * s * v > power_max:
            cap = min(cap, power_max / (s * v))
    b = s * c
    if w * (b + g * w) > power_max:
        cap = min(cap, 2.0 * power_max / (b + math.sqrt(b * b + 4.0 * g * power_max)))
    return s * cap if cap < w else tau
