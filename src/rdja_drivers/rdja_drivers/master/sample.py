"""What the master hands on at each SYNC: one :class:`Sample` of every drive and joint encoder."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

__all__ = ["Sample", "Values", "Vec"]

Vec = npt.NDArray[np.float64]
#: A command as the master keeps it: one float per drive (N m or rad, actuator side).
Values = tuple[float, ...]


@dataclass(frozen=True)
class Sample:
    """One SYNC's state of every drive (actuator side) and of the joint encoders."""

    stamp: float                  # s: wall clock (epoch) at the SYNC, or lockstep time
    position: Vec                 # rad, q_A
    velocity: Vec                 # rad/s
    effort: Vec                   # N m, actuator-side torque (motor torque x N)
    joint_position: Vec           # rad, joint encoders (empty without)
    joint_velocity: Vec           # rad/s
    fresh: tuple[bool, ...]       # whether each drive's TPDO1 of this SYNC arrived
