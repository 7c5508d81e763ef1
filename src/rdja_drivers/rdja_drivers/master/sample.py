"""What the master hands on at each SYNC: one :class:`Sample` of every drive and joint encoder."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from rdja_description.fast import frozen_instance

__all__ = ["Floats", "Sample", "Values", "Vec", "make_sample"]

Vec = npt.NDArray[np.float64]
#: A command as the master keeps it: one float per drive (N m or rad, actuator side).
Values = tuple[float, ...]


class Floats(tuple[float, ...]):
    """The values of a :class:`Sample`: a tuple of Python floats with numpy's ``tolist`` (a new list), so
    code written for the arrays a sample used to carry keeps working; a tuple costs less to build once a
    SYNC than a small array, and its consumers (the safety checks, the publishers) read floats."""

    __slots__ = ()

    def tolist(self) -> list[float]:
        return list(self)


@dataclass(frozen=True)
class Sample:
    """One SYNC's state of every drive (actuator side) and of the joint encoders."""

    stamp: float                  # s: wall clock (epoch) at the SYNC, or lockstep time
    position: Floats              # rad, q_A
    velocity: Floats              # rad/s
    effort: Floats                # N m, actuator-side torque (motor torque x N)
    joint_position: Floats        # rad, joint encoders (empty without)
    joint_velocity: Floats        # rad/s
    fresh: tuple[bool, ...]       # whether each drive's TPDO1 of this SYNC arrived


def make_sample(stamp: float, position: Floats, velocity: Floats, effort: Floats, joint_position: Floats,
                joint_velocity: Floats, fresh: tuple[bool, ...]) -> Sample:
    """The same (equal, frozen) :class:`Sample` as its constructor gives, made without the generated
    ``__init__``'s ``object.__setattr__`` per field (once a SYNC)."""
    return frozen_instance(Sample, {"stamp": stamp, "position": position, "velocity": velocity, "effort": effort,
                                    "joint_position": joint_position, "joint_velocity": joint_velocity,
                                    "fresh": fresh})
