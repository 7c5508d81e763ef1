"""The master's timeouts and heartbeats: how long each step waits, how often it tries, how it watches the drives.

Parameters of ``can_motor_driver`` (:mod:`rdja_drivers.node.parameters`); every failed step names the
drive, the object and the time it waited (:mod:`rdja_drivers.master.sdo_client`, :mod:`.steps`,
:mod:`.homing`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = ["MasterTiming"]


@dataclass(frozen=True)
class MasterTiming:
    """Timeouts (s), tries and the heartbeats of the master."""

    sdo_timeout: float = 1.0        # s per SDO request
    sdo_retries: int = 3            # tries per SDO request
    state_timeout: float = 5.0      # s for every drive to reach a state (enable, halt, disable) or a mode (0x6061)
    bringup_retries: int = 0        # bring-ups tried again after a failed one at configure
    heartbeat_period: float = 0.1   # s, the drives' heartbeat producer time (0x1017) and the master's own (0: off)
    heartbeat_factor: float = 5.0   # a heartbeat this many periods overdue is lost (the master's and the drives')

    @property
    def heartbeat_timeout(self) -> float:
        """s without a heartbeat before a drive (or, for the drives, the master) counts as lost."""
        return self.heartbeat_factor * self.heartbeat_period

    def check(self) -> None:
        """ValueError naming the first figure out of its range."""
        for name, value, low, high in (("sdo_timeout", self.sdo_timeout, 0.001, 60.0),
                                       ("state_timeout", self.state_timeout, 0.01, 600.0),
                                       ("heartbeat_factor", self.heartbeat_factor, 1.5, 100.0)):
            if not (math.isfinite(value) and low <= value <= high):
                raise ValueError(f"{name} must be in [{low:g}, {high:g}], got {value}")
        if not 1 <= self.sdo_retries <= 100:
            raise ValueError(f"sdo_retries must be in [1, 100], got {self.sdo_retries}")
        if not 0 <= self.bringup_retries <= 100:
            raise ValueError(f"bringup_retries must be in [0, 100], got {self.bringup_retries}")
        p = self.heartbeat_period
        if not (math.isfinite(p) and (p == 0.0 or 0.001 <= p <= 65.535)):
            raise ValueError(f"heartbeat_period must be 0 (off) or in [0.001, 65.535] s (0x1017, ms), got {p}")
        if p and self.heartbeat_timeout > 65.535:
            raise ValueError(f"heartbeat_period x heartbeat_factor = {self.heartbeat_timeout:g} s does not fit the "
                             "drives' consumer heartbeat time (0x1016, at most 65.535 s)")
