"""The regression of eq. 40-41 over windows of a record: linear in every parameter but the Stribeck velocities.

Weighting eq. 40-41 with the triangle phi of window k (1 at t_k, falling to 0 at t_(k-m) and t_(k+m): a
piecewise-linear function with its knots at the samples) and dividing by its integral m T integrates each
term from the samples alone:

    ∫ phi q_A'' dt / mT = (q_(k+m) - 2 q_k + q_(k-m)) / (m T)²                    (exact for any C¹ motion:
                                                                                    phi'' is three impulses)
    ∫ phi tau dt / mT   = sum_j tau_(j-1,j] (phi_(j-1) + phi_j) / 2m                (exact: held torques)
    ∫ phi q_A2 dt / mT  = (sum_j phi_j q2_j + (q2_(k+m) - 2 q2_k + q2_(k-m)) / 12m) / m
                                                                                  (trapezoid with its
                                                                                   Euler-Maclaurin term)
    ∫ phi q_A' dt / mT  = (∫_k^(k+m) q dt - ∫_(k-m)^k q dt) / (m T)²                (trapezoid)

(m = 1 is the hat of two periods and the spring term Numerov's (q_(k-1) + 10 q_k + q_(k+1)) / 12.) A wider
triangle is a low-pass of the equation, not an approximation of it: the acceleration term's noise from the
encoders' quantisation falls as 1/m² while each term keeps its exact weight. With a_k, v_k and s_k the
three weighted motions, u_k the drives' weighted effort (tau_A = N tau_m as they report it, 0x6077) and E_k
the known output load's, each window gives two rows (actuator 1, 2):

    M_A a + [0, K_r s] + D v + F(v) + c - G u = Jᵀ E                                   (eq. 40-41)

with M_A = [[M_A11, M_A12], [M_A12, M_A22]] (eq. 13), G = diag(g1, g2) the torque gains (applied / reported
torque), D = diag(N1² b1, N2² b2) + b_out Jᵀ J the viscous friction (b at the motor shafts and the output),
c a torque offset per row (row 2's is -K_r times the spring zero), and the dry friction of each point
(motor i at its shaft, seen through N_i; the output along J) at the window's mean speed

    F = N_i (F_C + (F_S - F_C) exp(-(v_m / v_S)²)) sign(v_m)                            (plant_file's law)

which is linear in F_C and F_S - F_C for given Stribeck velocities v_S. The breakaway's share is the window's
weighted mean over its intervals, sum_j w_j exp(-(v_j / v_S)²) with the interval speeds v_j and the effort
term's weights w_j (:data:`STRIBECK_BLOCK` intervals at a time at the output), not the curve at the window's
mean speed: over a window whose speed changes (a multisine, the resonance phase's sinusoids) the curve's
mean differs from its value at the mean speed, by as much as the breakaway itself where the window spans
v_S, and the viscous column, the one that rises with the speed there, took up the difference (motor 2's b
came out 18 % low on two plants). A row holds only while its
friction points slip without a reversal over the window (every interval speed beyond ``slip`` of each
point, one sign): a point at rest holds any torque up to its breakaway, which no equation gives; and
while the motoring power stays below ``POWER_SHARE`` of P_max (eq. 47): beyond it the drive's power limit
cuts the torque within the period, and its one reported effort is not the torque that acted; and while the
efforts are the commands (:attr:`~rdja_control.calibration.data.CalibrationData.followed`: a stop's
position hold changes the torque within the period too). ROS-free.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from rdja_control.calibration.data import CalibrationData, DataError
from rdja_description.rdja.model import RdjaModel

__all__ = ["COLUMNS", "POINTS", "Regression", "Windows"]

Vec = npt.NDArray[np.float64]
Mask = npt.NDArray[np.bool_]

#: The linear unknowns, in column order, with their units.
COLUMNS: tuple[tuple[str, str], ...] = (
    ("M_A11", "kg m^2"), ("M_A12", "kg m^2"), ("M_A22", "kg m^2"), ("K_r", "N m/rad"),
    ("g1", ""), ("g2", ""),
    ("b1", "N m s/rad"), ("b2", "N m s/rad"), ("b_out", "N m s/rad"),
    ("F_C1", "N m"), ("dF1", "N m"), ("F_C2", "N m"), ("dF2", "N m"), ("F_Cout", "N m"), ("dFout", "N m"),
    ("c1", "N m"), ("c2", "N m"),
)
#: Share of the motor power limit P_max (eq. 47) above which a window is left out (the drive may have cut the
#: torque within it).
POWER_SHARE = 0.9
#: The output's slip is judged on the speed over this many intervals: its speed is a sum of both encoders'
#: steps (J1 q_A1 + J2 q_A2), the coarser actuator 2's dominating, and the output's Stribeck velocity is low.
OUTPUT_BLOCK = 2
#: The friction points: motor 1, motor 2 (at their shafts), the output.
POINTS = ("motor1", "motor2", "output")
#: Intervals per block over which the output's Stribeck term takes its speed (its speed quantisation, a sum
#: of both encoders' steps, is a fifth of its Stribeck velocity per interval); the motors' take each interval.
STRIBECK_BLOCK = (1, 1, 2)


@dataclass(frozen=True)
class Windows:
    """The per-window quantities of a record (see the module): a (n, 2) rad/s², v (n, 2) rad/s of the
    actuators, v_out rad/s of the output, s2 rad, u (n, 2) N m, E N m, and where each point slips."""

    a: Vec
    v: Vec
    v_out: Vec
    s2: Vec
    u: Vec
    E: Vec
    slipping: tuple[Mask, Mask, Mask]     # motor 1, motor 2, output
    t: Vec
    unclipped: tuple[Mask, Mask]          # actuator 1, 2: the motoring power below POWER_SHARE of P_max, and
                                          # the drives applying the commands (CalibrationData.followed)
    interval_speeds: Vec                  # (n, 2m, 2) rad/s: each actuator's speed over each interval
    interval_weights: Vec                 # (2m,) the triangle's weight of each interval (the effort term's)

    @classmethod
    def of(cls, data: CalibrationData, model: RdjaModel, slip: tuple[float, float, float], half_width: int = 4,
           stride: int | None = None) -> Windows:
        """The windows of ``half_width`` m periods each side, every ``stride`` samples (default m), over evenly
        spaced samples (a window across a gap or a repeated stamp is left out); ``slip`` (rad/s of the actuators
        and the output) the least interval speed of a slipping point."""
        m = int(half_width)
        if m < 1:
            raise ValueError(f"half_width must be >= 1 period, got {half_width}")
        step = m if stride is None else int(stride)
        t, q, T = data.t, data.q_A, data.period
        n = len(t)
        even = np.abs(np.diff(t) - T) <= 0.05 * T                 # interval j -> j + 1
        # every interval of the window k - m .. k + m even: a running count over the intervals
        bad = np.concatenate([[0], np.cumsum(~even)])
        centers = np.arange(m, n - m, step)
        ok = bad[centers + m] - bad[centers - m] == 0
        k = centers[ok]
        if len(k) < 100:
            raise DataError(f"{data.source}: {len(k)} windows of {2 * m + 1} evenly spaced samples ({T * 1e3:.3g} ms "
                            "apart); the samples have gaps")
        offsets = np.arange(-m, m + 1)
        idx = k[:, None] + offsets[None, :]                         # (windows, 2m + 1) sample indices
        phi = 1.0 - np.abs(offsets) / m                              # the triangle at the samples
        Q = q[idx]                                                   # (windows, 2m + 1, 2)
        first, mid, last = Q[:, 0], Q[:, m], Q[:, -1]
        D = last - 2.0 * mid + first
        a = D / (m * T) ** 2
        halves = 0.5 * (Q[:, 1:] + Q[:, :-1])                        # trapezoid of each interval / T
        v = (halves[:, m:].sum(axis=1) - halves[:, :m].sum(axis=1)) / (m * m * T)
        s2 = (np.einsum("j,wj->w", phi, Q[:, :, 1]) + D[:, 1] / (12.0 * m)) / m
        weights = 0.5 * (phi[1:] + phi[:-1]) / m                    # per interval (j-1, j]: (phi_(j-1) + phi_j) / 2m
        eff = data.effort[idx[:, 1:]]                                # effort of sample j acted over (j-1, j]
        u = np.einsum("j,wji->wi", weights, eff)
        E = np.einsum("j,wj->w", weights, data.load[idx[:, :-1]])    # load of sample j acts over (j, j+1]
        J1, J2 = model.J1, model.J2
        speeds = np.diff(Q, axis=1) / T                              # (windows, 2m, 2) interval speeds
        out = J1 * speeds[:, :, 0] + J2 * speeds[:, :, 1]

        def slipping(x: Vec, least: float, block: int = 1) -> Mask:
            if block > 1:                       # speeds over blocks of intervals: less noise, coarser in time
                x = x.reshape(len(x), -1, block).mean(axis=2)
                least = least / block
            return np.asarray(np.all(x > least, axis=1) | np.all(x < -least, axis=1))

        masks = (slipping(speeds[:, :, 0], slip[0]), slipping(speeds[:, :, 1], slip[1]),
                 slipping(out, slip[2], OUTPUT_BLOCK if m % OUTPUT_BLOCK == 0 else 1))
        # the drive's power limit (eq. 47) cuts the torque within a period: the one effort reported is not
        # then the torque that acted
        unclipped = tuple(np.asarray(np.all(eff[:, :, i] * speeds[:, :, i] < POWER_SHARE * float(model.power_max[i]),
                                            axis=1)) for i in range(2))
        if data.followed is not None:        # the drives applied the experiment's commands (no stop's hold)
            followed = np.all(data.followed[idx[:, 1:]], axis=1)
            unclipped = (unclipped[0] & followed, unclipped[1] & followed)
        return cls(a=a, v=v, v_out=J1 * v[:, 0] + J2 * v[:, 1], s2=s2, u=u, E=E, slipping=masks, t=t[k],
                   unclipped=(unclipped[0], unclipped[1]), interval_speeds=speeds, interval_weights=weights)

    def stribeck_share(self, index: npt.NDArray[np.intp], point: int, c: tuple[float, float], v_S: float
                       ) -> tuple[Vec, Vec]:
        """For the windows ``index``: the weighted mean over their intervals of friction point ``point``'s
        breakaway share exp(-(v / v_S)²) and of its derivative by log v_S, 2 (v / v_S)² exp(-(v / v_S)²), with
        v = c1 q_A1' + c2 q_A2' the point's speed (a motor's at its shaft: c = N_i e_i; the output's: c = J).
        See the module."""
        s = self.interval_speeds[index]
        x = c[0] * s[:, :, 0] + c[1] * s[:, :, 1]
        block = STRIBECK_BLOCK[point]
        if block > 1 and x.shape[1] % block == 0:     # each block's mean speed over its intervals
            x = np.repeat(x.reshape(len(x), -1, block).mean(axis=2), block, axis=1)
        z = (x / v_S) ** 2
        e = np.exp(-z)
        w = self.interval_weights
        return e @ w, (2.0 * z * e) @ w

    @property
    def rows(self) -> tuple[Mask, Mask]:
        """Which windows give row 1 (motor 1 and the output slip) and row 2 (motor 2 and the output slip)."""
        m1, m2, out = self.slipping
        p1, p2 = self.unclipped
        return m1 & out & p1, m2 & out & p2


class Regression:
    """The stacked rows of a record's windows and their columns (:data:`COLUMNS`) for given Stribeck velocities."""

    def __init__(self, windows: Windows, model: RdjaModel) -> None:
        self.windows = windows
        self.model = model
        r1, r2 = windows.rows
        self.index1 = np.flatnonzero(r1)
        self.index2 = np.flatnonzero(r2)
        self.n1, self.n2 = len(self.index1), len(self.index2)
        N1, N2 = (float(n) for n in model.N)
        self.N = (N1, N2)
        self.J = (model.J1, model.J2)

    def speeds(self) -> tuple[Vec, Vec, Vec]:
        """The slipping speeds of each point in the rows, at its own coordinate: motor 1 and motor 2 at their
        shafts (N_i q_Ai') over the rows of their actuator, the output over both rows."""
        w = self.windows
        N1, N2 = self.N
        out = np.concatenate([w.v_out[self.index1], w.v_out[self.index2]])
        return N1 * w.v[self.index1, 0], N2 * w.v[self.index2, 1], out

    def matrix(self, v_S: tuple[float, float, float]) -> tuple[Vec, Vec, Vec]:
        """(A, b, d): the rows (row-1 windows then row-2 windows) of the regression with Stribeck velocities
        ``v_S`` (rad/s: motor 1, motor 2 at their shafts; the output), and d A / d log v_S for each point
        (dF column only; stacked as three column vectors)."""
        w = self.windows
        N1, N2 = self.N
        J1, J2 = self.J
        i1, i2 = self.index1, self.index2
        n1, n2 = self.n1, self.n2
        A = np.zeros((n1 + n2, len(COLUMNS)))
        b = np.empty(n1 + n2)
        dA = np.zeros((n1 + n2, 3))
        vm1, vm2, vo = self.speeds()
        vo1, vo2 = vo[:n1], vo[n1:]
        # row 1: actuator 1
        A[:n1, 0] = w.a[i1, 0]
        A[:n1, 1] = w.a[i1, 1]
        A[:n1, 4] = -w.u[i1, 0]
        A[:n1, 6] = N1 * N1 * w.v[i1, 0]
        A[:n1, 8] = J1 * vo1
        s1 = np.sign(vm1)
        e1, d1 = w.stribeck_share(i1, 0, (N1, 0.0), v_S[0])
        A[:n1, 9] = N1 * s1
        A[:n1, 10] = N1 * s1 * e1
        dA[:n1, 0] = N1 * s1 * d1
        so1 = np.sign(vo1)
        eo1, do1 = w.stribeck_share(i1, 2, self.J, v_S[2])
        A[:n1, 13] = J1 * so1
        A[:n1, 14] = J1 * so1 * eo1
        dA[:n1, 2] = J1 * so1 * do1
        A[:n1, 15] = 1.0
        b[:n1] = J1 * w.E[i1]
        # row 2: actuator 2
        A[n1:, 1] = w.a[i2, 0]
        A[n1:, 2] = w.a[i2, 1]
        A[n1:, 3] = w.s2[i2]
        A[n1:, 5] = -w.u[i2, 1]
        A[n1:, 7] = N2 * N2 * w.v[i2, 1]
        A[n1:, 8] = J2 * vo2
        s2 = np.sign(vm2)
        e2, d2 = w.stribeck_share(i2, 1, (0.0, N2), v_S[1])
        A[n1:, 11] = N2 * s2
        A[n1:, 12] = N2 * s2 * e2
        dA[n1:, 1] = N2 * s2 * d2
        so2 = np.sign(vo2)
        eo2, do2 = w.stribeck_share(i2, 2, self.J, v_S[2])
        A[n1:, 13] = J2 * so2
        A[n1:, 14] = J2 * so2 * eo2
        dA[n1:, 2] = J2 * so2 * do2
        A[n1:, 16] = 1.0
        b[n1:] = J2 * w.E[i2]
        return A, b, dA
