"""The CiA 402 application of an emulated drive, below its CANopen layer: state machine, motion, homing
and encoder, and the values and writes of its objects.

Both emulated drives are built on it: :class:`~rdja_drivers.sim.drive.SimDrive` (the project's CANopen
layer) and :class:`~rdja_drivers.sim.canopen_drive.CanopenDrive` (the ``canopen`` library's). The
CANopen layer hands it the controlwords, set-points, faults and the shaft samples, reads the objects'
values from :attr:`Cia402Device.values` and sends the frames (EMCY, PDOs) these set off.
"""

from __future__ import annotations

import math
from collections.abc import Callable

from rdja_drivers.cia402 import DriveState
from rdja_drivers.hardware import DriveSpec, JointEncoderSpec
from rdja_drivers.object_dictionary import wrap_int32
from rdja_drivers.sdo import SDO_ABORT
from rdja_drivers.sim.encoder import MotorEncoder
from rdja_drivers.sim.homing import HOMING_METHODS, Homing
from rdja_drivers.sim.motion import DriveMotion, Gains
from rdja_drivers.sim.od_server import SdoAbortError
from rdja_drivers.sim.profile import MODE_NAMES, DriveProfile
from rdja_drivers.sim.state_machine import DriveStateMachine

__all__ = ["DEVICE_TYPE", "ERR_REG_COMMUNICATION", "ERR_REG_CURRENT", "SUPPORTED_MODES", "Cia402Device"]

#: 0x1000: CiA 402 device profile, servo drive.
DEVICE_TYPE = 0x00020192
#: 0x6502: homing (bit 5), cyclic synchronous position (7) and torque (9).
SUPPORTED_MODES = (1 << 5) | (1 << 7) | (1 << 9)
_TWO_PI = 2.0 * math.pi
_CSP = MODE_NAMES["csp"]
_HOMING = MODE_NAMES["homing"]
_MODE_CODES = frozenset(MODE_NAMES.values())

ERR_REG_CURRENT = 0x02
ERR_REG_COMMUNICATION = 0x10


class Cia402Device:
    """One drive's CiA 402 application (see the module), at its motor shaft."""

    def __init__(self, spec: DriveSpec, profile: DriveProfile, sync_period: float,
                 joint_encoder: JointEncoderSpec | None = None, servo: Gains | None = None,
                 hold: Gains | None = None) -> None:
        self.spec = spec
        self.profile = profile
        self.sync_period = sync_period
        self.joint_encoder = joint_encoder
        self.encoder = MotorEncoder(spec, profile)
        self.machine = DriveStateMachine(profile)
        self.homing = Homing(self.encoder)
        self.motion = DriveMotion(spec, profile, self.machine, self.encoder, self.homing, servo, hold)
        self.joint_theta = 0.0
        self.cycle_period_us = round(sync_period * 1e6)      # 0x1006 (a communication object)
        self.values = self._value_getters()

    def reset_application(self) -> None:
        """Power-up or NMT reset node: the state machine, set-points, homing and encoder start afresh."""
        self.machine.reset()
        self.motion.reset()
        self.homing.reset()
        self.encoder.power_up()
        self.encoder.theta = self.encoder.omega = 0.0
        self.joint_theta = 0.0

    @property
    def powered(self) -> bool:
        """Whether the motor produces torque (operation enabled, quick stop active, braking in a fault reaction)."""
        return self.machine.powered

    def statusword(self) -> int:
        motion = self.motion
        mode = motion.mode
        return self.machine.statusword(mode, self.homing.bits() if mode == _HOMING else 0)

    # ----------------------------------------------------------------------------- inputs

    def sample(self, theta: float, omega: float, joint_theta: float) -> None:
        """The shaft (and joint encoder) sampled at a SYNC."""
        encoder = self.encoder
        encoder.theta, encoder.omega = theta, omega
        self.joint_theta = joint_theta

    def latch(self, pending: dict[str, int]) -> None:
        """SYNC: the synchronous set-points received since the last one act now (and CSP's reference)."""
        motion = self.motion
        if pending:
            for name, value in pending.items():          # motion.apply_target, written out
                if name == "target_torque":
                    motion.target_torque = value
                elif name == "target_position":
                    motion.target_position = value
            pending.clear()
        if motion.mode == _CSP:
            motion.latch_reference(self.cycle_period_us * 1e-6)

    def controlword(self, cw: int) -> bool:
        """Controlword ``cw``; whether it reset a fault (the CANopen layer sends the EMCY "error reset")."""
        machine = self.machine
        before = machine.command(cw)
        after = machine.state
        theta = self.encoder.theta
        self.motion.on_state(before, after, theta)
        if self.motion.mode == _HOMING:
            self.homing.control(cw, after is DriveState.OPERATION_ENABLED, theta)
        return before is DriveState.FAULT and after is not DriveState.FAULT

    def fault(self, code: int, register: int, t: float) -> None:
        """A fault the drive detected at ``t`` (error code 0x603F, error register bits)."""
        self.machine.fault(code, register, t)
        self.motion.on_fault()
        self.homing.interrupt()

    def power_off(self) -> None:
        """NMT operational left: no more set-points can come, so the power stage goes off (a fault stays)."""
        self.machine.power_off()
        self.motion.torque = 0.0
        self.homing.interrupt()

    def write(self, name: str, value: int) -> None:
        """A write of object ``name`` (not the controlword): checks its range, applies it (SdoAbortError)."""
        motion, homing = self.motion, self.homing
        if name == "modes_of_operation":
            if value not in _MODE_CODES:
                raise SdoAbortError(SDO_ABORT["range"])
            motion.request_mode(value)
        elif name == "cycle_period":
            if value <= 0:
                raise SdoAbortError(SDO_ABORT["range"])
            self.cycle_period_us = value
        elif name == "quick_stop_option":
            motion.quick_stop_option = value
        elif name == "max_torque":
            if value > self.spec.max_torque_permille:
                raise SdoAbortError(SDO_ABORT["range"])
            motion.max_torque = value
        elif name == "max_motor_speed":
            if value > self.spec.max_motor_speed_rpm:
                raise SdoAbortError(SDO_ABORT["range"])
            motion.max_motor_speed = value
        elif name == "position_limit_min":
            motion.position_limit_min = value
        elif name == "position_limit_max":
            motion.position_limit_max = value
        elif name in ("target_torque", "target_position"):
            motion.apply_target(name, value)
        elif name == "homing_method":
            if value not in (0, *HOMING_METHODS):
                raise SdoAbortError(SDO_ABORT["range"])
            homing.method = value
        elif name == "home_offset":
            homing.home_offset = value
        elif name in ("homing_speed_switch", "homing_speed_zero", "homing_acceleration"):
            if value <= 0:
                raise SdoAbortError(SDO_ABORT["range"])
            setattr(homing, name.removeprefix("homing_"), value)

    # ------------------------------------------------------------------------------ values

    def _value_getters(self) -> dict[str, Callable[[], int]]:
        """For each object, the function giving its value now (SDO reads, TPDOs)."""
        s, machine, motion, homing, encoder = self.spec, self.machine, self.motion, self.homing, self.encoder
        return {
            "device_type": lambda: DEVICE_TYPE,
            "error_register": lambda: machine.error_register,
            "cycle_period": lambda: self.cycle_period_us,
            "error_code": lambda: machine.error_code,
            "controlword": lambda: machine.controlword,
            "statusword": self.statusword,
            "quick_stop_option": lambda: motion.quick_stop_option,
            "modes_of_operation": lambda: motion.requested_mode,
            "modes_of_operation_display": lambda: motion.mode,
            "position_actual": self.position_actual,
            "velocity_actual": encoder.velocity_counts,
            "target_torque": lambda: motion.target_torque,
            "max_torque": lambda: motion.max_torque,
            "rated_torque": lambda: round(s.rated_torque * 1000.0),      # mN m
            "torque_actual": self.torque_actual,
            "target_position": lambda: motion.target_position,
            "home_offset": lambda: homing.home_offset,
            "max_motor_speed": lambda: motion.max_motor_speed,
            "position_limit_min": lambda: motion.position_limit_min,
            "position_limit_max": lambda: motion.position_limit_max,
            "homing_method": lambda: homing.method,
            "homing_speed_switch": lambda: homing.speed_switch,
            "homing_speed_zero": lambda: homing.speed_zero,
            "homing_acceleration": lambda: homing.acceleration,
            "additional_position": self.joint_counts,
            "supported_modes": lambda: SUPPORTED_MODES,
        }

    def status_position_torque(self) -> tuple[int, int, int]:
        """The values of statusword, position_actual and torque_actual (the RDJ-DA drives' TPDO1) in one."""
        encoder = self.encoder
        c = encoder.offset + math.floor(encoder.theta / _TWO_PI * encoder.cpr)
        v = round(self.motion.torque / self.spec.rated_torque * 1000.0)
        return (self.statusword(), ((c + 0x80000000) & 0xFFFFFFFF) - 0x80000000,
                -32768 if v < -32768 else (32767 if v > 32767 else v))

    def position_actual(self) -> int:
        """0x6064 of the last shaft sample."""
        encoder = self.encoder
        return encoder.counts(encoder.theta)

    def joint_counts(self) -> int:
        """0x60E4 sub 1: the joint encoder's counts of the last sample (0 without one)."""
        if self.joint_encoder is None:
            return 0
        return wrap_int32(self.joint_encoder.to_counts(self.joint_theta))

    def permille(self, torque: float) -> int:
        """A torque in thousandths of the rated torque, as the int16 0x6077 holds it."""
        v = round(torque / self.spec.rated_torque * 1000.0)
        return -32768 if v < -32768 else (32767 if v > 32767 else v)

    def torque_actual(self) -> int:
        """0x6077 of the applied torque (:meth:`permille` of it)."""
        return self.permille(self.motion.torque)
