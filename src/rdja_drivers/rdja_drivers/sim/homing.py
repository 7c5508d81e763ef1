"""Homing mode (0x6060 = 6) of an emulated drive (CiA 402 homing mode): the home position sets the encoder's zero.

Objects: 0x6098 homing method, 0x607C home offset (counts: 0x6064 reads it at the home position),
0x6099 sub 1/2 speeds during search for switch / for zero (counts/s), 0x609A homing acceleration
(counts/s^2). In homing mode and operation enabled, a rising edge of controlword bit 4 ("homing operation
start") starts the method; bit 4 cleared, or leaving operation enabled, interrupts it. Methods:

* 35 and 37, homing on the current position: the position where the homing starts is the home position
  (at once, no motion);
* 33 and 34, homing on the index pulse: the drive moves in the negative (33) or positive (34) direction
  at the speed during search for zero, accelerating and stopping at the homing acceleration, until the
  encoder's index mark (:class:`~rdja_drivers.sim.encoder.MotorEncoder`): the mark is the home position;
  the motor then stops and holds. The motion is the plant's: the drive's own position loop follows a
  moving reference, so a blocked motor lags it; more than ``FOLLOWING_WINDOW`` behind is a homing error.

Any other method is refused when written (SDO abort 0x06090030). The statusword bits 13, 12, 10: 0 0 1
not started or interrupted; 0 0 0 in progress; 0 1 0 attained, still stopping; 0 1 1 completed; 1 0 x
homing error (bit 10: the motor at standstill). This module gives the position reference (rad at the
shaft) that the drive's position loop follows in homing mode.
"""

from __future__ import annotations

import math
from enum import Enum

from rdja_drivers.sim.encoder import MotorEncoder

__all__ = ["HOMING_METHODS", "Homing"]

_TWO_PI = 2.0 * math.pi
#: The homing methods the emulated drives implement: index pulse negative / positive, current position.
HOMING_METHODS = (33, 34, 35, 37)
_START = 0x10                                    # controlword bit 4: homing operation start
_TARGET_REACHED = 0x0400                         # statusword bit 10
_ATTAINED = 0x1000                               # bit 12
_ERROR = 0x2000                                  # bit 13


class _Phase(Enum):
    IDLE = "not started or interrupted"
    SEARCH = "searching the index"
    STOPPING = "attained, stopping"
    ATTAINED = "completed"
    ERROR = "homing error"


class Homing:
    """One drive's homing objects, progress and position reference (see the module)."""

    #: Lag of the motor behind the search's reference that is a homing error (a blocked motor), rad.
    FOLLOWING_WINDOW = math.pi
    #: |omega| below which the motor is at standstill (statusword bit 10 with an error), rad/s at the shaft.
    STANDSTILL = 1.0

    def __init__(self, encoder: MotorEncoder) -> None:
        self._encoder = encoder
        self.reset()

    def reset(self) -> None:
        """The objects' defaults (those of the shipped EDS files) and no homing done."""
        self.method = 0                      # 0x6098 (0: none assigned)
        self.home_offset = 0                 # 0x607C, counts
        self.speed_switch = 4096             # 0x6099 sub 1, counts/s
        self.speed_zero = 4096               # 0x6099 sub 2, counts/s
        self.acceleration = 65536            # 0x609A, counts/s^2
        self._phase = _Phase.IDLE
        self._start_bit = False
        self._ref: float | None = None       # the position reference, rad (None: hold where the motor is)
        self._velocity = 0.0                 # of the reference, rad/s
        self._direction = 0.0
        self._theta = 0.0                    # the shaft angle at the last reference, rad

    @property
    def attained(self) -> bool:
        return self._phase in (_Phase.STOPPING, _Phase.ATTAINED)

    @property
    def phase(self) -> str:
        return self._phase.value

    def bits(self) -> int:
        """The homing statusword bits 13, 12, 10 (see the module)."""
        phase = self._phase
        if phase is _Phase.SEARCH:
            return 0
        if phase is _Phase.STOPPING:
            return _ATTAINED
        if phase is _Phase.ATTAINED:
            return _ATTAINED | _TARGET_REACHED
        if phase is _Phase.ERROR:
            return _ERROR | (_TARGET_REACHED if abs(self._encoder.omega) < self.STANDSTILL else 0)
        return _TARGET_REACHED

    def enter(self) -> None:
        """Homing mode entered, or operation enabled in it: the reference starts where the motor is."""
        self._ref = None
        self._velocity = 0.0

    def control(self, cw: int, enabled: bool, theta: float) -> None:
        """Controlword ``cw`` in homing mode (``enabled``: in operation enabled), the shaft at ``theta``."""
        start = bool(cw & _START)
        rising = start and not self._start_bit
        self._start_bit = start
        if not enabled or not start:
            self.interrupt()
            return
        if rising:
            self._begin(theta)

    def interrupt(self) -> None:
        """Homing stopped before it completed (bit 4 cleared, operation enabled left, a fault)."""
        if self._phase in (_Phase.SEARCH, _Phase.STOPPING):
            self._phase = _Phase.IDLE if self._phase is _Phase.SEARCH else _Phase.ATTAINED
            self._ref = None
            self._velocity = 0.0

    def _begin(self, theta: float) -> None:
        method = self.method
        self._ref = theta
        self._theta = theta
        self._velocity = 0.0
        if method in (35, 37):               # the current position is the home position
            self._encoder.home(theta, self.home_offset)
            self._phase = _Phase.ATTAINED
        elif method in (33, 34):
            self._direction = -1.0 if method == 33 else 1.0
            self._phase = _Phase.SEARCH
        else:
            self._phase = _Phase.ERROR

    def reference(self, theta: float, h: float) -> tuple[float, float]:
        """The position reference and its speed for the next ``h`` s (rad, rad/s), the shaft at ``theta``."""
        if self._ref is None:
            self._ref = theta
            self._velocity = 0.0
        phase = self._phase
        if phase is _Phase.SEARCH:
            mark = self._encoder.index_between(self._theta, theta)
            if mark is not None and (mark - self._theta) * self._direction >= 0.0:
                self._encoder.home(mark, self.home_offset)     # the index is the home position
                self._phase = phase = _Phase.STOPPING
            elif abs(self._ref - theta) > self.FOLLOWING_WINDOW:
                self._phase = _Phase.ERROR                     # blocked: the motor does not follow
                self._ref = theta
                self._velocity = 0.0
                self._theta = theta
                return theta, 0.0
        self._theta = theta
        cpr = self._encoder.cpr
        dv = self.acceleration * _TWO_PI / cpr * h
        if phase is _Phase.SEARCH:
            speed = self._direction * self.speed_zero * _TWO_PI / cpr
            v = self._velocity
            self._velocity = min(v + dv, speed) if speed > v else max(v - dv, speed)
        elif phase is _Phase.STOPPING:
            v = self._velocity
            self._velocity = max(v - dv, 0.0) if v > 0.0 else min(v + dv, 0.0)
            if self._velocity == 0.0:
                self._phase = _Phase.ATTAINED
        self._ref += self._velocity * h
        return self._ref, self._velocity
