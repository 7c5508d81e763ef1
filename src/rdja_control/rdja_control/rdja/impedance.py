"""Impedance control of the RDJ-DA (eq. 20-30) and its form with springs in actuator 2 (eq. 42).

Targets in the [q1, q] space (eq. 23-24) with q2d = 0, q1d = q_d (eq. 25-27), tau_E1 = tau_E (eq. 19):

    tau_Am = M_A J~⁻¹ M~d⁻¹ ( [tau_E, tau_E] - D~d [q1' - qd', q' - qd'] - K~d [q1 - q_d, q - q_d] )
             - tau_Ak - Jᵀ tau_E                                                            (eq. 42)

without the ``- tau_Ak`` term it is eq. 28. Closed loop this gives M1d q1'' + D1d q1' + K1d q1e = tau_E and
M_d q'' + D_d q' + Kd qe = tau_E: the output admittance Y = 1/(M_d s² + D_d s + Kd) is the series sum of
actuator 1's Y1 = 1/(M1d s² + D1d s + K1d) and actuator 2's Y2 = Y - Y1 (eq. 51), which at low frequency is
the spring compliance 1/K2 when K1d follows eq. 50.

The motor side (eq. 34-35): tau_m = tau_Am / N, with the limits |tau_m| <= tau_m_max (eq. 46) and, while
motoring, tau_m q_m' <= P_max (eq. 47) enforced by :func:`saturate_motor_torque` through the one rule of
:mod:`rdja_description.rdja.limits`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np
import numpy.typing as npt

from rdja_description.fast import all_finite
from rdja_description.rdja.limits import torque_power_clip
from rdja_description.rdja.model import RdjaModel

__all__ = [
    "ImpedanceGains",
    "ImpedanceLaw",
    "actuator_torque",
    "design_K2",
    "motor_torque",
    "saturate_motor_torque",
]

Vec = npt.NDArray[np.float64]


def design_K2(model: RdjaModel) -> float:
    """Actuator-2 stiffness seen at the output, N m/rad: the springs' K2 = K_r / J2², or without springs the
    design value K2 = K1d_max = 2 Kd_max (eq. 48-49) that eq. 50 then uses to choose K1d."""
    if math.isfinite(model.K2) and model.K2 > 0.0:
        return float(model.K2)
    return 2.0 * model.params.Kd_max


def _finite_positive(name: str, value: float) -> float:
    x = float(value)
    if not math.isfinite(x):
        raise ValueError(f"{name} must be finite, got {value}")
    if x <= 0.0:
        raise ValueError(f"{name} must be > 0, got {x:g}")
    return x


@dataclass(frozen=True)
class ImpedanceGains:
    """Desired impedances of the output joint and of actuator 1 (eq. 23-24, 29-30, 50).

    Kd, K1d in N m/rad; M_d, M1d in kg m^2; D_d, D1d in N m s/rad; zeta, zeta1 dimensionless.
    """

    Kd: float     # desired output stiffness
    zeta: float   # desired output damping ratio
    zeta1: float  # actuator-1 damping ratio
    K1d: float    # actuator-1 stiffness: 1/K1d = 1/Kd - 1/K2 (eq. 50)
    M_d: float    # desired output inertia, default M (eq. 15, 30)
    M1d: float    # desired actuator-1 inertia, default M~1 (eq. 29-30)
    D_d: float    # 2 zeta sqrt(Kd M_d)
    D1d: float    # 2 zeta1 sqrt(K1d M1d)

    def __post_init__(self) -> None:
        for f in fields(self):
            _finite_positive(f.name, getattr(self, f.name))

    @classmethod
    def from_targets(cls, model: RdjaModel, Kd: float, zeta: float, zeta1: float,
                     M_d: float | None = None, M1d: float | None = None,
                     K1d: float | None = None) -> ImpedanceGains:
        """Gains for the output stiffness Kd and damping ratios zeta, zeta1.

        K1d follows eq. 50 from Kd and K2 (:func:`design_K2`). Without springs K1d is a free choice and may be
        given; with springs it may not (the springs fix it). M_d defaults to M (eq. 15), M1d to M~1 (eq. 29-30).
        Raises ValueError with a one-line reason on non-finite values, Kd <= 0 or Kd >= K2, zeta or
        zeta1 <= 0 and inertias <= 0.
        """
        Kd = _finite_positive("Kd", Kd)
        zeta = _finite_positive("zeta", zeta)
        zeta1 = _finite_positive("zeta1", zeta1)
        M_d = model.M if M_d is None else _finite_positive("M_d", M_d)
        M1d = model.M1_tilde if M1d is None else _finite_positive("M1d", M1d)
        K2 = design_K2(model)
        if K1d is None:
            if Kd >= K2:
                raise ValueError(f"Kd = {Kd:g} N m/rad must stay below K2 = {K2:g} N m/rad "
                                 "(eq. 50 needs K1d = 1/(1/Kd - 1/K2) > 0)")
            K1d = 1.0 / (1.0 / Kd - 1.0 / K2)
        elif model.K_r > 0.0:
            raise ValueError("K1d is fixed by Kd and the springs' K2 (eq. 50); give it only for a joint "
                             "without springs")
        else:
            K1d = _finite_positive("K1d", K1d)
        return cls(Kd=Kd, zeta=zeta, zeta1=zeta1, K1d=K1d, M_d=M_d, M1d=M1d,
                   D_d=2.0 * zeta * math.sqrt(Kd * M_d), D1d=2.0 * zeta1 * math.sqrt(K1d * M1d))

    @property
    def wn(self) -> float:
        """Natural frequency of the output admittance sqrt(Kd / M_d), rad/s (eq. 1)."""
        return math.sqrt(self.Kd / self.M_d)

    @property
    def wn1(self) -> float:
        """Natural frequency of actuator 1's admittance sqrt(K1d / M1d), rad/s."""
        return math.sqrt(self.K1d / self.M1d)


class ImpedanceLaw:
    """eq. 42 (``springs=True``) or eq. 28 (``springs=False``) with its matrices precomputed per gain set.

    ``springs=False`` is the law of a joint without springs: tau_A2k is then not compensated (a model
    without springs has K_r = 0, where both forms agree).
    """

    def __init__(self, model: RdjaModel, gains: ImpedanceGains, springs: bool = True) -> None:
        self._model = model
        self._springs = bool(springs)
        self._J1 = model.J1
        self._J2 = model.J2
        self.set_gains(gains)

    @property
    def model(self) -> RdjaModel:
        return self._model

    @property
    def springs(self) -> bool:
        return self._springs

    @property
    def gains(self) -> ImpedanceGains:
        return self._gains

    @property
    def gain_matrix(self) -> Vec:
        """M_A J~⁻¹ M~d⁻¹ (2, 2), the map from the [q1, q]-space forces to tau_Am (eq. 28, 42)."""
        return np.array([[self._a11, self._a12], [self._a21, self._a22]])

    def set_gains(self, gains: ImpedanceGains) -> None:
        """Use another gain set; precomputes M_A J~⁻¹ M~d⁻¹ (eq. 28, 42)."""
        if not isinstance(gains, ImpedanceGains):
            raise TypeError(f"gains must be ImpedanceGains, got {type(gains).__name__}")
        K2 = self._model.K2
        if self._springs and self._model.K_r > 0.0 and gains.Kd >= K2:
            raise ValueError(f"Kd = {gains.Kd:g} N m/rad must stay below the springs' K2 = {K2:g} N m/rad")
        A = self._model.M_A @ np.linalg.inv(self._model.J_tilde) @ np.diag([1.0 / gains.M1d, 1.0 / gains.M_d])
        self._a11, self._a12 = float(A[0, 0]), float(A[0, 1])
        self._a21, self._a22 = float(A[1, 0]), float(A[1, 1])
        self._gains = gains
        self._K1d, self._D1d = gains.K1d, gains.D1d
        self._Kd, self._D_d = gains.Kd, gains.D_d

    def torque(self, q1: float, q: float, q1_dot: float, q_dot: float, tau_A2k: float,
               tau_E: float, q_d: float, q_d_dot: float = 0.0) -> Vec:
        """tau_Am (2,), N m on the actuator side (eq. 42; eq. 28 without springs): :meth:`torques` as an array."""
        return np.array(self.torques(q1, q, q1_dot, q_dot, tau_A2k, tau_E, q_d, q_d_dot))

    def torques(self, q1: float, q: float, q1_dot: float, q_dot: float, tau_A2k: float,
                tau_E: float, q_d: float, q_d_dot: float = 0.0) -> tuple[float, float]:
        """(tau_Am1, tau_Am2), N m on the actuator side (eq. 42; eq. 28 without springs).

        q1 = J1 q_A1 and q = J q_A in rad, their rates in rad/s (eq. 17-20); tau_A2k the spring torque about
        pulley A2 (eq. 39) and tau_E the external torque at the output, N m; q_d, q_d_dot the desired output
        angle and rate, with q1d = q_d (eq. 25-27). Raises ValueError on a non-finite input.
        """
        f1 = tau_E - self._D1d * (q1_dot - q_d_dot) - self._K1d * (q1 - q_d)
        f = tau_E - self._D_d * (q_dot - q_d_dot) - self._Kd * (q - q_d)
        t1 = self._a11 * f1 + self._a12 * f - self._J1 * tau_E
        t2 = self._a21 * f1 + self._a22 * f - self._J2 * tau_E
        if self._springs:
            t2 -= tau_A2k
        if not all_finite((t1, t2, tau_A2k)):
            self._reject(q1=q1, q=q, q1_dot=q1_dot, q_dot=q_dot, tau_A2k=tau_A2k, tau_E=tau_E,
                         q_d=q_d, q_d_dot=q_d_dot)
        return t1, t2

    @staticmethod
    def _reject(**inputs: float) -> None:
        bad = [f"{k}={v}" for k, v in inputs.items() if not math.isfinite(v)]
        if bad:
            raise ValueError(f"impedance law input must be finite: {', '.join(bad)}")
        raise ValueError(f"impedance law torque overflowed for inputs {inputs}")


def motor_torque(model: RdjaModel, tau_Am: npt.ArrayLike) -> Vec:
    """Motor torques tau_m = N⁻¹ tau_Am, N m at the motor shafts (eq. 35)."""
    return np.asarray(tau_Am, dtype=float) / model.N


def actuator_torque(model: RdjaModel, tau_m: npt.ArrayLike) -> Vec:
    """Actuator-side torques tau_Am = N tau_m, N m (eq. 35)."""
    return np.asarray(tau_m, dtype=float) * model.N


def saturate_motor_torque(model: RdjaModel, tau_m: npt.ArrayLike,
                          speed_m: npt.ArrayLike | None = None) -> tuple[Vec, bool]:
    """Clip motor torques (2,) to +-tau_m_max (eq. 46); given the motor speeds (rad/s, motor side) also cap the
    power a motor delivers, tau_m speed_m <= P_max (eq. 47). Returns (clipped tau_m, whether any was clipped).

    A braking torque (tau_m speed_m < 0) is limited by the torque limit only (the rule and its reasons:
    :mod:`rdja_description.rdja.limits`). Raises ValueError on a non-finite or wrongly shaped input: nothing
    here lets a NaN reach a drive.
    """
    t = np.asarray(tau_m, dtype=float)
    if t.shape != (2,):
        raise ValueError(f"tau_m must have shape (2,), got {t.shape}")
    t1, t2 = float(t[0]), float(t[1])
    if not (math.isfinite(t1) and math.isfinite(t2)):
        raise ValueError(f"tau_m must be finite, got {[t1, t2]}")
    lim1, lim2 = (float(x) for x in model.tau_m_max)
    if speed_m is not None:
        w = np.asarray(speed_m, dtype=float)
        if w.shape != (2,) or not (math.isfinite(float(w[0])) and math.isfinite(float(w[1]))):
            raise ValueError(f"speed_m must be 2 finite values, got {w.tolist()}")
        w1, w2 = float(w[0]), float(w[1])
        P1, P2 = (float(x) for x in model.power_max)
        c1 = torque_power_clip(t1, w1, lim1, P1)
        c2 = torque_power_clip(t2, w2, lim2, P2)
    else:
        c1 = min(max(t1, -lim1), lim1)
        c2 = min(max(t2, -lim2), lim2)
    return np.array((c1, c2)), (c1 != t1 or c2 != t2)
