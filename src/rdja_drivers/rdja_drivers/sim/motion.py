"""The shaft torque of an emulated CiA 402 drive (a part of :class:`~rdja_drivers.sim.drive.SimDrive`).

Cyclic synchronous torque (mode 10): the target torque 0x6071 in thousandths of the rated torque 0x6076;
cyclic synchronous position (mode 8): a PID position loop with velocity feed-forward. In quick stop
active (option 5-8) the drive holds the position where the quick stop began with its own position loop
(the hold gains). Beyond a software position limit (0x607D) the loop holds the motor at it and no torque
drives it further out. Then 0x6072 caps the torque and, while motoring only, the power limit (the
project's braking rule, eq. 46-47: :func:`rdja_description.rdja.limits.torque_power_clip`); no torque
drives the motor beyond 0x6080.

:meth:`DriveTorque.held_torque` tells the plant when that torque does not depend on the state, so a whole
SYNC period can be stepped at once. Angles in rad at the shaft, torques in N m, times in s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

from rdja_description.rdja.limits import torque_power_clip
from rdja_drivers.cia402 import DriveState
from rdja_drivers.hardware import MODES, DriveSpec

__all__ = ["DriveTorque", "Gains", "HoldGains"]

_TWO_PI = 2.0 * math.pi
_CST = MODES["cst"]
_CSP = MODES["csp"]
_ENABLED = DriveState.OPERATION_ENABLED
_QUICK_STOP = DriveState.QUICK_STOP_ACTIVE


class Gains(Protocol):
    """Gains of a drive's position loop at the motor shaft: N m/rad, N m/(rad s), N m s/rad."""

    @property
    def kp(self) -> float: ...
    @property
    def ki(self) -> float: ...
    @property
    def kd(self) -> float: ...


@dataclass(frozen=True)
class HoldGains:
    """A position loop's gains (the quick-stop hold of a torque-mode drive)."""

    kp: float
    ki: float
    kd: float


class DriveTorque:
    """The shaft torque of a drive (its state, set-points and limits are the drive's)."""

    spec: DriveSpec
    servo: Gains | None
    hold_gains: Gains | None
    state: DriveState
    mode: int
    quick_stop_option: int
    max_torque: int
    max_motor_speed: int
    position_limit_min: int
    position_limit_max: int
    target_torque: int
    torque: float
    _ref: float
    _ref_velocity: float
    _ref_prev: float | None
    _hold: float
    _integral: float

    #: Share of the power and speed limits below which :meth:`held_torque` counts them out, and the least
    #: distance (rad at the shaft) from a software position limit.
    HELD_MARGIN = 0.5
    HELD_LIMIT_DISTANCE = 0.01

    def _torque_constants(self, spec: DriveSpec) -> None:
        """The figures of ``spec`` the per-substep paths read (the spec is frozen)."""
        self._zero_offset = spec.zero_offset
        self._cpr = spec.counts_per_rev
        self._rated = spec.rated_torque
        self._held_counts = self.HELD_LIMIT_DISTANCE / _TWO_PI * spec.counts_per_rev   # (see held_torque)

    def _counts(self, theta: float) -> int:
        """Motor encoder counts of a shaft angle, as the int32 object 0x6064 rolls over."""
        c = self._zero_offset + math.floor(theta / _TWO_PI * self._cpr)
        return ((c + 0x80000000) & 0xFFFFFFFF) - 0x80000000       # wrap_int32

    def motor_torque(self, theta: float, omega: float, h: float) -> float:
        """Shaft torque for the next ``h`` s, N m, given the shaft angle and speed now."""
        s = self.spec
        state = self.state
        if state is _ENABLED:
            mode = self.mode
            if mode == _CST:
                tau = self.target_torque * 1e-3 * s.rated_torque
            elif mode == _CSP:
                if self._ref_prev is None:          # no set-point latched since enabling: hold here
                    self._ref = self._ref_prev = theta
                    self._ref_velocity = 0.0
                g = self.servo                      # self._servo(self._ref, self._ref_velocity, ...), written
                if g is None:                       # out (three drives, five substeps a SYNC)
                    tau = 0.0
                else:
                    e = self._ref - theta
                    tau = g.kp * e + g.ki * self._integral + g.kd * (self._ref_velocity - omega)
                    if abs(tau) < self.max_torque * 1e-3 * s.rated_torque or tau * e < 0.0:
                        self._integral += e * h     # integrate only while not saturated (anti-windup)
            else:
                tau = 0.0
        elif state is _QUICK_STOP and 5 <= self.quick_stop_option <= 8:
            tau = self._servo(self._hold, 0.0, theta, omega, h, self.hold_gains)
        else:
            tau = 0.0
        if self.position_limit_min != self.position_limit_max and state is _ENABLED:
            counts = self._counts(theta)
            if counts >= self.position_limit_max:       # software position limit: held at it, never pushed out
                tau = min(tau, self._servo(self._shaft(self.position_limit_max), 0.0, theta, omega, h,
                                           self.hold_gains))
            elif counts <= self.position_limit_min:
                tau = max(tau, self._servo(self._shaft(self.position_limit_min), 0.0, theta, omega, h,
                                           self.hold_gains))
        # 0x6072 and, while motoring only, the power limit (the project's braking rule, eq. 46-47)
        tau = torque_power_clip(tau, omega, self.max_torque * 1e-3 * s.rated_torque, s.power_max)
        speed_cap = self.max_motor_speed * _TWO_PI / 60.0
        if abs(omega) >= speed_cap and tau * omega > 0.0:
            tau = 0.0
        self.torque = tau
        return tau

    def held_torque(self, theta: float, omega: float) -> float | None:
        """The shaft torque (N m) :meth:`motor_torque` gives at this state and at any state near it, if it
        does not depend on the state there: torque mode (CST) in operation enabled, the shaft at least
        ``HELD_LIMIT_DISTANCE`` inside its software position limits, power and speed below
        ``HELD_MARGIN`` of their limits. None otherwise (a servo, a stop, a limit near). (This runs four
        times a SYNC: :meth:`_counts` and the spec's figures are written out.)"""
        if self.state is not _ENABLED or self.mode != _CST:
            return None
        lo, hi = self.position_limit_min, self.position_limit_max
        if lo != hi:
            margin = self._held_counts              # HELD_LIMIT_DISTANCE in counts
            c = self._zero_offset + math.floor(theta / _TWO_PI * self._cpr)
            counts = ((c + 0x80000000) & 0xFFFFFFFF) - 0x80000000
            if not lo + margin < counts < hi - margin:
                return None
        rated = self._rated
        cap = self.max_torque * 1e-3 * rated
        tau = self.target_torque * 1e-3 * rated
        tau = -cap if -cap > tau else tau           # min(max(tau, -cap), cap), as the builtins pick
        tau = cap if cap < tau else tau
        margin = self.HELD_MARGIN
        if (abs(tau * omega) >= margin * self.spec.power_max
                or abs(omega) >= margin * self.max_motor_speed * _TWO_PI / 60.0):
            return None
        return tau

    def _shaft(self, counts: int) -> float:
        """Shaft angle of a position in counts, rad."""
        return (counts - self.spec.zero_offset) * _TWO_PI / self.spec.counts_per_rev

    def _clamped(self, target: int) -> int:
        """A target position inside the software position limits (0x607D), counts."""
        lo, hi = self.position_limit_min, self.position_limit_max
        return target if lo == hi else min(max(target, lo), hi)

    def _servo(self, ref: float, ref_velocity: float, theta: float, omega: float, h: float,
               gains: Gains | None = None) -> float:
        g = gains if gains is not None else self.servo
        if g is None:
            return 0.0
        e = ref - theta
        tau = g.kp * e + g.ki * self._integral + g.kd * (ref_velocity - omega)
        cap = self.max_torque * 1e-3 * self.spec.rated_torque
        if abs(tau) < cap or tau * e < 0.0:        # integrate only while not saturated (anti-windup)
            self._integral += e * h
        return tau
