"""An emulated CiA 402 drive that answers real CAN frames (the simulated hardware's drives).

It implements what the master uses and refuses the rest the way a drive does (SDO aborts, EMCY):

* NMT (start, stop, enter pre-operational, reset node / communication with a boot-up frame);
* an expedited SDO server over the objects of :data:`rdja_drivers.pdo.OBJECTS`, the PDO communication
  (0x1400-0x1403, 0x1800-0x1803) and mapping (0x1600-0x1603, 0x1A00-0x1A03) parameters, with the CiA 301
  rules (a mapping changes only while its PDO is invalid, at most 8 bytes, mappable objects only) and the
  producer heartbeat time 0x1017;
* the CiA 402 state machine (:func:`rdja_drivers.cia402.device_transition`) driven by the controlword;
* cyclic synchronous torque (mode 10: the target torque 0x6071, thousandths of rated torque 0x6076,
  capped by 0x6072) and cyclic synchronous position (mode 8: a PID position loop with velocity
  feed-forward, gains from the hardware file, torque capped by 0x6072); both cut torque that would
  drive the motor beyond 0x6080 or beyond the motor's power limit;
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
from dataclasses import dataclass, field
from enum import Enum
from typing import Protocol

from rdja_drivers.cia402 import DriveState, device_transition, statusword_of
from rdja_drivers.hardware import MODES, ArmSimSpec, DriveSpec, JointEncoderSpec
from rdja_drivers.pdo import (
    NMT_ENTER_PREOPERATIONAL,
    NMT_RESET_COMMUNICATION,
    NMT_RESET_NODE,
    NMT_START,
    NMT_STOP,
    OBJECTS,
    SDO_ABORT,
    SYNC_COB_ID,
    FrameError,
    OdObject,
    PdoLayout,
    decode_nmt,
    decode_sdo_request,
    emcy_cob_id,
    encode_emcy,
    object_at,
    rpdo_cob_id,
    sdo_abort,
    sdo_download_response,
    sdo_rx_cob_id,
    sdo_tx_cob_id,
    sdo_upload_response,
    tpdo_cob_id,
    unpack_mapping_entry,
    wrap_int32,
)

__all__ = ["DEVICE_TYPE", "Gains", "HoldGains", "NmtState", "SimDrive"]

Frame = tuple[int, bytes]

#: 0x1000: CiA 402 device profile, servo drive.
DEVICE_TYPE = 0x00020192
_SUPPORTED_MODES = (1 << 7) | (1 << 9)          # 0x6502: csp, cst
_TWO_PI = 2.0 * math.pi
_CST = MODES["cst"]
_CSP = MODES["csp"]
_MODE_CODES = frozenset(MODES.values())

_READ_ONLY = {"device_type", "error_register", "error_code", "statusword", "modes_of_operation_display",
              "position_actual", "velocity_actual", "torque_actual", "additional_position", "supported_modes",
              "rated_torque"}
_RPDO_MAPPABLE = {"controlword", "target_torque", "target_position"}
_TPDO_MAPPABLE = {"statusword", "position_actual", "velocity_actual", "torque_actual", "additional_position",
                  "error_code", "modes_of_operation_display"}
_ERR_REG_GENERIC = 0x01
_ERR_REG_CURRENT = 0x02
_ERR_REG_COMMUNICATION = 0x10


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


class NmtState(Enum):
    INITIALISING = 0x00
    STOPPED = 0x04
    OPERATIONAL = 0x05
    PRE_OPERATIONAL = 0x7F


@dataclass
class _Pdo:
    """Communication and mapping parameters of one PDO, and its compiled layout when valid."""

    default_cob: int
    cob_id: int
    transmission: int = 255
    inhibit: int = 0          # 100 µs
    event_timer: int = 0      # ms
    entries: list[int] = field(default_factory=lambda: [0] * 8)
    count: int = 0
    layout: PdoLayout | None = None
    sync_counter: int = 0
    last_rx: float | None = None      # RPDO: time of the last frame
    timed_out: bool = False
    last_tx: float = -math.inf        # TPDO: time of the last frame
    last_status: int | None = None
    names: tuple[str, ...] = ()       # of the compiled layout
    getters: tuple[Callable[[], int], ...] = ()   # TPDO: the mapped values, in frame order

    @property
    def valid(self) -> bool:
        return not self.cob_id & 0x80000000


class SimDrive:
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
        self._values = self._value_getters()
        self._reset_communication()
        self._reset_application()
        self.nmt = NmtState.PRE_OPERATIONAL

    # ----------------------------------------------------------------------------------- set-up

    def _reset_communication(self) -> None:
        self.rpdo = [_Pdo(rpdo_cob_id(n, self.id), rpdo_cob_id(n, self.id) | (0x80000000 if n > 1 else 0))
                     for n in range(1, 5)]
        self.tpdo = [_Pdo(tpdo_cob_id(n, self.id), tpdo_cob_id(n, self.id) | (0x80000000 if n > 1 else 0))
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
        self._rpdo_by_cob: dict[int, _Pdo] = {}
        for pdo in self.rpdo:
            if pdo.valid:
                self._rpdo_by_cob.setdefault(pdo.cob_id & 0x7FF, pdo)    # the first with that COB-ID
        self._sync_tpdos = [p for p in self.tpdo if p.valid and p.layout is not None and 1 <= p.transmission <= 240]
        self._event_tpdos = [p for p in self.tpdo if p.valid and p.layout is not None and p.transmission >= 254]
        self._monitored = [p for p in self.rpdo if p.valid and p.event_timer]

    # --------------------------------------------------------------------------------- frames in

    def receive(self, can_id: int, data: bytes, t: float) -> list[Frame]:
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

    def _nmt(self, data: bytes, t: float) -> list[Frame]:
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

    def _rpdo(self, pdo: _Pdo, data: bytes, t: float) -> list[Frame]:
        layout = pdo.layout
        if layout is None:
            return []
        try:
            values = layout.unpack(data)
        except FrameError:
            return self._emcy(0x8210, _ERR_REG_COMMUNICATION)
        pdo.last_rx = t
        pdo.timed_out = False
        synchronous = pdo.transmission <= 240
        out: list[Frame] = []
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

    def _controlword(self, cw: int, t: float) -> list[Frame]:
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

    # --------------------------------------------------------------------------------------- SDO

    def _sdo(self, data: bytes, t: float) -> list[Frame]:
        tx = sdo_tx_cob_id(self.id)
        try:
            req = decode_sdo_request(data)
        except FrameError:
            index = data[1] | (data[2] << 8) if len(data) >= 3 else 0
            sub = data[3] if len(data) >= 4 else 0
            return [(tx, sdo_abort(index, sub, SDO_ABORT["command"]))]
        if req.kind == "abort":
            return []
        if req.kind == "segmented":
            return [(tx, sdo_abort(req.index, req.subindex, SDO_ABORT["command"]))]
        try:
            if req.kind == "upload":
                return [(tx, sdo_upload_response(req.index, req.subindex, self._read(req.index, req.subindex)))]
            events = self._write(req.index, req.subindex, req.data, t)
            return [(tx, sdo_download_response(req.index, req.subindex)), *events]
        except _SdoAbortError as exc:
            return [(tx, sdo_abort(req.index, req.subindex, exc.code))]

    def _comm_pdo(self, index: int) -> tuple[_Pdo, str] | None:
        if 0x1400 <= index <= 0x1403:
            return self.rpdo[index - 0x1400], "comm"
        if 0x1600 <= index <= 0x1603:
            return self.rpdo[index - 0x1600], "map"
        if 0x1800 <= index <= 0x1803:
            return self.tpdo[index - 0x1800], "comm"
        if 0x1A00 <= index <= 0x1A03:
            return self.tpdo[index - 0x1A00], "map"
        return None

    def _read(self, index: int, sub: int) -> bytes:
        found = self._comm_pdo(index)
        if found is not None:
            pdo, kind = found
            if kind == "comm":
                values = {0: (5, "B"), 1: (pdo.cob_id, "I"), 2: (pdo.transmission, "B"), 3: (pdo.inhibit, "H"),
                          5: (pdo.event_timer, "H")}
                if sub not in values:
                    raise _SdoAbortError(SDO_ABORT["no_subindex"])
                v, f = values[sub]
                return struct.pack("<" + f, v)
            if sub == 0:
                return struct.pack("<B", pdo.count)
            if 1 <= sub <= 8:
                return struct.pack("<I", pdo.entries[sub - 1])
            raise _SdoAbortError(SDO_ABORT["no_subindex"])
        if index == 0x1017 and sub == 0:
            return struct.pack("<H", self.heartbeat_ms)
        obj = self._object(index, sub)
        return obj.pack(self._value(obj.name))

    def _object(self, index: int, sub: int) -> OdObject:
        obj = object_at(index, sub)
        if obj is None:
            known = any(o.index == index for o in OBJECTS.values())
            raise _SdoAbortError(SDO_ABORT["no_subindex"] if known else SDO_ABORT["no_object"])
        if obj.name == "additional_position" and self.encoder is None:
            raise _SdoAbortError(SDO_ABORT["no_object"])
        return obj

    def _value_getters(self) -> dict[str, Callable[[], int]]:
        """For each object of the dictionary, the function giving its value now (SDO reads, TPDOs)."""
        s = self.spec
        return {
            "device_type": lambda: DEVICE_TYPE,
            "error_register": lambda: self.error_register,
            "cycle_period": lambda: self.cycle_period_us,
            "error_code": lambda: self.error_code,
            "controlword": lambda: self.controlword,
            "statusword": lambda: self.statusword,
            "quick_stop_option": lambda: self.quick_stop_option,
            "modes_of_operation": lambda: self.mode,
            "modes_of_operation_display": lambda: self.mode,
            "position_actual": lambda: self._counts(self.theta),
            "velocity_actual": lambda: round(self.omega / _TWO_PI * s.counts_per_rev),
            "target_torque": lambda: self.target_torque,
            "max_torque": lambda: self.max_torque,
            "rated_torque": lambda: round(s.rated_torque * 1000.0),      # mN m
            "torque_actual": lambda: self._permille(self.torque),
            "target_position": lambda: self.target_position,
            "max_motor_speed": lambda: self.max_motor_speed,
            "position_limit_min": lambda: self.position_limit_min,
            "position_limit_max": lambda: self.position_limit_max,
            "additional_position": self._joint_counts,
            "supported_modes": lambda: _SUPPORTED_MODES,
        }

    def _value(self, name: str) -> int:
        getter = self._values.get(name)
        if getter is None:
            raise _SdoAbortError(SDO_ABORT["no_object"])
        return getter()

    def _write(self, index: int, sub: int, data: bytes, t: float) -> list[Frame]:
        found = self._comm_pdo(index)
        if found is not None:
            self._write_pdo(found[0], found[1], index, sub, data)
            self._pdo_changed()
            return []
        if index == 0x1017 and sub == 0:
            self.heartbeat_ms = _int_of(data, 2, False)
            return []
        obj = self._object(index, sub)
        if obj.name in _READ_ONLY:
            raise _SdoAbortError(SDO_ABORT["read_only"])
        value = _int_of(data, obj.size, obj.signed)
        if obj.name == "modes_of_operation":
            if value not in MODES.values():
                raise _SdoAbortError(SDO_ABORT["range"])
            self.mode = value
        elif obj.name == "controlword":
            return self._controlword(value, t)
        elif obj.name == "cycle_period":
            if value <= 0:
                raise _SdoAbortError(SDO_ABORT["range"])
            self.cycle_period_us = value
        elif obj.name == "quick_stop_option":
            self.quick_stop_option = value
        elif obj.name == "max_torque":
            if value > self.spec.max_torque_permille:
                raise _SdoAbortError(SDO_ABORT["range"])
            self.max_torque = value
        elif obj.name == "max_motor_speed":
            if value > self.spec.max_motor_speed_rpm:
                raise _SdoAbortError(SDO_ABORT["range"])
            self.max_motor_speed = value
        elif obj.name == "position_limit_min":
            self.position_limit_min = value
        elif obj.name == "position_limit_max":
            self.position_limit_max = value
        elif obj.name in ("target_torque", "target_position"):
            self._apply_target(obj.name, value)
        return []

    def _write_pdo(self, pdo: _Pdo, kind: str, index: int, sub: int, data: bytes) -> None:
        is_rpdo = pdo in self.rpdo
        if kind == "comm":
            if sub == 1:
                cob = _int_of(data, 4, False)
                if not cob & 0x80000000:
                    if pdo.valid and (cob & 0x7FF) != (pdo.cob_id & 0x7FF):
                        raise _SdoAbortError(SDO_ABORT["incompatible"])   # change the COB-ID only while invalid
                    pdo.layout = layout = self._compile(pdo, is_rpdo)
                    pdo.names = layout.names
                    pdo.getters = () if is_rpdo else tuple(self._values[n] for n in layout.names)
                    pdo.sync_counter = 0
                    pdo.last_rx = None
                    pdo.timed_out = False
                    pdo.last_status = None
                else:
                    pdo.layout = None
                pdo.cob_id = cob
            elif sub == 2:
                transmission = _int_of(data, 1, False)
                if 241 <= transmission <= 251:
                    raise _SdoAbortError(SDO_ABORT["range"])
                pdo.transmission = transmission
            elif sub == 3:
                if pdo.valid:
                    raise _SdoAbortError(SDO_ABORT["incompatible"])
                pdo.inhibit = _int_of(data, 2, False)
            elif sub == 5:
                pdo.event_timer = _int_of(data, 2, False)
            else:
                raise _SdoAbortError(SDO_ABORT["no_subindex"])
            return
        if pdo.valid:
            raise _SdoAbortError(SDO_ABORT["incompatible"])              # map only while the PDO is invalid
        if sub == 0:
            count = _int_of(data, 1, False)
            if count > 8:
                raise _SdoAbortError(SDO_ABORT["range"])
            if count and count != pdo.count:
                if pdo.count != 0:
                    raise _SdoAbortError(SDO_ABORT["incompatible"])      # sub 0 must be cleared before remapping
                objs = [self._mappable(e, is_rpdo) for e in pdo.entries[:count]]
                if sum(o.size for o in objs) > 8:
                    raise _SdoAbortError(SDO_ABORT["pdo_length"])
            pdo.count = count
        elif 1 <= sub <= 8:
            if pdo.count != 0:
                raise _SdoAbortError(SDO_ABORT["incompatible"])
            entry = _int_of(data, 4, False)
            self._mappable(entry, is_rpdo)
            pdo.entries[sub - 1] = entry
        else:
            raise _SdoAbortError(SDO_ABORT["no_subindex"])

    def _mappable(self, entry: int, is_rpdo: bool) -> OdObject:
        index, sub, bits = unpack_mapping_entry(entry)
        obj = object_at(index, sub)
        allowed = _RPDO_MAPPABLE if is_rpdo else _TPDO_MAPPABLE
        if obj is None or obj.name not in allowed or bits != obj.bits:
            raise _SdoAbortError(SDO_ABORT["not_mappable"])
        if obj.name == "additional_position" and self.encoder is None:
            raise _SdoAbortError(SDO_ABORT["not_mappable"])
        return obj

    def _compile(self, pdo: _Pdo, is_rpdo: bool) -> PdoLayout:
        return PdoLayout(tuple(self._mappable(e, is_rpdo) for e in pdo.entries[:pdo.count]))

    # ------------------------------------------------------------------------------- SYNC, time

    def sync(self, t: float, theta: float, omega: float, joint_theta: float = 0.0) -> list[Frame]:
        """SYNC at time t with the shaft sampled at (theta, omega): latch set-points, sample, send TPDOs."""
        self.theta, self.omega, self.joint_theta = theta, omega, joint_theta
        if self.nmt is not NmtState.OPERATIONAL:
            return []
        for name, value in self._pending.items():
            self._apply_target(name, value)
        self._pending.clear()
        if self.mode == _CSP:
            ref = (self._clamped(self.target_position) - self.spec.zero_offset) * _TWO_PI / self.spec.counts_per_rev
            period = self.cycle_period_us * 1e-6
            self._ref_velocity = 0.0 if self._ref_prev is None else (ref - self._ref_prev) / period
            self._ref_prev = ref
            self._ref = ref
        out: list[Frame] = []
        for pdo in self._sync_tpdos:
            pdo.sync_counter += 1
            if pdo.sync_counter >= pdo.transmission:
                pdo.sync_counter = 0
                out.append((pdo.cob_id & 0x7FF, self._tpdo_data(pdo)))
                pdo.last_tx = t
        if self._event_tpdos:
            out += self._events(t)
        return out

    def poll(self, t: float) -> list[Frame]:
        """Timers: RPDO deadline monitoring, event timers of event-driven TPDOs, heartbeat."""
        out: list[Frame] = []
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

    def _events(self, t: float) -> list[Frame]:
        if self.nmt is not NmtState.OPERATIONAL:
            return []
        out: list[Frame] = []
        status = self.statusword
        for pdo in self._event_tpdos:
            changed = status != pdo.last_status and "statusword" in pdo.names
            due = pdo.event_timer > 0 and t - pdo.last_tx >= pdo.event_timer * 1e-3
            if (changed or due) and t - pdo.last_tx >= pdo.inhibit * 1e-4:
                out.append((pdo.cob_id & 0x7FF, self._tpdo_data(pdo)))
                pdo.last_tx = t
                pdo.last_status = status
        return out

    def _tpdo_data(self, pdo: _Pdo) -> bytes:
        assert pdo.layout is not None
        return pdo.layout.pack(*[get() for get in pdo.getters])

    def _counts(self, theta: float) -> int:
        s = self.spec
        c = s.zero_offset + math.floor(theta / _TWO_PI * s.counts_per_rev)
        return wrap_int32(c)

    def _joint_counts(self) -> int:
        if self.encoder is None:
            return 0
        return wrap_int32(self.encoder.to_counts(self.joint_theta))

    def _permille(self, torque: float) -> int:
        v = round(torque / self.spec.rated_torque * 1000.0)
        return max(-32768, min(32767, v))

    # ------------------------------------------------------------------------------------ faults

    def _emcy(self, code: int, register: int) -> list[Frame]:
        if self.nmt is NmtState.STOPPED:
            return []
        return [(emcy_cob_id(self.id), encode_emcy(code, register | _ERR_REG_GENERIC))]

    def _fault(self, code: int, register: int, t: float) -> list[Frame]:
        """Fault reaction (torque off at once) into Fault, with its EMCY."""
        self.error_code = code
        self.error_register = register | _ERR_REG_GENERIC
        self.state = DriveState.FAULT
        self.torque = 0.0
        self._integral = 0.0
        return self._emcy(code, register) + self._events(t)

    def inject_fault(self, code: int, t: float) -> list[Frame]:
        """Raise a fault as the drive's own monitoring would (e.g. 0x2310 over-current)."""
        register = _ERR_REG_CURRENT if code & 0xF000 == 0x2000 else 0
        return self._fault(code, register, t)

    # ------------------------------------------------------------------------------------ torque

    def motor_torque(self, theta: float, omega: float, h: float) -> float:
        """Shaft torque for the next ``h`` s, N m, given the shaft angle and speed now."""
        s = self.spec
        state = self.state
        if state is DriveState.OPERATION_ENABLED:
            if self.mode == _CST:
                tau = self.target_torque * 1e-3 * s.rated_torque
            elif self.mode == _CSP:
                if self._ref_prev is None:          # no set-point latched since enabling: hold here
                    self._ref = self._ref_prev = theta
                    self._ref_velocity = 0.0
                tau = self._servo(self._ref, self._ref_velocity, theta, omega, h)
            else:
                tau = 0.0
        elif state is DriveState.QUICK_STOP_ACTIVE and 5 <= self.quick_stop_option <= 8:
            tau = self._servo(self._hold, 0.0, theta, omega, h, self.hold_gains)
        else:
            tau = 0.0
        if self.position_limit_min != self.position_limit_max and state is DriveState.OPERATION_ENABLED:
            counts = self._counts(theta)
            if counts >= self.position_limit_max:       # software position limit: held at it, never pushed out
                tau = min(tau, self._servo(self._shaft(self.position_limit_max), 0.0, theta, omega, h,
                                           self.hold_gains))
            elif counts <= self.position_limit_min:
                tau = max(tau, self._servo(self._shaft(self.position_limit_min), 0.0, theta, omega, h,
                                           self.hold_gains))
        cap = self.max_torque * 1e-3 * s.rated_torque
        if omega != 0.0:
            cap = min(cap, s.power_max / abs(omega))
        tau = max(-cap, min(cap, tau))
        speed_cap = self.max_motor_speed * _TWO_PI / 60.0
        if abs(omega) >= speed_cap and tau * omega > 0.0:
            tau = 0.0
        self.torque = tau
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


class _SdoAbortError(Exception):
    def __init__(self, code: int) -> None:
        super().__init__(f"SDO abort 0x{code:08X}")
        self.code = code


def _int_of(data: bytes, size: int, signed: bool) -> int:
    if len(data) != size:
        raise _SdoAbortError(SDO_ABORT["length"])
    return int.from_bytes(data, "little", signed=signed)
