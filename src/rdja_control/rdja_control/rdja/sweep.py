"""The external-torque sweep of eq. 43 and the motor and spring requirements it implies (eq. 44-47).

For each frequency w_i the external torque tau_E = a_i sin(w_i t) drives the ideally controlled joint
(eq. 42): q = Y tau_E, q1 = Y1 tau_E, q2 = Y2 tau_E (eq. 51), so q_A1 = q1 / J1 and q_A2 = q2 / J2. From the
steady sinusoids (phasors X with x(t) = Im(X e^(j w t))):

* actuator torques  tau_A = M_A q_A'' - Jᵀ tau_E              (eq. 40)
* spring torque     tau_Ak = [0, -K_r q_A2]                    (eq. 39, 41; spring zero at q_A2 = 0)
* motor part        tau_Am = tau_A - tau_Ak,  tau_m = tau_Am / N (eq. 35)
* motor speed       N q_A'                                      (eq. 34)
* motor power       the peak of the instantaneous tau_Am,i q_Ai' over a period,
                    (|T| |V| + |Re(T conj V)|) / 2 for phasors T, V (the gear is taken as lossless)
* spring stroke     |q_A2|                                      (eq. 44)

and the design is feasible when every amplitude stays within its limit at every frequency:
|q_A2| <= L_s / (2 R_k), N_i |q_Ai'| <= qdot_mimax, |tau_Ami| / N_i <= tau_mimax, |P_Ai| <= P_mimax.
The amplitudes of many designs at once (:func:`sweep_peaks`) serve the design search.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from rdja_control.rdja.admittance import second_order_admittance
from rdja_control.rdja.impedance import ImpedanceGains
from rdja_description.params import SweepSpec
from rdja_description.rdja.model import RdjaModel

__all__ = [
    "PEAK_KEYS",
    "SweepLimits",
    "SweepPeaks",
    "SweepResult",
    "actuator_phasors",
    "run_sweep",
    "sweep_excitation",
    "sweep_peaks",
]

Vec = npt.NDArray[np.float64]
CVec = npt.NDArray[np.complex128]
Num = float | Vec  # a scalar or an array that broadcasts

#: The peak amplitudes of a sweep, in the order (and with the names) of ``rdja-design --json``.
PEAK_KEYS = ("tau_m1", "tau_m2", "speed_m1", "speed_m2", "power_1", "power_2", "q_a2")


def sweep_excitation(spec: SweepSpec) -> tuple[Vec, Vec]:
    """(w, a): w_i = 2^(-(14-i)/4) rad/s for i = i_first..i_last and tau_E amplitudes a_i, N m (eq. 43).

    a_i = amplitude for w_i <= omega_corner, amplitude (w_i / omega_corner)^exponent above it.
    """
    i = np.arange(spec.i_first, spec.i_last + 1, dtype=float)
    w = 2.0 ** (-(14.0 - i) / 4.0)
    a = np.where(w <= spec.omega_corner, spec.amplitude, spec.amplitude * (w / spec.omega_corner) ** spec.exponent)
    return w, a


def actuator_phasors(M11: Num, M12: Num, M22: Num, J1: Num, J2: Num, Y: CVec, Y1: CVec, w: Vec, a: Vec
                     ) -> tuple[CVec, CVec, CVec, CVec]:
    """Phasors (q_A1, q_A2, tau_A1, tau_A2) of the ideally controlled joint under tau_E = a sin(w t).

    Everything broadcasts: designs along one axis, frequencies along another. M11, M12, M22 are the entries
    of M_A (eq. 13), Y and Y1 the output and actuator-1 admittances at j w (eq. 51); tau_A = M_A q_A'' - Jᵀ
    tau_E (eq. 40).
    """
    q1 = Y1 * a
    q_A1 = q1 / J1
    q_A2 = (Y * a - q1) / J2
    w2 = w * w
    tau_A1 = -w2 * (M11 * q_A1 + M12 * q_A2) - J1 * a
    tau_A2 = -w2 * (M12 * q_A1 + M22 * q_A2) - J2 * a
    return q_A1, q_A2, tau_A1, tau_A2


def _peak_power(T: CVec, q: CVec, w: Vec) -> Vec:
    """Peak |tau(t) q'(t)| of the sinusoids with phasors T and q at w: w (|T||q| + |Im(T conj q)|) / 2, W."""
    return np.asarray(w * (np.abs(T) * np.abs(q) + np.abs((T * np.conj(q)).imag)) / 2.0)


def sweep_peaks(M11: Num, M12: Num, M22: Num, J1: Num, J2: Num, K_r: Num, N1: Num, N2: Num,
                Y: CVec, Y1: CVec, w: Vec, a: Vec) -> dict[str, Vec]:
    """Peak amplitudes over the sweep for many designs at once (:data:`PEAK_KEYS`).

    Design parameters are arrays of shape (n, 1), Y and Y1 of shape (n, m), w and a of shape (m,); returns
    arrays of shape (n,): motor torques (N m) and speeds (rad/s) at the motor shafts, peak powers (W) and the
    spring stroke |q_A2| (rad).
    """
    q_A1, q_A2, tau_A1, tau_A2 = actuator_phasors(M11, M12, M22, J1, J2, Y, Y1, w, a)
    tau_Am2 = tau_A2 + K_r * q_A2  # tau_A2 - tau_A2k with tau_A2k = -K_r q_A2
    aq1, aq2 = np.abs(q_A1), np.abs(q_A2)
    n1 = np.asarray(N1, dtype=float).reshape(-1)
    n2 = np.asarray(N2, dtype=float).reshape(-1)
    return {
        "tau_m1": np.abs(tau_A1).max(axis=-1) / n1,
        "tau_m2": np.abs(tau_Am2).max(axis=-1) / n2,
        "speed_m1": (w * aq1).max(axis=-1) * n1,
        "speed_m2": (w * aq2).max(axis=-1) * n2,
        "power_1": _peak_power(tau_A1, q_A1, w).max(axis=-1),
        "power_2": _peak_power(tau_Am2, q_A2, w).max(axis=-1),
        "q_a2": aq2.max(axis=-1),
    }


@dataclass(frozen=True)
class SweepLimits:
    """The limits of eq. 44-47: motor side torque (N m), speed (rad/s), power (W); spring stroke (rad)."""

    tau_m_max: Vec   # (2,)
    speed_m_max: Vec  # (2,)
    power_max: Vec   # (2,)
    stroke: float    # inf without springs

    @classmethod
    def from_model(cls, model: RdjaModel) -> SweepLimits:
        return cls(tau_m_max=model.tau_m_max.copy(), speed_m_max=model.speed_m_max.copy(),
                   power_max=model.power_max.copy(), stroke=float(model.stroke))

    def of(self, key: str) -> float:
        """The limit of one of :data:`PEAK_KEYS`."""
        table = {"tau_m1": self.tau_m_max[0], "tau_m2": self.tau_m_max[1],
                 "speed_m1": self.speed_m_max[0], "speed_m2": self.speed_m_max[1],
                 "power_1": self.power_max[0], "power_2": self.power_max[1], "q_a2": self.stroke}
        return float(table[key])

    def as_dict(self) -> dict[str, float | None]:
        """Limits keyed like the peaks; None for no limit (the stroke without springs)."""
        out: dict[str, float | None] = {}
        for key in PEAK_KEYS:
            value = self.of(key)
            out[key] = value if math.isfinite(value) else None
        return out


@dataclass(frozen=True)
class SweepPeaks:
    """The largest amplitudes over the sweep (motor side): N m, rad/s, W, rad."""

    tau_m1: float
    tau_m2: float
    speed_m1: float
    speed_m2: float
    power_1: float
    power_2: float
    q_a2: float

    def as_dict(self) -> dict[str, float]:
        return {k: float(getattr(self, k)) for k in PEAK_KEYS}

    def utilization(self, limits: SweepLimits) -> dict[str, float]:
        """Each peak as a fraction of its limit (0 where there is no limit)."""
        return {k: float(getattr(self, k)) / limits.of(k) for k in PEAK_KEYS}


@dataclass(frozen=True)
class SweepResult:
    """The requirements of one design over the sweep; per-frequency arrays have m = len(w) columns."""

    w: Vec            # (m,) rad/s
    tau_E: Vec        # (m,) external torque amplitude, N m
    q_A: CVec         # (2, m) phasors, rad
    q_A_dot: CVec     # (2, m) rad/s
    q_A_ddot: CVec    # (2, m) rad/s^2
    tau_A: CVec       # (2, m) M_A q_A'' - Jᵀ tau_E, N m
    tau_Ak: CVec      # (2, m) [0, -K_r q_A2], N m
    tau_Am: CVec      # (2, m) tau_A - tau_Ak, N m
    tau_m: Vec        # (2, m) motor torque amplitudes, N m
    speed_m: Vec      # (2, m) motor speed amplitudes, rad/s
    power: Vec        # (2, m) peak motor powers, W
    q_A2: Vec         # (m,) spring stroke amplitude, rad
    limits: SweepLimits
    peaks: SweepPeaks
    feasible: bool
    violations: tuple[str, ...]  # one line per violated limit


def run_sweep(model: RdjaModel, gains: ImpedanceGains, w: npt.ArrayLike | None = None,
              tau_E: npt.ArrayLike | None = None) -> SweepResult:
    """The requirements of eq. 44-47 for one design under the gains, over the eq. 43 sweep of its parameter set
    (or the frequencies w, rad/s, with amplitudes tau_E, N m). Springs are those of the model (none: K_r = 0).
    """
    if w is None:
        w_arr, a_arr = sweep_excitation(model.params.sweep)
        if tau_E is not None:
            a_arr = np.broadcast_to(np.asarray(tau_E, dtype=float), w_arr.shape).copy()
    else:
        w_arr = np.asarray(w, dtype=float).reshape(-1)
        a_arr = (np.broadcast_to(np.asarray(tau_E, dtype=float), w_arr.shape).copy() if tau_E is not None
                 else np.ones_like(w_arr))
    if not (np.all(np.isfinite(w_arr)) and np.all(w_arr > 0.0) and np.all(np.isfinite(a_arr))):
        raise ValueError("sweep frequencies must be finite and > 0 rad/s, amplitudes finite")
    s = 1j * w_arr
    Y = second_order_admittance(gains.M_d, gains.D_d, gains.Kd, s)
    Y1 = second_order_admittance(gains.M1d, gains.D1d, gains.K1d, s)
    M_A = model.M_A
    q_A1, q_A2, tau_A1, tau_A2 = actuator_phasors(float(M_A[0, 0]), float(M_A[0, 1]), float(M_A[1, 1]),
                                                  model.J1, model.J2, Y, Y1, w_arr, a_arr)
    q_A = np.vstack([q_A1, q_A2])
    tau_A = np.vstack([tau_A1, tau_A2])
    tau_Ak = np.vstack([np.zeros_like(q_A2), -model.K_r * q_A2])
    tau_Am = tau_A - tau_Ak
    q_A_dot = s * q_A
    N = model.N[:, None]
    power = _peak_power(tau_Am, q_A, w_arr)
    tau_m = np.abs(tau_Am) / N
    speed_m = np.abs(q_A_dot) * N
    stroke = np.abs(q_A2)
    peaks = SweepPeaks(tau_m1=float(tau_m[0].max()), tau_m2=float(tau_m[1].max()),
                       speed_m1=float(speed_m[0].max()), speed_m2=float(speed_m[1].max()),
                       power_1=float(power[0].max()), power_2=float(power[1].max()), q_a2=float(stroke.max()))
    limits = SweepLimits.from_model(model)
    per_freq = {"tau_m1": tau_m[0], "tau_m2": tau_m[1], "speed_m1": speed_m[0], "speed_m2": speed_m[1],
                "power_1": power[0], "power_2": power[1], "q_a2": stroke}
    units = {"tau_m1": "N m", "tau_m2": "N m", "speed_m1": "rad/s", "speed_m2": "rad/s",
             "power_1": "W", "power_2": "W", "q_a2": "rad"}
    violations = []
    for key in PEAK_KEYS:
        over = per_freq[key] > limits.of(key)
        if np.any(over):
            violations.append(
                f"{key} {per_freq[key].max():.4g} {units[key]} exceeds its limit {limits.of(key):.4g} {units[key]} "
                f"at w = {w_arr[over].min():.4g}..{w_arr[over].max():.4g} rad/s")
    return SweepResult(w=w_arr, tau_E=a_arr, q_A=q_A, q_A_dot=q_A_dot, q_A_ddot=s * q_A_dot, tau_A=tau_A,
                       tau_Ak=tau_Ak, tau_Am=tau_Am, tau_m=tau_m, speed_m=speed_m, power=power, q_A2=stroke,
                       limits=limits, peaks=peaks, feasible=not violations, violations=tuple(violations))
