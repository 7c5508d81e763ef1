"""End-effector (Cartesian) stiffness and its isotropy ([1m2b] eq. 28, 30).

K = J⁻ᵀ Kj J⁻¹ maps a small end-effector displacement (m) to the restoring force (N). It holds at
zero end-effector force, as the paper evaluates it: with a force F at the tip the full Cartesian
stiffness has the geometric term −J⁻ᵀ (∂Jᵀ/∂theta · F) J⁻¹ too, which vanishes for F = 0 and is left out.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

__all__ = ["cartesian_stiffness", "condition_number"]

Vec = npt.NDArray[np.float64]


def _matrix(value: npt.ArrayLike, name: str) -> Vec:
    arr = np.asarray(value, dtype=float)
    if arr.shape != (2, 2):
        raise ValueError(f"{name}: expected a 2x2 matrix, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}: must be finite, got {arr.tolist()}")
    return arr


def cartesian_stiffness(Kj: npt.ArrayLike, J: npt.ArrayLike) -> Vec:
    """Cartesian stiffness K = J⁻ᵀ Kj J⁻¹, N/m, from joint stiffness Kj (N m/rad) and Jacobian J (eq. 28)."""
    Kj_ = _matrix(Kj, "Kj")
    J_ = _matrix(J, "J")
    if abs(float(np.linalg.det(J_))) < 1e-12 * max(float(np.abs(J_).max()), 1e-300) ** 2:
        raise ValueError("J is singular: the Cartesian stiffness is undefined at a singular configuration")
    J_inv = np.linalg.inv(J_)
    K = J_inv.T @ Kj_ @ J_inv
    return np.asarray(0.5 * (K + K.T))


def condition_number(K: npt.ArrayLike) -> float:
    """cn = max λ(K) / min λ(K) of a symmetric positive-definite stiffness (eq. 30); 1 is isotropic."""
    K_ = _matrix(K, "K")
    if not np.allclose(K_, K_.T, rtol=1e-9, atol=1e-12 * float(np.abs(K_).max())):
        raise ValueError(f"K must be symmetric, got {K_.tolist()}")
    lam = np.linalg.eigvalsh(0.5 * (K_ + K_.T))
    if lam[0] <= 0.0:
        raise ValueError(f"K must be positive definite for a condition number, eigenvalues {lam.tolist()}")
    return float(lam[-1] / lam[0])
