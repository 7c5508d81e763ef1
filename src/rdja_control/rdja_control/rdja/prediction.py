"""Compensation of the drives' transport delay by state prediction.

On the bus (CiA 402 cyclic synchronous torque) the command computed from the state sampled at SYNC k acts
from SYNC k+1 to k+2, held constant (zero-order hold); during [k, k+1] the command computed one cycle
earlier is in flight. Applying eq. 42 to the sampled state therefore acts on a state that is on average
1.5 cycles old, which adds phase lag: at 1 kHz and zeta = 0.7 the output step overshoot grows from 4.6 % to
8.5 % at Kd = 50 N m/rad. Predicting the state ``lead_cycles`` periods ahead with the exact ZOH solution of
eq. 40-41 (:func:`~rdja_description.rdja.dynamics.discretize` of
:func:`~rdja_description.rdja.dynamics.state_space`) under the in-flight command, and applying eq. 42 to the
predicted state, restores the designed response (:mod:`rdja_control.rdja.closed_loop` measures it).
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from rdja_description.fast import all_finite
from rdja_description.rdja.dynamics import discretize, state_space
from rdja_description.rdja.model import RdjaModel

__all__ = ["StatePredictor"]

Vec = npt.NDArray[np.float64]


def _pair(name: str, value: npt.ArrayLike) -> Vec:
    v = np.asarray(value, dtype=float)
    if v.shape != (2,):
        raise ValueError(f"{name} must have shape (2,), got {v.shape}")
    return v


class StatePredictor:
    """The actuator state ``lead_cycles * period`` seconds ahead under a held command (eq. 40-41, exact ZOH).

    x = [q_A1, q_A2e, q_A1', q_A2'] and u = [tau_Am1, tau_Am2, tau_E] as in
    :func:`~rdja_description.rdja.dynamics.state_space`; tau_E is taken as constant over the horizon.
    """

    def __init__(self, model: RdjaModel, period: float, lead_cycles: float = 1.5) -> None:
        if not (math.isfinite(period) and period > 0.0):
            raise ValueError(f"period must be finite and > 0 s, got {period}")
        if not (math.isfinite(lead_cycles) and lead_cycles >= 0.0):
            raise ValueError(f"lead_cycles must be finite and >= 0, got {lead_cycles}")
        self.model = model
        self._J1, self._J2, self._K_r = model.J1, model.J2, model.K_r
        self.period = float(period)
        self.lead_cycles = float(lead_cycles)
        self.horizon = self.period * self.lead_cycles
        if self.horizon > 0.0:
            Phi, Gamma = discretize(*state_space(model), self.horizon)
        else:
            Phi, Gamma = np.eye(4), np.zeros((4, 3))
        self.Phi: Vec = Phi
        self.Gamma: Vec = Gamma
        # x_pred = G [x; u], one tuple of 7 coefficients per state, for scalar arithmetic at 1 kHz
        self._rows = tuple(tuple(float(c) for c in row) for row in np.hstack([Phi, Gamma]))

    def _advance(self, z: tuple[float, ...]) -> tuple[float, float, float, float]:
        a, b, c, d, e, f, g = z
        r0, r1, r2, r3 = self._rows
        return (r0[0] * a + r0[1] * b + r0[2] * c + r0[3] * d + r0[4] * e + r0[5] * f + r0[6] * g,
                r1[0] * a + r1[1] * b + r1[2] * c + r1[3] * d + r1[4] * e + r1[5] * f + r1[6] * g,
                r2[0] * a + r2[1] * b + r2[2] * c + r2[3] * d + r2[4] * e + r2[5] * f + r2[6] * g,
                r3[0] * a + r3[1] * b + r3[2] * c + r3[3] * d + r3[4] * e + r3[5] * f + r3[6] * g)

    def predict(self, q_A: npt.ArrayLike, q_A_dot: npt.ArrayLike, q_A2e: float,
                tau_Am_inflight: npt.ArrayLike, tau_E: float) -> tuple[Vec, Vec, float]:
        """Predicted (q_A (2,) rad, q_A_dot (2,) rad/s, q_A2e rad) one horizon ahead.

        ``tau_Am_inflight`` (2,) is the actuator-side command the drives hold now (N m), ``tau_E`` the
        external torque at the output (N m). The spring zero q_A2 - q_A2e is kept. Raises ValueError on a
        non-finite or wrongly shaped input.
        """
        qa = _pair("q_A", q_A)
        va = _pair("q_A_dot", q_A_dot)
        ua = _pair("tau_Am_inflight", tau_Am_inflight)
        z = (float(qa[0]), float(q_A2e), float(va[0]), float(va[1]), float(ua[0]), float(ua[1]), float(tau_E))
        if not all(math.isfinite(v) for v in (*z, float(qa[1]))):
            raise ValueError(
                "prediction input must be finite: "
                f"q_A={qa.tolist()}, q_A_dot={va.tolist()}, q_A2e={q_A2e}, "
                f"tau_Am_inflight={ua.tolist()}, tau_E={tau_E}")
        x0, x1, x2, x3 = self._advance(z)
        return np.array((x0, float(qa[1]) + (x1 - z[1]))), np.array((x2, x3)), x1

    def predict_joint(self, q1: float, q: float, q1_dot: float, q_dot: float, tau_A2k: float,
                      tau_Am_inflight: npt.ArrayLike, tau_E: float
                      ) -> tuple[float, float, float, float, float]:
        """The same prediction in the impedance law's coordinates (eq. 17-20, 39).

        Takes and returns (q1, q, q1_dot, q_dot, tau_A2k): q1 = J1 q_A1, q = J q_A (rad), their rates
        (rad/s) and the spring torque tau_A2k = -K_r q_A2e (N m; 0 without springs), so that
        ``law.torque(*predictor.predict_joint(...), tau_E, q_d)`` is eq. 42 on the predicted state.
        """
        J1, J2, K_r = self._J1, self._J2, self._K_r
        if type(tau_Am_inflight) is np.ndarray and tau_Am_inflight.shape == (2,):
            u0, u1 = tau_Am_inflight.tolist()
        else:
            u = _pair("tau_Am_inflight", tau_Am_inflight)
            u0, u1 = float(u[0]), float(u[1])
        q_A2 = (q - q1) / J2
        q_A2e = -tau_A2k / K_r if K_r > 0.0 else q_A2
        z = (q1 / J1, q_A2e, q1_dot / J1, (q_dot - q1_dot) / J2, u0, u1, tau_E)
        if not all_finite((*z, q, tau_A2k)):
            raise ValueError(
                f"prediction input must be finite: q1={q1}, q={q}, q1_dot={q1_dot}, q_dot={q_dot}, "
                f"tau_A2k={tau_A2k}, tau_Am_inflight={[u0, u1]}, tau_E={tau_E}")
        x0, x1, x2, x3 = self._advance(z)
        q1_p = J1 * x0
        q1_dot_p = J1 * x2
        return (q1_p, q1_p + J2 * (q_A2 + (x1 - q_A2e)), q1_dot_p, q1_dot_p + J2 * x3,
                -K_r * x1 if K_r > 0.0 else 0.0)
