"""The simulated hardware's clock: what time the plant is at, and how far it is behind the frames.

Wall clock: the plant's time is ``t0 + plant.t`` (epoch seconds); a frame sent at ``t`` brings the plant up
to ``t`` in whole substeps, the remainder (``carry``) waiting for the next. A gap longer than
:data:`MAX_CATCH_UP` is skipped (``t0`` moves on, the plant stands still) and counted, as is the time the
simulation skips to catch up with frames taken up late (``skip_to``) and the stalls of its own thread.
Lockstep: the time is (SYNCs) x period from the start, and nothing else moves it.
"""

from __future__ import annotations

import math

from rdja_drivers.sim.plant import ArmPlant, RdjaPlant

__all__ = ["MAX_CATCH_UP", "SimClock"]

#: Longest stretch integrated in one go after a stall, s; a longer gap is skipped (and counted).
MAX_CATCH_UP = 0.25


class SimClock:
    """Time keeping of one simulated hardware (see the module); its counters are the diagnostics'."""

    def __init__(self, plant: RdjaPlant | ArmPlant, sync_period: float, lockstep: bool) -> None:
        self.plant = plant
        self.sync_period = sync_period
        self.lockstep = lockstep
        self.t0 = 0.0               # wall clock: the epoch time of the plant's t = 0, s
        self.carry = 0.0            # s not integrated yet (less than a substep)
        self.syncs = 0
        self.skipped = 0.0          # s of plant time skipped after stalls longer than MAX_CATCH_UP
        self.stalls = 0             # stalls of the simulation thread longer than STALL
        self.late_frames = 0        # frames taken up more than MAX_LAG after they were sent
        self.unanswered = 0         # SYNCs among them, not answered

    def now(self) -> float:
        """The plant's time as a stamp, s (wall clock: epoch seconds; lockstep: from the start)."""
        if self.lockstep:
            return self.syncs * self.sync_period
        return self.t0 + self.plant.t

    def behind(self, t_wall: float) -> float:
        """Wall clock: how long the plant must be integrated to be at ``t_wall`` (epoch s); a gap beyond
        MAX_CATCH_UP is skipped and counted, the rest returned (0: it is there already)."""
        dt = t_wall - (self.t0 + self.plant.t + self.carry)
        if dt <= 0.0:
            return 0.0
        if dt > MAX_CATCH_UP:
            skip = dt - MAX_CATCH_UP
            self.t0 += skip
            self.skipped += skip
            dt = MAX_CATCH_UP
        return dt

    def skip_to(self, t_wall: float) -> float:
        """The clock to ``t_wall`` with the plant standing still (counted as skipped); the gap, s (0: none)."""
        gap = t_wall - (self.t0 + self.plant.t + self.carry)
        if gap <= 0.0:
            return 0.0
        self.t0 += gap
        self.skipped += gap
        return gap

    def substeps(self, dt: float, h: float) -> int:
        """How many steps of ``h`` s bring the plant ``dt`` s on, with what was left over before (the new
        remainder is kept for the next)."""
        total = dt + self.carry
        n = math.floor(total / h + 1e-6)
        self.carry = max(0.0, total - n * h)
        return n
