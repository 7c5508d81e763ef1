"""What the master hands on at each SYNC: one :class:`~rdja_msgs_py.loop.Sample` of every drive and joint encoder.

The types are the composed loop's (:mod:`rdja_msgs_py.loop`); :func:`make_sample` builds one without the
dataclass ``__init__`` (once a SYNC).
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from rdja_description.fast import frozen_instance
from rdja_msgs_py.loop import FOLLOWING, DriveHold, Floats, Sample

__all__ = ["Floats", "Sample", "Values", "Vec", "make_sample"]

Vec = npt.NDArray[np.float64]
#: A command as the master keeps it: one float per drive (N m or rad, actuator side).
Values = tuple[float, ...]


def make_sample(stamp: float, position: Floats, velocity: Floats, effort: Floats, joint_position: Floats,
                joint_velocity: Floats, fresh: tuple[bool, ...], hold: DriveHold = FOLLOWING) -> Sample:
    """The same (equal, frozen) :class:`Sample` as its constructor gives, made without the generated
    ``__init__``'s ``object.__setattr__`` per field (once a SYNC)."""
    return frozen_instance(Sample, {"stamp": stamp, "position": position, "velocity": velocity, "effort": effort,
                                    "joint_position": joint_position, "joint_velocity": joint_velocity,
                                    "fresh": fresh, "hold": hold})
