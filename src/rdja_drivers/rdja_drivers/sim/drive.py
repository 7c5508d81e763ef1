"""An emulated CiA 402 drive that answers real CAN frames (the simulated hardware's drives).

It implements what the master uses and refuses the rest the way a drive does (SDO aborts, EMCY):

* NMT (start, stop, enter pre-operational, reset node / communication with a boot-up frame);
* an expedited SDO server over its object dictionary and PDO parameters
  (:class:`~rdja_drivers.sim.od_server.ObjectDictionaryServer`, its base: the CiA 301 rules, the heartbeat
  time 0x1017); this module supplies the objects' values and what writing one does;
* the CiA 402 state machine (:func:`rdja_drivers.cia402.device_transition`) driven by the controlword;
* cyclic synchronous torque (mode 10: the target torque 0x6071, thousandths of rated torque 0x6076,
  capped by 0x6072) and cyclic synchronous position (mode 8: a PID position loop with velocity
  feed-forward, gains from the hardware file, torque capped by 0x6072); both cut torque that would
  drive the motor beyond 0x6080, and motoring torque beyond the motor's power limit (braking is bounded by
  0x6072 alone, the project's braking rule);
* synchronous RPDOs (transmission type 0-240) latched on the next SYNC, asynchronous ones (254, 255)
  applied on receipt; TPDOs sampled on SYNC (type 1-240: every n-th SYNC) or event-driven (254, 255: on a
  change of the statusword and every event timer 0x18xx sub 5, no faster than the inhibit time sub 3);
* EMCY on a fault (an injected one, an RPDO of the wrong length 0x8210, the RPDO deadline 0x8250);
* RPDO deadline monitoring (0x14xx sub 5, ms): when RPDOs stop arriving the drive faults and removes
  torque by itself; a dead master does not leave a motor driving.

A drive in quick stop active holds the position where the quick stop began with its own position loop
(quick stop option 5-8, stay in quick stop active; in CST too: the hold gains ``hold``), or removes torque
when it has no gains; fault reaction removes torque at once and ends in Fault, cleared by a fault reset.
Software position limits (0x607D sub 1, 2, counts; equal: none): beyond one the drive's position loop
holds the motor at the limit and no torque drives it further out (CST), and position set-points are
clamped inside them (CSP).

The drive works at its motor shaft: angles in rad, torques in N m, times in s on the simulation's clock.
Frames come in through :meth:`SimDrive.receive` and go out as (COB-ID, data) pairs.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Callable
from enum import Enum

from rdja_drivers.cia402 import DriveState, device_transition, statusword_of
from rdja_drivers.emcy import emcy_cob_id, encode_emcy
from rdja_drivers.frame import FrameError
from rdja_drivers.hardware import MODES, ArmSimSpec, DriveSpec, JointEncoderSpec
from rdja_drivers.nmt import (
    NMT_ENTER_PREOPERATIONAL,
    NMT_RESET_COMMUNICATION,
    NMT_RESET_NODE,
    NMT_START,
    NMT_STOP,
    decode_nmt,
)
from rdja_drivers.object_dictionary import OdObject, wrap_int32
from rdja_drivers.pdo import SYNC_COB_ID, rpdo_cob_id, tpdo_cob_id
from rdja_drivers.sdo import SDO_ABORT, sdo_rx_cob_id
from rdja_drivers.sim.drive_torque import DriveTorque, Gains, HoldGains
from rdja_drivers.sim.od_server import CanFrame, ObjectDictionaryServer, PdoParameters, SdoAbortError

__all__ = ["DEVICE_TYPE", "Gains", "HoldGains", "NmtState", "SimDrive"]

#: 0x1000: CiA 402 device profile, servo drive.
DEVICE_TYPE = 0x00020192
_SUPPORTED_MODES = (1 << 7) | (1 << 9)          # 0x6502: csp, cst
_TWO_PI = 2.0 * math.pi
_CSP = MODES["csp"]
_MODE_CODES = frozenset(MODES.values())
#: A TPDO mapping :meth:`SimDrive.sync` fills with one call (:meth:`SimDrive._status_position_torque`).
_STATUS_POSITION_TORQUE = ("statusword", "position_actual", "torque_actual")

_ERR_REG_GENERIC = 0x01
_ERR_REG_CURRENT = 0x02
_ERR_REG_COMMUNICATION = 0x10


class NmtState(Enum):
    INITIALISING = 0x00
    STOPPED = 0x04
    OPERATIONAL = 0x05
    PRE_OPERATIONAL = 0x7F


class SimDrive(ObjectDictionaryServer, DriveTorque):
    """One emulated CiA 402 drive (motor shaft side) on node ``spec.node_id``."""

    def __init__(self, spec: DriveSpec, sync_period: float, encoder: JointEncoderSpec | None = None,
                 servo: ArmSimSpec | None = None, hold: Gains | None = None) -> None:
        self.spec = spec
        self.id = spec.node_id
        self.encoder = encoder
        self.servo: Gains | None = servo
        self.hold_gains: Gains | None = hold if hold is not None else servo
        self.sync_period = sync_period
        self._sdo_rx = sdo_rx_cob_id(self.id)
        self._sw_state: DriveState | None = None
        self._sw_mode: int | None = None
        self._sw = 0
        self._torque_constants(spec)
        self._values = self._value_getters()
        self._reset_communication()
        self._reset_application()
        self.nmt = NmtState.PRE_OPERATIONAL

    # ----------------------------------------------------------------------------------- set-up

    def _reset_communication(self) -> None:
        self.rpdo = [PdoParameters(rpdo_cob_id(n, self.id), rpdo_cob_id(n, self.id) | (0x80000000 if n > 1 else 0))
                     for n in range(1, 5)]
        self.tpdo = [PdoParameters(tpdo_cob_id(n, self.id), tpdo_cob_id(n, self.id) | (0x80000000 if n > 1 else 0))
                     for n in range(1, 5)]
        self.heartbeat_ms = 0
        self._last_heartbeat = -math.inf
        self.cycle_period_us = round(self.sync_period * 1e6)
        self._pdo_changed()

    def _reset_application(self) -> None:
        self.state = DriveState.SWITCH_ON_DISABLED
        self.controlword = 0
        self.mode = 0
        self.quick_stop_option = 6
        self.error_code = 0
        self.error_register = 0
        self.max_torque = self.spec.max_torque_permille
        self.max_motor_speed = self.spec.max_motor_speed_rpm
        self.position_limit_min = 0     # 0x607D, counts (min = max: no limits)
        self.position_limit_max = 0
        self.target_torque = 0          # latched on SYNC, thousandths of rated torque
        self.target_position = 0        # latched on SYNC, counts
        self._pending: dict[str, int] = {}
        self._ref = 0.0                 # CSP reference, rad at the shaft
        self._ref_velocity = 0.0
        self._ref_prev: float | None = None
        self._hold = 0.0                # quick stop hold position, rad
        self._integral = 0.0
        self.torque = 0.0               # applied shaft torque, N m
        self.theta = 0.0                # last shaft sample, rad
        self.omega = 0.0
        self.joint_theta = 0.0

    @property
    def statusword(self) -> int:
        return self._statusword()

    def _statusword(self) -> int:
        state, mode = self.state, self.mode
        if state is not self._sw_state or mode != self._sw_mode:    # it changes with these two only
            self._sw = statusword_of(state, following=mode in _MODE_CODES, warning=False)
            self._sw_state, self._sw_mode = state, mode
        return self._sw

    @property
    def powered(self) -> bool:
        """Whether the motor produces torque (operation enabled or quick stop active)."""
        state = self.state
        return state is DriveState.OPERATION_ENABLED or state is DriveState.QUICK_STOP_ACTIVE

    def _pdo_changed(self) -> None:
        """Recompute what the frame paths use of the PDO parameters (after any change of them)."""
        self._rpdo_by_cob: dict[int, PdoParameters] = {}
        for pdo in self.rpdo:
            if pdo.valid:
                self._rpdo_by_cob.setdefault(pdo.cob_id & 0x7FF, pdo)    # the first with that COB-ID
        self._sync_tpdos = [p for p in self.tpdo if p.valid and p.layout is not None and 1 <= p.transmission <= 240]
        #: What :meth:`sync` sends of them: (PDO, COB-ID, the layout's struct pack, the mapped values' getters,
        #: or one function giving them all for a mapping it knows).
        self._sync_tx = [(p, p.cob_id & 0x7FF, p.layout.codec.pack, p.getters,
                          self._status_position_torque if p.names == _STATUS_POSITION_TORQUE else None)
                         for p in self._sync_tpdos if p.layout is not None]
        self._event_tpdos = [p for p in self.tpdo if p.valid and p.layout is not None and p.transmission >= 254]
        self._monitored = [p for p in self.rpdo if p.valid and p.event_timer]

    # --------------------------------------------------------------------------------- frames in

    def receive(self, can_id: int, data: bytes, t: float) -> list[CanFrame]:
        """Handle one frame addressed to this drive or to all; the frames it answers with."""
        if can_id == 0x000:
            return self._nmt(data, t)
        if can_id == SYNC_COB_ID:
            return []  # SYNC is handled by :meth:`sync` with the plant's sample
        if can_id == self._sdo_rx:
            if self.nmt in (NmtState.PRE_OPERATIONAL, NmtState.OPERATIONAL):
                return self._sdo(data, t)
            return []
        if self.nmt is NmtState.OPERATIONAL:
            pdo = self._rpdo_by_cob.get(can_id)
            if pdo is not None:
                return self._rpdo(pdo, data, t)
        return []

    def latches(self, can_id: int, data: bytes) -> bool:
        """Whether this frame only queues set-points for the next SYNC (a well-formed synchronous RPDO
        without the controlword): nothing acts on its receipt."""
        pdo = self._rpdo_by_cob.get(can_id) if self.nmt is NmtState.OPERATIONAL else None
        return (pdo is not None and pdo.layout is not None and pdo.transmission <= 240
                and "controlword" not in pdo.names and len(data) == pdo.layout.size)

    def _nmt(self, data: bytes, t: float) -> list[CanFrame]:
        try:
            cmd, node = decode_nmt(data)
        except FrameError:
            return []
        if node not in (0, self.id):
            return []
        before = self.nmt
        if cmd == NMT_START:
            self.nmt = NmtState.OPERATIONAL
        elif cmd == NMT_STOP:
            self.nmt = NmtState.STOPPED
        elif cmd == NMT_ENTER_PREOPERATIONAL:
            self.nmt = NmtState.PRE_OPERATIONAL
        elif cmd in (NMT_RESET_NODE, NMT_RESET_COMMUNICATION):
            self._reset_communication()
            if cmd == NMT_RESET_NODE:
                self._reset_application()
            self.nmt = NmtState.PRE_OPERATIONAL
            return [(0x700 + self.id, b"\x00")]
        if before is NmtState.OPERATIONAL and self.nmt is not NmtState.OPERATIONAL:
            # Leaving operational: no more set-points can come, so the power stage goes off.
            if self.powered:
                self.state = DriveState.SWITCH_ON_DISABLED
            self.torque = 0.0
        if self.nmt is NmtState.OPERATIONAL and before is not NmtState.OPERATIONAL:
            for pdo in self.rpdo:
                pdo.last_rx = None
                pdo.timed_out = False
        return []

    def _rpdo(self, pdo: PdoParameters, data: bytes, t: float) -> list[CanFrame]:
        layout = pdo.layout
        if layout is None:
            return []
        if len(data) != layout.size:                # what PdoLayout.unpack refuses
            return self._emcy(0x8210, _ERR_REG_COMMUNICATION)
        values = layout.codec.unpack(data)
        pdo.last_rx = t
        pdo.timed_out = False
        synchronous = pdo.transmission <= 240
        names = pdo.names
        if synchronous and "controlword" not in names:   # set-points only: latched on the next SYNC
            if len(names) == 1:
                self._pending[names[0]] = values[0]
            else:
                pending = self._pending
                for name, value in zip(names, values, strict=True):
                    pending[name] = value
            return []
        out: list[CanFrame] = []
        for name, value in zip(pdo.names, values, strict=True):
            if name == "controlword":
                out += self._controlword(value, t)
            elif synchronous:
                self._pending[name] = value
            else:
                self._apply_target(name, value)
        return out

    def _apply_target(self, name: str, value: int) -> None:
        if name == "target_torque":
            self.target_torque = value
        elif name == "target_position":
            self.target_position = value

    def _controlword(self, cw: int, t: float) -> list[CanFrame]:
        before = self.state
        self.state = device_transition(self.state, cw, self.controlword)
        self.controlword = cw
        if before is DriveState.FAULT and self.state is not DriveState.FAULT:
            self.error_code = 0
            self.error_register = 0
            out = [(emcy_cob_id(self.id), encode_emcy(0x0000, 0))]
        else:
            out = []
        if self.state is DriveState.QUICK_STOP_ACTIVE and before is not DriveState.QUICK_STOP_ACTIVE:
            self._hold = self.theta
            self._integral = 0.0
        if self.state is DriveState.OPERATION_ENABLED and before is not DriveState.OPERATION_ENABLED:
            # Enabling starts from where the motor is (CSP) with a clean integrator.
            self._integral = 0.0
            self._ref_prev = None
        if not self.powered:
            self.torque = 0.0
        return out + self._events(t)

    # ------------------------------------------------------------------------- object values

    def _write_object(self, obj: OdObject, value: int, t: float) -> list[CanFrame]:
        """A write of a writable object by SDO: checks its range, applies it; the frames it sends."""
        if obj.name == "modes_of_operation":
            if value not in MODES.values():
                raise SdoAbortError(SDO_ABORT["range"])
            self.mode = value
        elif obj.name == "controlword":
            return self._controlword(value, t)
        elif obj.name == "cycle_period":
            if value <= 0:
                raise SdoAbortError(SDO_ABORT["range"])
            self.cycle_period_us = value
        elif obj.name == "quick_stop_option":
            self.quick_stop_option = value
        elif obj.name == "max_torque":
            if value > self.spec.max_torque_permille:
                raise SdoAbortError(SDO_ABORT["range"])
            self.max_torque = value
        elif obj.name == "max_motor_speed":
            if value > self.spec.max_motor_speed_rpm:
                raise SdoAbortError(SDO_ABORT["range"])
            self.max_motor_speed = value
        elif obj.name == "position_limit_min":
            self.position_limit_min = value
        elif obj.name == "position_limit_max":
            self.position_limit_max = value
        elif obj.name in ("target_torque", "target_position"):
            self._apply_target(obj.name, value)
        return []

    def _value_getters(self) -> dict[str, Callable[[], int]]:
        """For each object of the dictionary, the function giving its value now (SDO reads, TPDOs)."""
        s = self.spec
        return {
            "device_type": lambda: DEVICE_TYPE,
            "error_register": lambda: self.error_register,
            "cycle_period": lambda: self.cycle_period_us,
            "error_code": lambda: self.error_code,
            "controlword": lambda: self.controlword,
            "statusword": self._statusword,
            "quick_stop_option": lambda: self.quick_stop_option,
            "modes_of_operation": lambda: self.mode,
            "modes_of_operation_display": lambda: self.mode,
            "position_actual": self._position_actual,
            "velocity_actual": lambda: round(self.omega / _TWO_PI * s.counts_per_rev),
            "target_torque": lambda: self.target_torque,
            "max_torque": lambda: self.max_torque,
            "rated_torque": lambda: round(s.rated_torque * 1000.0),      # mN m
            "torque_actual": self._torque_actual,
            "target_position": lambda: self.target_position,
            "max_motor_speed": lambda: self.max_motor_speed,
            "position_limit_min": lambda: self.position_limit_min,
            "position_limit_max": lambda: self.position_limit_max,
            "additional_position": self._joint_counts,
            "supported_modes": lambda: _SUPPORTED_MODES,
        }

    # ------------------------------------------------------------------------------- SYNC, time

    def sync(self, t: float, theta: float, omega: float, joint_theta: float = 0.0) -> list[CanFrame]:
        """SYNC at time t with the shaft sampled at (theta, omega): latch set-points, sample, send TPDOs."""
        self.theta, self.omega, self.joint_theta = theta, omega, joint_theta
        if self.nmt is not NmtState.OPERATIONAL:
            return []
        pending = self._pending
        if pending:
            for name, value in pending.items():          # _apply_target, written out
                if name == "target_torque":
                    self.target_torque = value
                elif name == "target_position":
                    self.target_position = value
            pending.clear()
        if self.mode == _CSP:
            ref = self._shaft(self._clamped(self.target_position))
            period = self.cycle_period_us * 1e-6
            self._ref_velocity = 0.0 if self._ref_prev is None else (ref - self._ref_prev) / period
            self._ref_prev = ref
            self._ref = ref
        out: list[CanFrame] = []
        for pdo, cob, pack, getters, values in self._sync_tx:
            counter = pdo.sync_counter + 1
            if counter >= pdo.transmission:
                pdo.sync_counter = 0
                try:
                    data = pack(*(values() if values is not None else [get() for get in getters]))
                except struct.error:
                    data = self._tpdo_data(pdo)         # the ValueError of PdoLayout.pack
                out.append((cob, data))
                pdo.last_tx = t
            else:
                pdo.sync_counter = counter
        if self._event_tpdos:
            out += self._events(t)
        return out

    def poll(self, t: float) -> list[CanFrame]:
        """Timers: RPDO deadline monitoring, event timers of event-driven TPDOs, heartbeat."""
        out: list[CanFrame] = []
        if self.heartbeat_ms and t - self._last_heartbeat >= self.heartbeat_ms * 1e-3:
            self._last_heartbeat = t
            out.append((0x700 + self.id, bytes([self.nmt.value])))
        if self.nmt is not NmtState.OPERATIONAL:
            return out
        for pdo in self._monitored:
            if pdo.last_rx is not None and not pdo.timed_out and t - pdo.last_rx > pdo.event_timer * 1e-3:
                pdo.timed_out = True
                out += self._fault(0x8250, _ERR_REG_COMMUNICATION, t)
        if self._event_tpdos:
            out += self._events(t)
        return out

    def shift_timers(self, gap: float) -> None:
        """Move every timer on by ``gap`` s (the simulation skipped that much time)."""
        for pdo in self.rpdo:
            if pdo.last_rx is not None:
                pdo.last_rx += gap
        for pdo in self.tpdo:
            pdo.last_tx += gap
        self._last_heartbeat += gap

    def _events(self, t: float) -> list[CanFrame]:
        if self.nmt is not NmtState.OPERATIONAL:
            return []
        out: list[CanFrame] = []
        status = self._statusword()
        for pdo in self._event_tpdos:
            changed = status != pdo.last_status and "statusword" in pdo.names
            due = pdo.event_timer > 0 and t - pdo.last_tx >= pdo.event_timer * 1e-3
            if (changed or due) and t - pdo.last_tx >= pdo.inhibit * 1e-4:
                out.append((pdo.cob_id & 0x7FF, self._tpdo_data(pdo)))
                pdo.last_tx = t
                pdo.last_status = status
        return out

    def _tpdo_data(self, pdo: PdoParameters) -> bytes:
        assert pdo.layout is not None
        return pdo.layout.pack(*[get() for get in pdo.getters])

    def _status_position_torque(self) -> tuple[int, int, int]:
        """The getters of statusword, position_actual and torque_actual (the RDJ-DA drives' TPDO1) in one."""
        c = self._zero_offset + math.floor(self.theta / _TWO_PI * self._cpr)
        v = round(self.torque / self._rated * 1000.0)
        return (self._statusword(), ((c + 0x80000000) & 0xFFFFFFFF) - 0x80000000,
                -32768 if v < -32768 else (32767 if v > 32767 else v))

    def _position_actual(self) -> int:
        """0x6064 of the last shaft sample (:meth:`_counts` of it, written out)."""
        c = self._zero_offset + math.floor(self.theta / _TWO_PI * self._cpr)
        return ((c + 0x80000000) & 0xFFFFFFFF) - 0x80000000       # wrap_int32

    def _joint_counts(self) -> int:
        if self.encoder is None:
            return 0
        return wrap_int32(self.encoder.to_counts(self.joint_theta))

    def _permille(self, torque: float) -> int:
        v = round(torque / self._rated * 1000.0)
        return -32768 if v < -32768 else (32767 if v > 32767 else v)

    def _torque_actual(self) -> int:
        """0x6077 of the applied torque (:meth:`_permille` of it, written out)."""
        v = round(self.torque / self._rated * 1000.0)
        return -32768 if v < -32768 else (32767 if v > 32767 else v)

    # ------------------------------------------------------------------------------------ faults

    def _emcy(self, code: int, register: int) -> list[CanFrame]:
        if self.nmt is NmtState.STOPPED:
            return []
        return [(emcy_cob_id(self.id), encode_emcy(code, register | _ERR_REG_GENERIC))]

    def _fault(self, code: int, register: int, t: float) -> list[CanFrame]:
        """Fault reaction (torque off at once) into Fault, with its EMCY."""
        self.error_code = code
        self.error_register = register | _ERR_REG_GENERIC
        self.state = DriveState.FAULT
        self.torque = 0.0
        self._integral = 0.0
        return self._emcy(code, register) + self._events(t)

    def inject_fault(self, code: int, t: float) -> list[CanFrame]:
        """Raise a fault as the drive's own monitoring would (e.g. 0x2310 over-current)."""
        register = _ERR_REG_CURRENT if code & 0xF000 == 0x2000 else 0
        return self._fault(code, register, t)
