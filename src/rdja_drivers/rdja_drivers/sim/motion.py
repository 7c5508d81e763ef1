"""The motion of an emulated CiA 402 drive: its set-points, limits and the shaft torque they give.

Cyclic synchronous torque (mode 10): the target torque 0x6071 in thousandths of the rated torque 0x6076;
cyclic synchronous position (mode 8): a PID position loop with velocity feed-forward on 0x607A (the
servo gains; a torque-mode drive's own position loop, the hold gains, when it has no others); homing
(mode 6): the same loop on :class:`~rdja_drivers.sim.homing.Homing`'s reference. In quick stop active
(option 5-8) the drive either holds the position where the quick stop began with its own position loop
(profile ``hold``, the project's drive), or brakes the motor to standstill and then applies zero torque
(``zero_torque``: option code 6 says only "slow down on the quick stop ramp and stay in quick stop
active"; the ramp is the drive's speed loop, -kd omega, down to ``STANDSTILL``). In Fault reaction active
a powered motor is braked likewise. Beyond a software position limit (0x607D) the loop holds the motor
at it and no torque drives it further out. Then 0x6072 caps the torque and, while motoring only, the
power limit (the project's braking rule, eq. 46-47: :func:`rdja_description.rdja.limits.torque_power_clip`);
no torque drives the motor beyond 0x6080.

The mode in effect (0x6061) follows a write of 0x6060 unless the profile refuses that mode (then it
stays the old one: a drive that acknowledges the write but does not switch).

:meth:`DriveMotion.held_torque` tells the plant when that torque does not depend on the state, so a whole
SYNC period can be stepped at once. Angles in rad at the shaft, torques in N m, times in s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

from rdja_description.rdja.limits import torque_power_clip
from rdja_drivers.cia402 import DriveState
from rdja_drivers.hardware import DriveSpec
from rdja_drivers.sim.encoder import MotorEncoder
from rdja_drivers.sim.homing import Homing
from rdja_drivers.sim.profile import MODE_NAMES, DriveProfile
from rdja_drivers.sim.state_machine import DriveStateMachine

__all__ = ["DriveMotion", "Gains", "HoldGains"]

_TWO_PI = 2.0 * math.pi
_CST = MODE_NAMES["cst"]
_CSP = MODE_NAMES["csp"]
_HOMING = MODE_NAMES["homing"]
_ENABLED = DriveState.OPERATION_ENABLED
_QUICK_STOP = DriveState.QUICK_STOP_ACTIVE
_REACTION = DriveState.FAULT_REACTION_ACTIVE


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


class DriveMotion:
    """A drive's set-points, limits and shaft torque (its state is the state machine's, its counts the
    encoder's)."""

    #: Share of the power and speed limits below which :meth:`held_torque` counts them out, and the least
    #: distance (rad at the shaft) from a software position limit.
    HELD_MARGIN = 0.5
    HELD_LIMIT_DISTANCE = 0.01
    #: |omega| at which a braked motor is at standstill, rad/s at the shaft (about 10 rpm: a drive's
    #: zero-speed window, 0x606F).
    STANDSTILL = Homing.STANDSTILL

    def __init__(self, spec: DriveSpec, profile: DriveProfile, machine: DriveStateMachine, encoder: MotorEncoder,
                 homing: Homing, servo: Gains | None, hold: Gains | None) -> None:
        self.spec = spec
        self.servo: Gains | None = servo if servo is not None else hold    # CSP's and homing's position loop
        self.hold_gains: Gains | None = hold if hold is not None else servo
        self.zero_torque_stop = profile.quick_stop == "zero_torque"
        self.refused_modes = frozenset(profile.refused_modes)
        self._machine = machine
        self._encoder = encoder
        self._homing = homing
        self._rated = spec.rated_torque
        self._cpr = spec.counts_per_rev
        self._held_counts = self.HELD_LIMIT_DISTANCE / _TWO_PI * spec.counts_per_rev   # (see held_torque)
        self.reset()

    def reset(self) -> None:
        """After power-up or an application reset (NMT reset node)."""
        self.mode = 0                   # 0x6061, the mode in effect
        self.requested_mode = 0         # 0x6060
        self.quick_stop_option = 6
        self.max_torque = self.spec.max_torque_permille
        self.max_motor_speed = self.spec.max_motor_speed_rpm
        self.position_limit_min = 0     # 0x607D, counts (min = max: no limits)
        self.position_limit_max = 0
        self.target_torque = 0          # latched on SYNC, thousandths of rated torque
        self.target_position = 0        # latched on SYNC, counts
        self._ref = 0.0                 # CSP reference, rad at the shaft
        self._ref_velocity = 0.0
        self._ref_prev: float | None = None
        self._hold = 0.0                # quick stop hold position, rad
        self._integral = 0.0
        self._stopped = False           # zero-torque quick stop: the ramp has reached standstill
        self.torque = 0.0               # applied shaft torque, N m

    # ---------------------------------------------------------------------------- set-points

    def request_mode(self, code: int) -> None:
        """0x6060 written (a mode the drive runs): the mode in effect follows unless the profile refuses it."""
        self.requested_mode = code
        if code in self.refused_modes or code == self.mode:
            return
        if self.mode == _HOMING:
            self._homing.interrupt()
        self.mode = code
        self._ref_prev = None           # CSP starts from where the motor is, homing too
        self._integral = 0.0
        if code == _HOMING:
            self._homing.enter()

    def apply_target(self, name: str, value: int) -> None:
        if name == "target_torque":
            self.target_torque = value
        elif name == "target_position":
            self.target_position = value

    def latch_reference(self, period: float) -> None:
        """SYNC in CSP: the latched target position (inside 0x607D) is the reference; its speed over ``period``."""
        ref = self._encoder.shaft(self._clamped(self.target_position))
        self._ref_velocity = 0.0 if self._ref_prev is None else (ref - self._ref_prev) / period
        self._ref_prev = ref
        self._ref = ref

    def on_state(self, before: DriveState, after: DriveState, theta: float) -> None:
        """The drive went from ``before`` to ``after`` by its controlword, the shaft last sampled at ``theta``."""
        if after is _QUICK_STOP and before is not _QUICK_STOP:
            self._hold = theta
            self._integral = 0.0
            self._stopped = False
        if after is _ENABLED and before is not _ENABLED:
            # Enabling starts from where the motor is (CSP, homing) with a clean integrator.
            self._integral = 0.0
            self._ref_prev = None
            if self.mode == _HOMING:
                self._homing.enter()
        if not self._machine.powered:
            self.torque = 0.0

    def on_fault(self) -> None:
        """A fault: torque off (a fault reaction brakes from the next step), a clean integrator."""
        self.torque = 0.0
        self._integral = 0.0

    # -------------------------------------------------------------------------------- torque

    def motor_torque(self, theta: float, omega: float, h: float) -> float:
        """Shaft torque for the next ``h`` s, N m, given the shaft angle and speed now."""
        s = self.spec
        machine = self._machine
        state = machine.state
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
            elif mode == _HOMING:
                ref, ref_velocity = self._homing.reference(theta, h)
                tau = self._servo(ref, ref_velocity, theta, omega, h)
            else:
                tau = 0.0
        elif state is _QUICK_STOP and 5 <= self.quick_stop_option <= 8:
            if self.zero_torque_stop:
                tau = self._ramp(omega)
            else:
                tau = self._servo(self._hold, 0.0, theta, omega, h, self.hold_gains)
        elif state is _REACTION and machine.braking:
            tau = self._brake(omega)
        else:
            tau = 0.0
        if self.position_limit_min != self.position_limit_max and state is _ENABLED:
            counts = self._encoder.counts(theta)
            if counts >= self.position_limit_max:       # software position limit: held at it, never pushed out
                tau = min(tau, self._servo(self._encoder.shaft(self.position_limit_max), 0.0, theta, omega, h,
                                           self.hold_gains))
            elif counts <= self.position_limit_min:
                tau = max(tau, self._servo(self._encoder.shaft(self.position_limit_min), 0.0, theta, omega, h,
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
        times a SYNC: the encoder's counts and the spec's figures are written out.)"""
        if self._machine.state is not _ENABLED or self.mode != _CST:
            return None
        lo, hi = self.position_limit_min, self.position_limit_max
        if lo != hi:
            margin = self._held_counts              # HELD_LIMIT_DISTANCE in counts
            c = self._encoder.offset + math.floor(theta / _TWO_PI * self._cpr)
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

    def _clamped(self, target: int) -> int:
        """A target position inside the software position limits (0x607D), counts."""
        lo, hi = self.position_limit_min, self.position_limit_max
        return target if lo == hi else min(max(target, lo), hi)

    def _brake(self, omega: float) -> float:
        """The drive's speed loop braking the motor towards standstill (the hold gains' damping), N m."""
        g = self.hold_gains
        return 0.0 if g is None else -g.kd * omega

    def _ramp(self, omega: float) -> float:
        """Zero-torque quick stop: braked down to ``STANDSTILL``, then zero torque for good."""
        if not self._stopped:
            if abs(omega) > self.STANDSTILL:
                return self._brake(omega)
            self._stopped = True
        return 0.0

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
