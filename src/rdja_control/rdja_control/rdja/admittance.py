"""Admittances and impedances of the controlled RDJ-DA (eq. 1, 51-52).

Under eq. 42 the output and actuator 1 follow the desired second-order admittances

    Y(s) = 1 / (M_d s² + D_d s + Kd),    Y1(s) = 1 / (M1d s² + D1d s + K1d),

and actuator 2, in series with actuator 1 (eq. 18-19), has Y2 = Y - Y1 (eq. 51); at low frequency
Y2 -> 1/Kd - 1/K1d = 1/K2, the springs' compliance (eq. 50). In the q_A2 space (q2 = J2 q_A2,
tau_A2 = J2 tau_2) the desired actuator-2 impedance is Z_A2 = J2² / Y2; the springs provide Z_A2k = K_r
(eq. 39) and the second motor the rest, Z_A2m2 = Z_A2 - Z_A2k (eq. 52). Impedance here is the torque
needed per unit displacement (N m/rad), so |Z_A2m2| small means little motor-2 torque.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from rdja_control.rdja.impedance import ImpedanceGains
from rdja_description.rdja.model import RdjaModel

__all__ = ["Admittances", "admittances", "second_order_admittance"]

Vec = npt.NDArray[np.float64]
CVec = npt.NDArray[np.complex128]


def second_order_admittance(M: npt.ArrayLike, D: npt.ArrayLike, K: npt.ArrayLike, s: npt.ArrayLike) -> CVec:
    """1 / (M s² + D s + K) at the complex frequencies s (rad/s), rad/(N m) (eq. 1); broadcasts."""
    z = np.asarray(s, dtype=complex)
    m, d, k = (np.asarray(x, dtype=float) for x in (M, D, K))
    return np.asarray(1.0 / (m * z * z + d * z + k), dtype=complex)


@dataclass(frozen=True)
class Admittances:
    """Frequency responses at s = j w: admittances in rad/(N m), impedances in N m/rad (q_A2 space)."""

    w: Vec        # rad/s
    Y: CVec       # q / tau_E
    Y1: CVec      # q1 / tau_E1
    Y2: CVec      # q2 / tau_E2 = Y - Y1 (eq. 51)
    Z_A2: CVec    # J2² / Y2, desired impedance of actuator 2
    Z_A2k: CVec   # K_r, the springs (0 without springs)
    Z_A2m2: CVec  # Z_A2 - Z_A2k, required of motor 2 (eq. 52)


def admittances(model: RdjaModel, gains: ImpedanceGains, w: npt.ArrayLike) -> Admittances:
    """Y, Y1, Y2 (eq. 51) and Z_A2, Z_A2k, Z_A2m2 (eq. 52) of a model under the gains, at frequencies w (rad/s)."""
    wv = np.asarray(w, dtype=float).reshape(-1)
    if not np.all(np.isfinite(wv) & (wv >= 0.0)):
        raise ValueError("frequencies w must be finite and >= 0 rad/s")
    s = 1j * wv
    Y = second_order_admittance(gains.M_d, gains.D_d, gains.Kd, s)
    Y1 = second_order_admittance(gains.M1d, gains.D1d, gains.K1d, s)
    Y2 = Y - Y1
    with np.errstate(divide="ignore", invalid="ignore"):
        Z_A2 = model.J2**2 / Y2
    Z_A2k = np.full(wv.shape, complex(model.K_r))
    return Admittances(w=wv, Y=Y, Y1=Y1, Y2=Y2, Z_A2=Z_A2, Z_A2k=Z_A2k, Z_A2m2=Z_A2 - Z_A2k)
