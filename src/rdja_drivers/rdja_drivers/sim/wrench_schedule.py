"""The external wrench the simulated plant is given, at once or from the stamp it carries.

A wrench stamped ahead of the simulation's time (at most ``HORIZON`` s) acts from its stamp, however late the
message was sent and however loaded the host: in lockstep from the first SYNC period starting at or after it
(:meth:`WrenchSchedule.apply_due`), in wall clock from the stamp itself (the simulation integrates the plant up
to it, :meth:`WrenchSchedule.due_by`). Any other wrench (a stamp in the past, none, or of another clock) acts
from its arrival and replaces what was scheduled.
"""

from __future__ import annotations

import bisect

import numpy as np
import numpy.typing as npt

from rdja_drivers.sim.plant import ArmPlant, RdjaPlant

__all__ = ["WrenchSchedule"]

Vec = npt.NDArray[np.float64]


class WrenchSchedule:
    """The wrenches waiting for their stamps, and the plant they act on."""

    #: A wrench stamped at most this far ahead of the simulation's time acts from its stamp, s.
    HORIZON = 1.0
    #: Stamps are ns from a float time: a stamp this close to the simulation's time is that time, s.
    TOLERANCE = 1e-7

    def __init__(self, plant: RdjaPlant | ArmPlant) -> None:
        self.plant = plant
        self.scheduled: list[tuple[float, Vec, Vec]] = []     # (stamp s, force, torque), by stamp

    def __bool__(self) -> bool:
        return bool(self.scheduled)

    def request(self, force: Vec, torque: Vec, stamp: float | None, now: float) -> None:
        """A wrench stamped ``stamp`` (s, None: none) arriving at the simulation's time ``now``."""
        if stamp is not None and now + self.TOLERANCE < stamp <= now + self.HORIZON:
            bisect.insort(self.scheduled, (stamp, force, torque), key=lambda item: item[0])
        else:
            self.scheduled.clear()     # a wrench that acts on arrival replaces any schedule
            self.plant.set_external(force, torque)

    def apply_due(self, now: float) -> None:
        """Before a SYNC period starting at ``now`` s: the newest scheduled wrench due by then acts from here on."""
        due = now + self.TOLERANCE
        latest = None
        scheduled = self.scheduled
        while scheduled and scheduled[0][0] <= due:
            latest = scheduled.pop(0)
        if latest is not None:
            self.plant.set_external(latest[1], latest[2])

    def due_by(self, t_wall: float) -> list[tuple[float, Vec, Vec]]:
        """Wall clock: the scheduled wrenches (stamp s, force, torque) due by ``t_wall`` s, in stamp order,
        taken off the schedule (the caller sets each at its stamp)."""
        scheduled = self.scheduled
        due = []
        while scheduled and scheduled[0][0] <= t_wall:
            due.append(scheduled.pop(0))
        return due
