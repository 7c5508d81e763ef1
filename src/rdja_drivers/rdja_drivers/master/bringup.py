"""Bring-up by SDO: the device checks, the PDO mapping, the modes and limits, the heartbeats of every drive,
following the drive's dictionary.

:meth:`BringUp.configure`, per drive of the hardware file:

1. NMT enter pre-operational; SDO reads of 0x1000 (must be a CiA 402 drive), 0x6502 (the hardware's mode
   must be supported, and CSP for a ``hold: csp`` drive, homing for one with a homing method) and 0x6076
   (the rated torque must match the hardware file, it scales every torque);
2. SDO writes of the compact PDO mapping: RPDO1 (synchronous) = the target (0x6071 target torque, 2 bytes,
   or 0x607A target position, 4 bytes), with the ``rpdo_timeout`` deadline monitoring in sub 5; RPDO2
   (asynchronous, sent only when it changes) = the controlword; TPDO1 (on every SYNC) and the optional
   event-driven TPDO2 (inhibit time sub 3, event timer sub 5) as the hardware file maps them; every other
   PDO invalid;
3. 0x6060 modes of operation, read back on 0x6061 (an error naming the drive and both values), 0x6072 max
   torque, 0x6080 max motor speed (the motor's limits), 0x605A quick stop option 6 (stay in quick stop
   active; a drive that fixes it must have 5..8), 0x607D the software position limits (the soft URDF
   limits; on a drive that homes, written once it has homed), 0x1006 the SYNC period;
4. the heartbeats: 0x1017 the drive's producer time, 0x1016 sub 1 its consumer of the master's heartbeat
   (:mod:`rdja_drivers.master.heartbeat`), both 0 with ``heartbeat_period`` 0;
5. NMT start.

**Following the dictionary.** Only CiA 301's mandatory PDO sub-indices (1 COB-ID, 2 transmission type)
are written unconditionally; an RPDO's inhibit time (CiA 301 defines none) is never written. The optional
entries (RPDO1's deadline, TPDO2's inhibit time and event timer, 0x607D, 0x1006, 0x1016, 0x1017) are
written where the drive has them: where its EDS/DCF (the drive entry's ``eds``) lists them, or, without
one, where the drive does not refuse them with "sub-index does not exist" (0x06090011) or "object does not
exist" (0x06020000). What a drive lacks is reported once as a warning naming the entry and what is lost
without it (no RPDO deadline: the drive does not stop by itself when the master falls silent; no 0x607D:
the master's own soft limits alone guard the joint in torque mode, where CiA 402 defines 0x607D only for
the position modes anyway; ...). The master does not rely on 0x607D in torque mode: it cuts torques at the
soft limits and stops before the hard ones itself (:mod:`rdja_drivers.safety.joint_limits`).

The drives are then stepped through the CiA 402 state machine by the cycle (:mod:`rdja_drivers.master.steps`).
"""

from __future__ import annotations

import canopen

from rdja_drivers.eds import DriveEntries, drive_entries
from rdja_drivers.hardware import HardwareSpec
from rdja_drivers.master.bus import MasterError
from rdja_drivers.master.clock import SyncClock
from rdja_drivers.master.drive import Drive
from rdja_drivers.master.heartbeat import MASTER_NODE_ID, Heartbeats
from rdja_drivers.master.report import Reporter
from rdja_drivers.master.sdo_client import DriveRefusedError, SdoClient
from rdja_drivers.master.timing import MasterTiming
from rdja_drivers.nmt import NMT_ENTER_PREOPERATIONAL, NMT_START
from rdja_drivers.object_dictionary import OBJECTS
from rdja_drivers.pdo import PdoLayout, mapping_entry, rpdo_cob_id, tpdo_cob_id

__all__ = ["BringUp"]

_INVALID = 0x80000000
#: Abort codes of an entry the drive does not have (CiA 301): sub-index, object.
_ABSENT = {0x06090011: "sub-index does not exist", 0x06020000: "object does not exist"}
_READ_ONLY = 0x06010002
#: 0x605A option codes that stay in quick stop active (CiA 402), which every hold needs.
_STAYS = range(5, 9)


class BringUp:
    """The SDO configuration of the drives of ``hw`` (see the module)."""

    def __init__(self, hw: HardwareSpec, sync_period: float, position_limits: dict[str, tuple[float, float]],
                 sdo: SdoClient, timing: MasterTiming, heartbeats: Heartbeats, clock: SyncClock,
                 reporter: Reporter) -> None:
        self.hw = hw
        self.sync_period = sync_period
        self.position_limits = position_limits     # actuator name -> (lower, upper) rad, the soft limits
        self.sdo = sdo
        self.timing = timing
        self._heartbeats = heartbeats
        self._clock = clock
        self._reporter = reporter
        self._entries: dict[str, DriveEntries | None] = {
            d.name: (drive_entries(d.eds) if d.eds is not None else None) for d in hw.drives}
        self._warned: set[str] = set()             # what is lost without an entry: said once per master

    @property
    def sdo_timeout(self) -> float:
        return self.sdo.timeout

    def configure(self, drives: list[Drive]) -> None:
        """Configure every drive (pre-operational, checks, mapping, modes, limits, heartbeats), then NMT start
        them all."""
        for d in drives:
            _node(d).nmt.send_command(NMT_ENTER_PREOPERATIONAL)
        for i, d in enumerate(drives):
            self._configure(i, d)
        for d in drives:
            _node(d).nmt.send_command(NMT_START)

    def _configure(self, i: int, d: Drive) -> None:
        s, sdo = d.spec, self.sdo
        self._check_device(d)
        self._optional(d, "heartbeat consumer", 0x1016, 1, 0, "I", "")   # no stale watch of a master while configured
        self._map_pdos(d)
        sdo.switch_mode(d, self.hw.mode_code, self.timing.state_timeout)
        sdo.write(d, "max_torque", s.max_torque_permille)
        sdo.write(d, "max_motor_speed", s.max_motor_speed_rpm)
        self._quick_stop_option(d)
        if s.homing is None:
            self.write_position_limits(d)
        self._optional(d, "communication cycle period", 0x1006, 0, round(self.sync_period * 1e6), "I",
                       "the drive does not know the SYNC period (its interpolation assumes its own)")
        self._heartbeat(i, d)

    # ------------------------------------------------------------------------------ optional entries

    def _optional(self, d: Drive, what: str, index: int, sub: int, value: int, fmt: str, lost: str) -> bool:
        """Write an optional entry where the drive has it; whether it was written (else: ``lost``, said once)."""
        entries = self._entries.get(d.spec.name)
        where = f"0x{index:04X}:{sub} ({what})"
        if entries is not None and not entries.has(index, sub):
            self._lost(d, f"its EDS {entries.source} lists no {where}", lost)
            return False
        try:
            self.sdo.write_entry(d, what, index, sub, value, fmt)
        except DriveRefusedError as exc:
            if exc.code not in _ABSENT:
                raise
            self._lost(d, f"it has no {where} (SDO abort 0x{exc.code:08X}: {_ABSENT[exc.code]})", lost)
            return False
        return True

    def _lost(self, d: Drive, why: str, lost: str) -> None:
        text = f"{d.map.label}: {why}" + (f": {lost}" if lost else "")
        if lost and text not in self._warned:
            self._warned.add(text)
            self._reporter.emit("warn", text)

    def warn_once(self, text: str) -> None:
        """A note of the configuration (the EDS check's), reported once."""
        if text not in self._warned:
            self._warned.add(text)
            self._reporter.emit("warn", text)

    def _quick_stop_option(self, d: Drive) -> None:
        """0x605A = 6 (stay in quick stop active); a drive that fixes it (read-only) must have 5..8."""
        try:
            self.sdo.write(d, "quick_stop_option", 6)
            return
        except DriveRefusedError as exc:
            if exc.code != _READ_ONLY and exc.code not in _ABSENT:
                raise
            refused = exc
        try:
            value = self.sdo.read(d, "quick_stop_option")
        except DriveRefusedError:
            raise MasterError(f"{d.map.label} refused 0x605A quick stop option code = 6 ({refused}) and has none "
                              "to read: the hold needs a drive that stays in quick stop active (option codes 5..8)"
                              ) from None
        if value not in _STAYS:
            raise MasterError(f"{d.map.label} has 0x605A quick stop option code {value}, fixed: the hold needs one "
                              "that stays in quick stop active (5..8)")

    def write_position_limits(self, d: Drive) -> None:
        """0x607D, the drive's software position limits: the actuator's soft limits, where the drive has them."""
        lim = self.position_limits.get(d.spec.name)
        if lim is None:
            return
        s = d.spec
        ends = sorted((s.to_counts(lim[0]), s.to_counts(lim[1])))   # (direction -1 swaps them)
        lost = ("the drive has no software position limits: in torque mode the master's soft limits and hard-limit "
                "stop guard the joint (0x607D is defined for the position modes only), in its CSP hold nothing "
                "clamps the target in the drive")
        lo, hi = OBJECTS["position_limit_min"], OBJECTS["position_limit_max"]
        if self._optional(d, "software position limit min", lo.index, lo.subindex, ends[0], lo.fmt, lost):
            self._optional(d, "software position limit max", hi.index, hi.subindex, ends[1], hi.fmt, lost)

    def _heartbeat(self, i: int, d: Drive) -> None:
        """0x1017 = heartbeat_period (the master watches it), 0x1016 sub 1 = the master's heartbeat x factor."""
        t = self.timing
        period = t.heartbeat_period
        now = self._clock.now()
        if period <= 0.0:
            self._optional(d, "producer heartbeat time", 0x1017, 0, 0, "H", "")
            self._heartbeats.watch(i, False, now)
            return
        produces = self._optional(
            d, "producer heartbeat time", 0x1017, 0, max(1, round(period * 1000.0)), "H",
            "no heartbeat from the drive: the master finds it silent only by its missing TPDOs (not in "
            "pre-operational, not before its first one)")
        self._heartbeats.watch(i, produces, now)
        consumer = (MASTER_NODE_ID << 16) | min(0xFFFF, max(1, round(t.heartbeat_timeout * 1000.0)))
        self._optional(d, "consumer heartbeat time", 0x1016, 1, consumer, "I",
                       "the drive does not watch the master's heartbeat: when the master dies it stops by itself "
                       "only by its RPDO deadline monitoring, if it has one")

    def release(self, drives: list[Drive]) -> None:
        """Shutting down: the drives stop watching the master's heartbeat (0x1016 sub 1 = 0), so that a master
        that stops on purpose does not fault them; failures are not reported (the bus may be gone)."""
        if self.timing.heartbeat_period <= 0.0:
            return
        for d in drives:
            entries = self._entries.get(d.spec.name)
            if d.node is None or (entries is not None and not entries.has(0x1016, 1)):
                continue
            try:
                self.sdo.write_entry(d, "consumer heartbeat time", 0x1016, 1, 0, "I")
            except MasterError:
                continue

    # ---------------------------------------------------------------------------- PDO mapping

    def _map_pdo(self, d: Drive, comm: int, mapping: int, cob: int, layout: PdoLayout, transmission: int,
                 event_timer_ms: int = 0, inhibit: int = 0, lost: tuple[str, str] = ("", "")) -> None:
        """CiA 301 order: invalidate, clear the mapping, write entries and count, parameters, validate. The
        inhibit time (sub 3) and event timer (sub 5) only where set and the drive has them (``lost``: what a
        drive without each loses)."""
        what = f"PDO 0x{comm:04X}"
        write = self.sdo.write_entry
        write(d, what, comm, 1, cob | _INVALID, "I")
        write(d, what, mapping, 0, 0, "B")
        for i, obj in enumerate(layout.objects, start=1):
            write(d, what, mapping, i, mapping_entry(obj), "I")
        write(d, what, mapping, 0, len(layout.objects), "B")
        write(d, what, comm, 2, transmission, "B")
        if inhibit:
            self._optional(d, f"{what} inhibit time", comm, 3, inhibit, "H", lost[0])
        if event_timer_ms:
            self._optional(d, f"{what} event timer", comm, 5, event_timer_ms, "H", lost[1])
        write(d, what, comm, 1, cob, "I")

    def _map_pdos(self, d: Drive) -> None:
        """The compact mapping: RPDO1 target, RPDO2 controlword, TPDO1 (and TPDO2); every other PDO invalid."""
        hw, s, nid, m = self.hw, d.spec, d.spec.node_id, d.map
        write = self.sdo.write_entry
        for n in (1, 2, 3, 4):
            write(d, "RPDO", 0x1400 + n - 1, 1, rpdo_cob_id(n, nid) | _INVALID, "I")
            write(d, "TPDO", 0x1800 + n - 1, 1, tpdo_cob_id(n, nid) | _INVALID, "I")
        timeout_ms = max(1, round(hw.rpdo_timeout * 1000.0))
        self._map_pdo(d, 0x1400, 0x1600, rpdo_cob_id(1, nid), m.rpdo1, 1, timeout_ms, lost=(
            "", f"no RPDO deadline monitoring (rpdo_timeout {hw.rpdo_timeout:g} s): the drive does not stop by itself "
                "when the master falls silent, unless it watches the master's heartbeat (0x1016)"))
        self._map_pdo(d, 0x1401, 0x1601, rpdo_cob_id(2, nid), PdoLayout((OBJECTS["controlword"],)), 255)
        self._map_pdo(d, 0x1800, 0x1A00, tpdo_cob_id(1, nid), m.tpdo1, 1)
        if m.tpdo2 is not None:
            self._map_pdo(d, 0x1801, 0x1A01, tpdo_cob_id(2, nid), m.tpdo2, 255,
                          round(s.tpdo2_event_timer * 1000.0), inhibit=10, lost=(
                              "TPDO2 is sent on every change of the statusword, unthrottled (no inhibit time)",
                              "TPDO2 comes only on a change of the statusword, not every tpdo2_event_timer"))

    def _check_device(self, d: Drive) -> None:
        """0x1000 a CiA 402 drive, 0x6502 supporting the modes it is run in, 0x6076 the hardware file's rated
        torque."""
        hw, s, sdo = self.hw, d.spec, self.sdo
        device = sdo.read(d, "device_type")
        if device & 0xFFFF != 402:
            raise MasterError(f"drive {s.name} (node {s.node_id}) is not a CiA 402 drive: device type "
                              f"0x{device:08X}")
        modes = sdo.read(d, "supported_modes")
        bit = 7 if hw.mode == "csp" else 9
        if not modes >> bit & 1:
            raise MasterError(f"drive {s.name} (node {s.node_id}) does not support {hw.mode} (0x6502 = "
                              f"0x{modes:08X})")
        if s.hold == "csp" and hw.mode == "cst" and not modes >> 7 & 1:
            raise MasterError(f"drive {s.name} (node {s.node_id}) does not support cyclic synchronous position "
                              f"(0x6502 = 0x{modes:08X}, bit 7), which its hold needs (hold: csp); if its manual "
                              "says it holds its position in quick stop active, give it hold: quick_stop")
        if s.homing is not None and not modes >> 5 & 1:
            raise MasterError(f"drive {s.name} (node {s.node_id}) does not support homing mode (0x6502 = "
                              f"0x{modes:08X}, bit 5), which its homing method {s.homing.method} needs")
        rated_mNm = sdo.read(d, "rated_torque")
        if abs(rated_mNm - s.rated_torque * 1000.0) > 1.0:
            raise MasterError(f"drive {s.name} (node {s.node_id}) has rated torque 0x6076 = {rated_mNm} mN m; the "
                              f"hardware file {hw.source} says {s.rated_torque * 1000.0:g} mN m")


def _node(d: Drive) -> canopen.RemoteNode:
    """The drive's canopen node (attached when the bus was opened)."""
    if d.node is None:
        raise MasterError(f"{d.map.label} has no canopen node: the bus is not open")
    return d.node
