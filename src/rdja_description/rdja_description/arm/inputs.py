"""Checks of the values handed to the arm models: shapes, finiteness and the structure's name.

Every public function of :mod:`rdja_control.arm` passes its inputs through these, so bad input fails
with a ``ValueError`` that names the argument before anything is computed. The per-sample models work on
Python floats (:func:`floats`): on two or three values scalar arithmetic is several times cheaper than numpy.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from rdja_description.fast import all_finite
from rdja_description.params import ArmParams, Structure

__all__ = ["STRUCTURES", "Structure", "co_contraction", "finite", "floats", "structure", "structure_of", "vector"]

Vec = npt.NDArray[np.float64]

STRUCTURES: tuple[Structure, ...] = ("1m2b", "4m")


def _checked(value: npt.ArrayLike, n: int, name: str) -> tuple[Vec, list[float]]:
    """``value`` as a float array of shape (n,) and as its n Python floats, finite, or a ValueError."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: expected {n} numbers, got {value!r}") from None
    if arr.shape != (n,):
        raise ValueError(f"{name}: expected {n} values, got shape {arr.shape}")
    values: list[float] = arr.tolist()
    if not all_finite(values):
        raise ValueError(f"{name}: must be finite, got {values}")
    return arr, values


def vector(value: npt.ArrayLike, n: int, name: str) -> Vec:
    """``value`` as a float array of shape (n,), finite, or a ValueError naming ``name``."""
    return _checked(value, n, name)[0]


def floats(value: npt.ArrayLike, n: int, name: str) -> list[float]:
    """The n values of ``value`` as Python floats, checked as :func:`vector` checks them."""
    return _checked(value, n, name)[1]


def finite(value: float, name: str) -> float:
    """``value`` as a finite float, or a ValueError naming ``name``."""
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: expected a number, got {value!r}") from None
    if not math.isfinite(x):
        raise ValueError(f"{name}: must be finite, got {x}")
    return x


def structure(name: str) -> Structure:
    """The actuation structure ``"1m2b"`` (SEA + bi-articular pair) or ``"4m"`` (two mono-articular pairs)."""
    if name == "1m2b":
        return "1m2b"
    if name == "4m":
        return "4m"
    raise ValueError(f"structure: must be one of {', '.join(STRUCTURES)}, got {name!r}")


def structure_of(p: ArmParams, name: str) -> Structure:
    """:func:`structure` ``name``, which the parameter set ``p`` must describe: a 1m2b set describes both
    structures of the paper (Table I), a 4m set only the 4m arm (no SEA, no free pulley r12)."""
    s = structure(name)
    if s == "1m2b" and p.structure == "4m":
        raise ValueError(f"structure: parameter set {p.name} describes a 4m arm (no SEA, no free pulley r12); "
                         "the 1m2b needs a 1m2b set")
    return s


def co_contraction(p: ArmParams, f_cc: float | None) -> float:
    """A co-contraction force f_cc (N) inside [f_cc_min, f_cc_max] that the motors can hold; None: f_cc_min.

    Raises ValueError naming the range, or the motor limit when r_m f_cc > tau_motor_max.
    """
    if f_cc is None:
        return p.f_cc_min
    f = finite(f_cc, "f_cc")
    if not p.f_cc_min <= f <= p.f_cc_max:
        raise ValueError(f"f_cc: co-contraction {f:g} N is outside [{p.f_cc_min:g}, {p.f_cc_max:g}] N")
    if p.r_m * f > p.tau_motor_max:
        raise ValueError(f"f_cc: co-contraction {f:g} N needs a motor torque r_m f_cc = {p.r_m * f:g} N m above "
                         f"the motor limit {p.tau_motor_max:g} N m")
    return f
