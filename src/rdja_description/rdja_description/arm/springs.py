"""Spring laws of the arm ([1m2b] eq. 5-8, 16-18), elementwise over numpy arrays.

Elongations dl in m, forces in N, rates df/d(dl) in N/m. The quadratic springs of the antagonistic
pairs follow f = k2 dl² + k1 dl + k0; the model is meant on its rising branch dl >= −k1 / (2 k2), where
the force is at least the least force k0 − k1² / (4 k2) (1.9 N in Table I) and the rate is >= 0.
The mono-articular SEA is linear, f = k3_net dl, with k3_net set by ``ArmParams.sea_arrangement``:
``"pair"`` = two pre-tensioned k3 springs pulling against each other (k3_net = 2 k3), ``"resultant"`` =
one equivalent spring (k3_net = k3). Its force may be positive or negative (the springs stay taut).

:func:`quadratic_law` is the one expression of the quadratic law, on a float as on an array: the public
functions check their input and apply it elementwise, the per-sample model applies it to floats.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from rdja_description.arm.constants import ArmLike
from rdja_description.params import ArmParams

__all__ = [
    "quadratic_elongation",
    "quadratic_force",
    "quadratic_law",
    "quadratic_least_force",
    "quadratic_stiffness",
    "sea_force",
    "sea_stiffness",
]

Vec = npt.NDArray[np.float64]


def _finite(x: npt.ArrayLike, name: str) -> Vec:
    try:
        arr = np.asarray(x, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: expected numbers, got {x!r}") from None
    if not np.isfinite(arr).all():
        raise ValueError(f"{name}: must be finite, got {arr.tolist()}")
    return arr


def quadratic_law[Elongation: (float, Vec)](p: ArmLike, dl: Elongation) -> Elongation:
    """k2 dl² + k1 dl + k0 (N) of a finite elongation ``dl`` (m), a float or elementwise (eq. 5-8, 17-18).

    Unchecked: the law itself, in Horner form, shared by :func:`quadratic_force` and the per-sample model.
    """
    return (p.k2 * dl + p.k1) * dl + p.k0


def quadratic_force(p: ArmParams, dl: npt.ArrayLike) -> Vec:
    """Force of a quadratic spring, N: k2 dl² + k1 dl + k0 (eq. 5-8, 17-18)."""
    return np.asarray(quadratic_law(p, _finite(dl, "elongation")))


def quadratic_stiffness(p: ArmParams, dl: npt.ArrayLike) -> Vec:
    """Rate of a quadratic spring, N/m: df/d(dl) = 2 k2 dl + k1 (the diagonal of Kt, eq. 12, 27)."""
    d = _finite(dl, "elongation")
    return np.asarray(2.0 * p.k2 * d + p.k1)


def quadratic_least_force(p: ArmParams) -> float:
    """Least force of the quadratic spring, N: k0 − k1² / (4 k2), at dl = −k1 / (2 k2)."""
    return p.k0 - p.k1**2 / (4.0 * p.k2)


def quadratic_elongation(p: ArmParams, f: npt.ArrayLike) -> Vec:
    """Elongation (m) at which a quadratic spring holds force ``f`` (N), on the rising branch.

    The inverse of :func:`quadratic_force`: dl = (−k1 + √(k1² − 4 k2 (k0 − f))) / (2 k2). Raises ValueError
    for a force below the spring's least force, which no elongation gives.
    """
    force = _finite(f, "spring force")
    least = quadratic_least_force(p)
    if np.any(force < least):
        raise ValueError(f"spring force {force.tolist()} N is below the quadratic spring's least force "
                         f"{least:.4g} N")
    disc = np.maximum(p.k1**2 - 4.0 * p.k2 * (p.k0 - force), 0.0)
    return np.asarray((-p.k1 + np.sqrt(disc)) / (2.0 * p.k2))


def sea_force(p: ArmParams, dl: npt.ArrayLike) -> Vec:
    """Net force of the mono-articular SEA springs, N: k3_net dl (eq. 16 with the arrangement)."""
    return np.asarray(p.k3_net * _finite(dl, "elongation"))


def sea_stiffness(p: ArmParams) -> float:
    """Net rate of the SEA springs, N/m: k3_net (2 k3 for a pair, k3 for a resultant spring)."""
    return p.k3_net
