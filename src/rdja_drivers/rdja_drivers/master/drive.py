"""One drive as the master sees it: its PDO mapping, what it reported, its decoded state and what it is sent.

A :class:`Drive` owns its run-time state and is its only writer. Bytes go in and SI values or frames come
out, with no bus and no thread of its own (python-canopen's ``RemoteNode`` keeps its PDO, SDO and EMCY
state the same way):

* :meth:`Drive.on_tpdo1` pairs a TPDO1 with the SYNC it sampled: each drive answers every SYNC with one
  TPDO1 in order, so the n-th TPDO1 since the cycle started belongs to the n-th SYNC, and one that comes
  late (after the next SYNC) still counts for the SYNC it sampled;
* :meth:`Drive.decode` turns the TPDO1 of a SYNC into actuator-side SI values (counts past the int32
  roll-over, gear ratio, encoder resolution, direction; velocities differentiated over the interval
  between the SYNCs the two samples were taken on; torques in thousandths of rated torque x N) and keeps
  them by SYNC index to assemble every drive's values of one SYNC; :meth:`Drive.on_tpdo2` and
  :meth:`Drive.on_emcy` decode the event-driven frames;
* :meth:`Drive.write_controlword` sends the controlword that steps it towards the CiA 402 state it is
  given (:class:`~rdja_drivers.master.states.DriveStates` owns every drive's target);
  :meth:`Drive.write_setpoint` packs its set-point after the limits (:mod:`rdja_drivers.limits`) into
  its RPDO1 and sends it.

What the master must act on (the drive entered Fault, sent an EMCY, stopped answering, or a frame was
malformed) is **returned** as a :class:`DriveEvent`; a drive never stops anything itself.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import can
import canopen

from rdja_drivers.cia402 import (
    CW_DISABLE_VOLTAGE,
    CW_ENABLE_OPERATION,
    CW_FAULT_RESET,
    DriveState,
    controlword_towards,
    decode_statusword,
)
from rdja_drivers.cia402 import STATE_OF_LOW_BITS as _STATE_OF
from rdja_drivers.emcy import EmcyRecord, decode_emcy
from rdja_drivers.frame import Frame, FrameError
from rdja_drivers.hardware import DriveSpec, HardwareSpec, JointEncoderSpec
from rdja_drivers.limits import limit_setpoint, limit_torque
from rdja_drivers.master.clock import SyncClock
from rdja_drivers.object_dictionary import wrap_int32
from rdja_drivers.pdo import PdoLayout, rpdo_cob_id

_FAULT = DriveState.FAULT
_REACTION = DriveState.FAULT_REACTION_ACTIVE

__all__ = ["EMCY", "FAULT", "HISTORY", "LOST", "MALFORMED", "NOTICE", "Drive", "DriveEvent", "DriveMapping",
           "JointTrack", "extended"]

#: Decoded samples kept per drive to assemble every drive's values of one SYNC.
HISTORY = 64
#: Cycles before an unanswered controlword is sent again.
CW_REPEAT = 10

#: The kinds of :class:`DriveEvent`.
FAULT = "fault"            # the drive entered Fault reaction active or Fault: a fault stop, the drive powered off
EMCY = "emcy"              # the drive sent an emergency: a fault stop, the drive powered off
LOST = "lost"              # no TPDO1 for the drive's lost cycles: a fault stop
MALFORMED = "malformed"    # a frame of the drive could not be decoded (counted, the last error)
NOTICE = "notice"          # an EMCY with error code 0 (error reset): for the log

#: One decoded SYNC of a drive: (SYNC index, position rad, velocity rad/s, effort N m, joint position rad,
#: joint velocity rad/s).
HistoryRow = tuple[int, float, float, float, float, float]


@dataclass(frozen=True)
class DriveEvent:
    """What decoding a frame of a drive found that the master must act on."""

    kind: str                       # FAULT, EMCY, LOST, MALFORMED or NOTICE
    text: str
    emcy: EmcyRecord | None = None  # the emergency of an EMCY event (of a FAULT: the one that came with it)
    detail: str = ""                # FAULT: the state and statusword it was found by


def extended(counts: int, last_raw: int | None, raw: int) -> int:
    """Counts of an int32 position reading extended past its roll-over: ``counts`` moved by the signed
    change from ``last_raw`` to ``raw`` (``raw`` itself for the first reading)."""
    return raw if last_raw is None else counts + wrap_int32(raw - last_raw)


@dataclass(frozen=True)
class DriveMapping:
    """What does not change while the master runs: the PDO layouts and their field positions, the frames
    it sends (their data is packed in place), and the figures of its limits."""

    label: str                   # "drive <name> (node <id>)", as the events name it
    rpdo1: PdoLayout
    tpdo1: PdoLayout
    tpdo2: PdoLayout | None
    msg_rpdo1: can.Message
    msg_rpdo2: can.Message
    i_position: int              # index of position_actual in tpdo1
    i_status1: int | None        # index of the statusword in tpdo1
    i_status2: int | None        # ... in tpdo2
    i_torque1: int | None
    i_torque2: int | None
    i_additional: int | None
    lost_cycles: int             # SYNCs without a TPDO1 after which the drive is lost
    csp: bool                    # position set-points (CSP), else torques (CST)
    period: float                # s, the SYNC period (the set-point profile's step)
    speed_fraction: float        # CSP: the set-points' speed limit, a fraction of the hard one


def mapping_of(hw: HardwareSpec, spec: DriveSpec, lost_cycles: int, speed_fraction: float,
               period: float) -> DriveMapping:
    """The mapping of drive ``spec`` of ``hw``."""
    rpdo1 = PdoLayout(spec.rpdo1)
    tpdo1 = PdoLayout(spec.tpdo1)
    tpdo2 = PdoLayout(spec.tpdo2) if spec.tpdo2 else None

    def at(layout: PdoLayout | None, name: str) -> int | None:
        return layout.names.index(name) if layout is not None and name in layout.names else None

    return DriveMapping(
        label=f"drive {spec.name} (node {spec.node_id})", rpdo1=rpdo1, tpdo1=tpdo1, tpdo2=tpdo2,
        msg_rpdo1=Frame(arbitration_id=rpdo_cob_id(1, spec.node_id), data=bytes(rpdo1.size), is_extended_id=False),
        msg_rpdo2=Frame(arbitration_id=rpdo_cob_id(2, spec.node_id), data=bytes(2), is_extended_id=False),
        i_position=tpdo1.names.index("position_actual"), i_status1=at(tpdo1, "statusword"),
        i_status2=at(tpdo2, "statusword"), i_torque1=at(tpdo1, "torque_actual"), i_torque2=at(tpdo2, "torque_actual"),
        i_additional=at(tpdo1, "additional_position"), lost_cycles=lost_cycles, csp=hw.mode == "csp",
        period=period, speed_fraction=speed_fraction)


class JointTrack:
    """The joint encoder a drive reads (0x60E4, the arm's): its counts past the roll-over and its SI values."""

    def __init__(self, encoder: JointEncoderSpec) -> None:
        self.encoder = encoder
        self.reset()

    def reset(self) -> None:
        """A new bring-up: no reading yet."""
        self.counts = 0
        self.raw: int | None = None
        self.position = 0.0          # rad
        self.velocity = 0.0          # rad/s

    def decode(self, raw: int, dt: float) -> None:
        """A reading ``raw`` taken ``dt`` s after the one before (0: no velocity)."""
        counts = self.counts = extended(self.counts, self.raw, raw)
        self.raw = raw
        position = self.encoder.to_angle(counts)
        self.velocity = (position - self.position) / dt if dt > 0.0 else 0.0
        self.position = position


class Drive:
    """One drive's run-time state on the master's side (see the module); ``node`` is its canopen node (SDO,
    NMT), attached at each bring-up."""

    def __init__(self, hw: HardwareSpec, spec: DriveSpec, *, lost_cycles: int, speed_fraction: float = 1.0,
                 period: float = 0.001) -> None:
        self.spec = spec
        self.map = mapping_of(hw, spec, lost_cycles, speed_fraction, period)
        self.node: canopen.RemoteNode | None = None
        encoder = next((e for e in hw.joint_encoders if e.drive == spec.name), None)
        self.joint = JointTrack(encoder) if encoder is not None else None
        self.attach(None)

    def attach(self, node: canopen.RemoteNode | None) -> None:
        """A new bring-up (a new canopen node on the bus): everything the drive reported is forgotten."""
        self.node = node
        if self.joint is not None:
            self.joint.reset()
        # reported
        self.state: DriveState | None = None
        self.statusword = 0
        self.emcy: EmcyRecord | None = None
        self.emcy_count = 0
        self.fault_emcy: EmcyRecord | None = None   # an EMCY since the drive last left its fault states
        # the TPDO1s paired with their SYNCs
        self.data1 = b""
        self.data1_index = -1        # SYNC index the last TPDO1 sampled
        self.decoded_index = -1      # SYNC index of the last decoded sample
        self.rx_count = 0            # TPDO1s since the cycle started
        self.base = 0                # SYNC index before the cycle's first SYNC
        # decoded
        self.history: list[HistoryRow | None] = [None] * HISTORY
        self.counts = 0              # unwrapped motor counts
        self.raw: int | None = None
        self.position = 0.0          # rad, actuator side
        self.velocity = 0.0          # rad/s
        self.effort = 0.0            # N m
        self.sampled = False
        self.missing = 0             # SYNCs in a row without a TPDO1
        self.missing_total = 0
        # sent
        self.last_cw: int | None = None
        self.cw_age = 0
        #: The operation mode specific bits (4-6) of enable operation (homing: bit 4 starts it); 0: none.
        self.op_bits = 0
        #: A held drive told to enable: a command's set-point has gone out with a SYNC (latched), so enable
        #: operation may follow (it acts at once, and the drive then applies its latched target torque).
        self.armed = False
        self.sent = 0.0              # last set-point sent (CSP, rad) or torque (CST, N m)
        self.hold = 0.0              # CSP: where to hold when the command is stale
        self.sent_velocity = 0.0     # CSP: speed of the set-points sent, rad/s (the profile's state)

    # ------------------------------------------------------------------------------------ receive

    def start_pairing(self, index: int) -> None:
        """A cycle starts after SYNC ``index``: the next TPDO1 answers the next SYNC."""
        self.rx_count = 0
        self.base = index
        self.data1_index = self.decoded_index = -1

    def on_tpdo1(self, data: bytearray, current: int, max_lag: int) -> bool:
        """A TPDO1 while SYNC ``current`` is the latest: kept with the SYNC it sampled (more TPDOs than
        SYNCs, or one more than ``max_lag`` behind, pairs it with the latest); whether it is of ``current``."""
        rx = self.rx_count = self.rx_count + 1
        j = self.base + rx
        if j > current or j < current - max_lag:       # more TPDOs than SYNCs, or SYNCs skipped
            self.base = current - rx
            j = current
        self.data1 = bytes(data)
        self.data1_index = j
        return j == current

    def on_tpdo2(self, data: bytearray) -> DriveEvent | None:
        """The event-driven TPDO2 (statusword, torque)."""
        m = self.map
        layout = m.tpdo2
        assert layout is not None
        try:
            v = layout.unpack(data)
        except FrameError as exc:
            return DriveEvent(MALFORMED, f"{self.spec.name}: {exc}")
        if m.i_torque2 is not None:
            self.effort = self.spec.to_torque(v[m.i_torque2])
        if m.i_status2 is not None:
            return self._status(v[m.i_status2])
        return None

    def on_emcy(self, data: bytearray) -> DriveEvent | None:
        """An EMCY frame: an emergency (error code 0 is an error reset: a notice)."""
        try:
            rec = decode_emcy(data)
        except FrameError as exc:
            return DriveEvent(MALFORMED, f"{self.spec.name}: {exc}")
        if rec.code == 0:
            return DriveEvent(NOTICE, f"drive {self.spec.name}: {rec}")
        self.emcy = self.fault_emcy = rec
        self.emcy_count += 1
        return DriveEvent(EMCY, f"{self.map.label} sent {rec}", rec)

    def _status(self, sw: int) -> DriveEvent | None:
        """A statusword: the drive's state; entering its fault path (Fault reaction active or Fault, from any
        other state it was seen in, with or without an EMCY) is an event."""
        state = decode_statusword(sw)
        before = self.state
        self.statusword = sw
        self.state = state
        if state is _FAULT or state is _REACTION:
            if before is not None and before is not _FAULT and before is not _REACTION:
                emcy = self.fault_emcy
                why = f": {self.emcy}" if self.emcy is not None else ""
                return DriveEvent(FAULT, f"{self.map.label} faulted{why}", emcy,
                                  f"{state} (statusword 0x{sw:04X})")
        elif before is _FAULT or before is _REACTION:
            self.fault_emcy = None                # the fault is over (reset): a next one comes with its own
        return None

    def decode(self, clock: SyncClock) -> DriveEvent | None:
        """Decode the TPDO1 not decoded yet into the SI state and its history row (a missing one is counted;
        after ``lost_cycles`` of them the drive is lost). (Once a SYNC per drive: the spec's conversions,
        the int32 roll-over and an unchanged statusword are written out.)"""
        j = self.data1_index
        prev = self.decoded_index
        data = self.data1
        m = self.map
        if j <= prev or not data:
            missing = self.missing = self.missing + 1
            self.missing_total += 1
            if missing == m.lost_cycles and self.sampled:
                return DriveEvent(LOST, f"{m.label} stopped answering: no TPDO1 for {m.lost_cycles} SYNCs")
            return None
        layout = m.tpdo1
        if len(data) == layout.size:
            v = layout.codec.unpack(data)
        else:
            try:
                v = layout.unpack(data)         # (raises the FrameError saying why)
            except FrameError as exc:
                return DriveEvent(MALFORMED, f"{self.spec.name}: {exc}")
        self.missing = 0
        ring = clock.RING
        if not self.sampled or prev < 0 or j - prev >= ring:
            dt = 0.0
        elif clock.lockstep:
            dt = (j - prev) * clock.period
        else:
            perf = clock.perf
            dt = perf[j % ring] - perf[prev % ring]
        self.decoded_index = j
        s = self.spec
        raw = v[m.i_position]
        last = self.raw
        # extended(self.counts, last, raw): the counts past the int32 roll-over
        counts = self.counts = (raw if last is None else
                                self.counts + (((raw - last + 0x80000000) & 0xFFFFFFFF) - 0x80000000))
        self.raw = raw
        pos = s.direction * (counts - s.zero_offset) * s.rad_per_count         # s.to_position(counts)
        velocity = self.velocity = (pos - self.position) / dt if dt > 0.0 else 0.0
        self.position = pos
        event = None
        i = m.i_status1
        if i is not None:
            sw = v[i]
            if sw != self.statusword or _STATE_OF[sw & 0x6F] is not self.state:    # (unchanged: nothing to do)
                event = self._status(sw)
        i = m.i_torque1
        if i is not None:
            self.effort = s.direction * v[i] * s.torque_unit                     # s.to_torque
        joint = self.joint
        if joint is not None and m.i_additional is not None:
            joint.decode(v[m.i_additional], dt)
            self.history[j % HISTORY] = (j, pos, velocity, self.effort, joint.position, joint.velocity)
        else:
            self.history[j % HISTORY] = (j, pos, velocity, self.effort, 0.0, 0.0)
        self.sampled = True
        return event

    def row(self, index: int) -> HistoryRow:
        """The decoded values of SYNC ``index`` (the latest values when that SYNC is no longer kept)."""
        e = self.history[index % HISTORY]
        if e is not None and e[0] == index:
            return e
        joint = self.joint
        if joint is None:
            return (index, self.position, self.velocity, self.effort, 0.0, 0.0)
        return (index, self.position, self.velocity, self.effort, joint.position, joint.velocity)

    # --------------------------------------------------------------------------------------- send

    def reached(self, target: DriveState) -> bool:
        """Whether the drive is where ``target`` says (a faulted drive counts as off)."""
        if target is DriveState.READY_TO_SWITCH_ON or target is DriveState.SWITCH_ON_DISABLED:
            return self.state is target or self.state is DriveState.FAULT
        return self.state is target

    def retarget(self) -> None:
        """A new target (an enable): an unanswered controlword is repeated ``CW_REPEAT`` cycles from now."""
        self.cw_age = 0

    def write_controlword(self, target: DriveState, send: Callable[[can.Message], bool]) -> None:
        """Send (RPDO2, event-driven) the controlword that steps the drive towards ``target``, again when it
        is unanswered for ``CW_REPEAT`` cycles. A held drive (quick stop active) is told to enable operation
        only once a command's set-point has gone out with a SYNC before (``armed``): enable operation acts
        on receipt, and the drive then applies the target it latched last, which during the hold was zero
        torque (in the composed loop on a loaded host, zero torque for the 10 ms to the next SYNC let a held
        1 N m sag the output 4 mrad at the take-over)."""
        state = self.state
        last = self.last_cw
        bits = self.op_bits
        if state is DriveState.OPERATION_ENABLED and target is state and last == CW_ENABLE_OPERATION | bits:
            self.cw_age += 1                  # enabled and told so: what the general case below does
            return
        if state is DriveState.QUICK_STOP_ACTIVE and target is DriveState.OPERATION_ENABLED and not self.armed:
            return                            # this cycle's set-point first (see above)
        cw = None if state is None else controlword_towards(state, target)
        if cw is None:
            return
        if bits and cw == CW_ENABLE_OPERATION:
            cw |= bits
        reached = self.reached(target)
        if last is None and reached:
            return                            # nothing to ask (a drive already where it should be)
        repeat = self.cw_age >= CW_REPEAT and not reached
        if repeat and cw == CW_FAULT_RESET == last:
            cw = CW_DISABLE_VOLTAGE           # the fault reset acts on a rising edge of bit 7: drop it first
        if cw != last or repeat:
            msg = self.map.msg_rpdo2
            msg.data[0] = cw & 0xFF
            msg.data[1] = (cw >> 8) & 0xFF
            send(msg)
            self.last_cw = cw
            self.cw_age = 0
        else:
            self.cw_age += 1

    def set_op_bits(self, bits: int) -> None:
        """The operation mode specific bits (4-6) enable operation carries from now on (homing: 0x10 starts it)."""
        self.op_bits = bits & 0x70

    def arm(self, on: bool = True) -> None:
        """The drive's target is set already (the CSP hold's 0x607A, by SDO): enable operation may follow at once
        (``on``); or (False) not before a command's set-point has gone out with a SYNC."""
        self.armed = on

    def write_setpoint(self, value: float | None, target: DriveState, send: Callable[[can.Message], bool]) -> bool:
        """Pack the set-point ``value`` (N m or rad; None: zero torque, or hold) into the RPDO1 after the
        limits and send it; whether a limit cut it. A set-point sent towards operation enabled arms the
        drive's enable (see :meth:`write_controlword`)."""
        m = self.map
        s = self.spec
        msg = m.msg_rpdo1
        if m.csp:
            if self.state is not DriveState.OPERATION_ENABLED or not self.sampled:
                self.sent = self.hold = self.position       # follow the motor while it is not driven
                self.sent_velocity = 0.0
                aim = self.position
            elif value is not None:
                aim = value
                self.hold = self.position
            else:
                aim = self.hold
            sent, self.sent_velocity, cut = limit_setpoint(s, aim, self.sent, m.period, m.speed_fraction,
                                                           self.sent_velocity)
            self.sent = sent
            m.rpdo1.codec.pack_into(msg.data, 0, wrap_int32(s.to_counts(sent)))
        else:
            sent, cut = limit_torque(s, value if value is not None else 0.0, self.velocity, self.position)
            self.sent = sent
            v = round(s.direction * sent / s.torque_unit)       # s.to_permille(sent), written out
            mx = s.max_torque_permille
            m.rpdo1.codec.pack_into(msg.data, 0, -mx if v < -mx else (mx if v > mx else v))
        enabled = target is DriveState.OPERATION_ENABLED
        if send(msg) and value is not None and enabled:
            self.armed = True                 # latched at this SYNC: enable operation may follow
        elif not enabled:
            self.armed = False
        return cut
