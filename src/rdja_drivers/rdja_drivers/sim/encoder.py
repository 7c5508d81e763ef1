"""The motor encoder of an emulated drive: the shaft sample at the last SYNC and its counts (0x6064).

Counts = offset + floor(theta / 2 pi * counts_per_rev), rolled over as the int32 object 0x6064. An
absolute encoder's offset is the hardware file's ``zero_offset`` (the counts at the actuator's zero)
from power-up on; an incremental one powers up off by a random amount (its zero unknown until homing
sets it: CiA 402 homing mode). The index mark, once per revolution at ``index_pulse`` rad, is what the
index-pulse homing methods find. Angles in rad at the motor shaft.
"""

from __future__ import annotations

import math
import random

from rdja_drivers.hardware import DriveSpec
from rdja_drivers.sim.profile import DriveProfile

__all__ = ["MotorEncoder"]

_TWO_PI = 2.0 * math.pi


class MotorEncoder:
    """A drive's motor shaft encoder (see the module)."""

    def __init__(self, spec: DriveSpec, profile: DriveProfile) -> None:
        self.cpr = spec.counts_per_rev
        self.absolute = profile.encoder == "absolute"
        self.index_angle = profile.index_pulse
        self._zero = spec.zero_offset
        self._spread = profile.encoder_offset
        self._random = random.Random(profile.encoder_seed)
        self.offset = 0
        self.theta = 0.0               # the shaft sample at the last SYNC, rad
        self.omega = 0.0               # rad/s
        self.power_up()

    def power_up(self) -> None:
        """The counts' offset at power-up (or an application reset): the zero offset, or off by a random amount."""
        self.offset = self._zero if self.absolute else self._zero + self._random.randint(-self._spread, self._spread)

    def counts(self, theta: float) -> int:
        """0x6064 of a shaft angle (floor: an encoder counts whole steps), rolled over as an int32."""
        c = self.offset + math.floor(theta / _TWO_PI * self.cpr)
        return ((c + 0x80000000) & 0xFFFFFFFF) - 0x80000000       # wrap_int32

    def shaft(self, counts: int) -> float:
        """The shaft angle of a position in counts, rad."""
        return (counts - self.offset) * _TWO_PI / self.cpr

    def velocity_counts(self) -> int:
        """0x606C of the last sample, counts/s."""
        return round(self.omega / _TWO_PI * self.cpr)

    def home(self, theta: float, counts: int) -> None:
        """From now on the shaft angle ``theta`` reads ``counts`` (homing: the home position is the home offset)."""
        self.offset = counts - math.floor(theta / _TWO_PI * self.cpr)

    def index_between(self, before: float, after: float) -> float | None:
        """The shaft angle of the index mark passed moving from ``before`` to ``after`` (rad), if one was."""
        k0 = math.floor((before - self.index_angle) / _TWO_PI)
        k1 = math.floor((after - self.index_angle) / _TWO_PI)
        if k0 == k1:
            return None
        k = max(k0, k1)                    # the mark crossed: the upper end of the lower revolution
        return self.index_angle + k * _TWO_PI
