"""Equation of motion of the RDJ-DA with springs (eq. 40-41), in q_A space.

    M_A q_A'' = tau_Am + tau_Ak + Jᵀ tau_E,    tau_Ak = [0, -K_r q_A2e]

``q_A2e`` is the spring deflection (q_A2 from the spring zero). The same dynamics as a linear
state-space model, for prediction and analysis: x = [q_A1, q_A2e, q_A1', q_A2'], u = [tau_Am1, tau_Am2, tau_E];
with a viscous friction matrix D_v in q_A space (a simulated plant's, :mod:`rdja_description.rdja.plant_file`)
M_A q_A'' = ... - D_v q_A', still linear.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
from scipy.linalg import expm

from rdja_description.rdja.model import RdjaModel

__all__ = ["actuator_acceleration", "discretize", "state_space"]

Vec = npt.NDArray[np.float64]


def actuator_acceleration(model: RdjaModel, q_A2e: float, tau_Am: Vec, tau_E: float) -> Vec:
    """q_A'' = M_A⁻¹ (tau_Am + tau_Ak + Jᵀ tau_E), rad/s^2 (eq. 40-41)."""
    tau = np.asarray(tau_Am, dtype=float) + model.J * tau_E
    tau[1] -= model.K_r * q_A2e
    return np.asarray(np.linalg.solve(model.M_A, tau))


def state_space(model: RdjaModel, damping: Vec | None = None) -> tuple[Vec, Vec]:
    """Continuous-time (A, B) of eq. 40-41 with x = [q_A, q_A'], u = [tau_Am1, tau_Am2, tau_E]; ``damping``:
    a viscous friction matrix D_v (2 x 2, N m s/rad, q_A space) acting as -D_v q_A' (None: none)."""
    M_inv = np.linalg.inv(model.M_A)
    A = np.zeros((4, 4))
    A[0:2, 2:4] = np.eye(2)
    A[2:4, 1] = M_inv[:, 1] * (-model.K_r)
    if damping is not None:
        D = np.asarray(damping, dtype=float)
        if D.shape != (2, 2) or not np.all(np.isfinite(D)):
            raise ValueError(f"damping must be a finite 2 x 2 matrix, got {D.tolist()}")
        A[2:4, 2:4] = -M_inv @ D
    B = np.zeros((4, 3))
    B[2:4, 0:2] = M_inv
    B[2:4, 2] = M_inv @ model.J
    return A, B


def discretize(A: Vec, B: Vec, h: float) -> tuple[Vec, Vec]:
    """Zero-order-hold discretization over h seconds: x[k+1] = Phi x[k] + Gamma u[k]."""
    if not (np.isfinite(h) and h > 0.0):
        raise ValueError(f"step h must be finite and > 0, got {h}")
    n, m = B.shape
    big = np.zeros((n + m, n + m))
    big[:n, :n] = A * h
    big[:n, n:] = B * h
    E = expm(big)
    return E[:n, :n], E[:n, n:]
