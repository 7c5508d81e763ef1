"""What the simulated plants share: the motor-torque type they step under and the drives' directions."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import numpy.typing as npt

__all__ = ["Torques", "Vec", "directions"]

Vec = npt.NDArray[np.float64]
#: Motor-shaft torques a plant steps under, N m: any indexable run of floats (a list, a tuple, a numpy vector).
Torques = Sequence[float] | Vec


def directions(values: Sequence[int], n: int) -> Vec:
    """The drives' directions (+1: motor positive = actuator positive, -1: the other way) as a vector."""
    d = np.asarray(values, dtype=float)
    if d.shape != (n,) or not np.all(np.abs(d) == 1.0):
        raise ValueError(f"directions must be {n} values of +1 or -1, got {list(values)}")
    return d
