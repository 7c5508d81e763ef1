"""Bring-up by SDO (device checks, PDO mapping, limits) and the CiA 402 state steps.

:meth:`BringUp._configure_drives`, per drive of the hardware file:

1. NMT enter pre-operational; SDO reads of 0x1000 (must be a CiA 402 drive), 0x6502 (the mode must be
   supported) and 0x6076 (the rated torque must match the hardware file, it scales every torque);
2. SDO writes of the compact PDO mapping: RPDO1 (synchronous, with the ``rpdo_timeout`` deadline
   monitoring in sub 5) = the target (0x6071 target torque, 2 bytes, or 0x607A target position, 4 bytes);
   RPDO2 (asynchronous, sent only when it changes) = the controlword; TPDO1 (on every SYNC) and the
   optional event-driven TPDO2 as the hardware file maps them; every other PDO invalid;
3. SDO writes of 0x6060 modes of operation, 0x6072 max torque, 0x6080 max motor speed (the motor's
   limits), 0x605A quick stop option 6 (stay in quick stop active), 0x1006 the SYNC period;
4. NMT start.

:meth:`BringUp.enable` then steps each drive through the CiA 402 state machine to operation enabled
(controlword 0x06 → 0x07 → 0x0F, a fault first reset by 0x80), one step per cycle as the statusword
confirms it (the cycle sends the controlwords); ``disable``, ``halt`` and ``recover`` set other targets.
"""

from __future__ import annotations

import struct
import time
from collections.abc import Callable
from typing import TypeVar

import can
from canopen.sdo import SdoAbortedError, SdoCommunicationError

from rdja_drivers.cia402 import DriveState
from rdja_drivers.master.bus import MasterError
from rdja_drivers.master.link import BusLink
from rdja_drivers.master.runtime import DriveRuntime
from rdja_drivers.nmt import NMT_ENTER_PREOPERATIONAL, NMT_START
from rdja_drivers.object_dictionary import OBJECTS
from rdja_drivers.pdo import PdoLayout, mapping_entry, rpdo_cob_id, tpdo_cob_id
from rdja_drivers.safety.supervisor import hold_text

__all__ = ["BringUp"]

T_ = TypeVar("T_")
_INVALID = 0x80000000


class BringUp(BusLink):
    """SDO configuration of the drives and the state steps that enable, disable and halt them."""

    # ------------------------------------------------------------------------------------ SDO

    def _sdo_write(self, d: DriveRuntime, name: str, index: int, sub: int, value: int, fmt: str) -> None:
        data = struct.pack("<" + fmt, value)
        try:
            self._sdo_retry(lambda: d.node.sdo.download(index, sub, data))
        except SdoCommunicationError as exc:
            raise MasterError(
                f"drive {d.spec.name} (node {d.spec.node_id}) does not answer SDO writes ({name} 0x{index:04X}:{sub}): "
                f"{exc}; check power, wiring, node id and can_interface/can_channel") from exc
        except SdoAbortedError as exc:
            raise MasterError(f"drive {d.spec.name} (node {d.spec.node_id}) refused {name} 0x{index:04X}:{sub} = "
                              f"{value}: {exc}") from exc
        except can.CanError as exc:
            raise MasterError(f"drive {d.spec.name}: sending an SDO failed: {exc}") from exc

    def _sdo_read(self, d: DriveRuntime, name: str) -> int:
        obj = OBJECTS[name]
        try:
            data = self._sdo_retry(lambda: d.node.sdo.upload(obj.index, obj.subindex))
        except SdoCommunicationError as exc:
            raise MasterError(
                f"drive {d.spec.name} (node {d.spec.node_id}) does not answer SDO ({name} 0x{obj.index:04X}): {exc}; "
                "check power, wiring, node id and can_interface/can_channel") from exc
        except SdoAbortedError as exc:
            raise MasterError(f"drive {d.spec.name} (node {d.spec.node_id}) refused reading {name}: {exc}") from exc
        except can.CanError as exc:
            raise MasterError(f"drive {d.spec.name}: sending an SDO failed: {exc}") from exc
        return obj.unpack(bytes(data).ljust(obj.size, b"\x00"))

    def _sdo_retry(self, transfer: Callable[[], T_]) -> T_:
        """An SDO transfer, tried again after a timeout or a stray late answer (a slow drive or host)."""
        for attempt in range(self.SDO_RETRIES):
            try:
                return transfer()
            except SdoCommunicationError:
                if attempt == self.SDO_RETRIES - 1:
                    raise
                time.sleep(0.05)                  # let a late answer arrive before asking again
        raise AssertionError("unreachable")

    def _write_obj(self, d: DriveRuntime, name: str, value: int) -> None:
        obj = OBJECTS[name]
        self._sdo_write(d, name, obj.index, obj.subindex, value, obj.fmt)

    # ---------------------------------------------------------------------------- PDO mapping

    def _map_pdo(self, d: DriveRuntime, comm: int, mapping: int, cob: int, layout: PdoLayout, transmission: int,
                 event_timer_ms: int = 0, inhibit: int = 0) -> None:
        """CiA 301 order: invalidate, clear the mapping, write entries and count, parameters, validate."""
        what = f"PDO 0x{comm:04X}"
        self._sdo_write(d, what, comm, 1, cob | _INVALID, "I")
        self._sdo_write(d, what, mapping, 0, 0, "B")
        for i, obj in enumerate(layout.objects, start=1):
            self._sdo_write(d, what, mapping, i, mapping_entry(obj), "I")
        self._sdo_write(d, what, mapping, 0, len(layout.objects), "B")
        self._sdo_write(d, what, comm, 2, transmission, "B")
        self._sdo_write(d, what, comm, 3, inhibit, "H")
        self._sdo_write(d, what, comm, 5, event_timer_ms, "H")
        self._sdo_write(d, what, comm, 1, cob, "I")

    def _map_pdos(self, d: DriveRuntime) -> None:
        """The compact mapping: RPDO1 target, RPDO2 controlword, TPDO1 (and TPDO2); every other PDO invalid."""
        hw, s, nid = self.hw, d.spec, d.spec.node_id
        for n in (1, 2, 3, 4):
            self._sdo_write(d, "RPDO", 0x1400 + n - 1, 1, rpdo_cob_id(n, nid) | _INVALID, "I")
            self._sdo_write(d, "TPDO", 0x1800 + n - 1, 1, tpdo_cob_id(n, nid) | _INVALID, "I")
        timeout_ms = max(1, round(hw.rpdo_timeout * 1000.0))
        self._map_pdo(d, 0x1400, 0x1600, rpdo_cob_id(1, nid), d.rpdo1, 1, timeout_ms)
        self._map_pdo(d, 0x1401, 0x1601, rpdo_cob_id(2, nid), PdoLayout((OBJECTS["controlword"],)), 255)
        self._map_pdo(d, 0x1800, 0x1A00, tpdo_cob_id(1, nid), d.tpdo1, 1)
        if d.tpdo2 is not None:
            self._map_pdo(d, 0x1801, 0x1A01, tpdo_cob_id(2, nid), d.tpdo2, 255,
                          round(s.tpdo2_event_timer * 1000.0), inhibit=10)

    # ------------------------------------------------------------------------------- bring-up

    def _check_device(self, d: DriveRuntime) -> None:
        """0x1000 a CiA 402 drive, 0x6502 supporting the mode, 0x6076 the hardware file's rated torque."""
        hw, s = self.hw, d.spec
        device = self._sdo_read(d, "device_type")
        if device & 0xFFFF != 402:
            raise MasterError(f"drive {s.name} (node {s.node_id}) is not a CiA 402 drive: device type "
                              f"0x{device:08X}")
        modes = self._sdo_read(d, "supported_modes")
        bit = 7 if hw.mode == "csp" else 9
        if not modes >> bit & 1:
            raise MasterError(f"drive {s.name} (node {s.node_id}) does not support {hw.mode} (0x6502 = "
                              f"0x{modes:08X})")
        rated_mNm = self._sdo_read(d, "rated_torque")
        if abs(rated_mNm - s.rated_torque * 1000.0) > 1.0:
            raise MasterError(f"drive {s.name} (node {s.node_id}) has rated torque 0x6076 = {rated_mNm} mN m; the "
                              f"hardware file {hw.source} says {s.rated_torque * 1000.0:g} mN m")

    def _configure_drives(self) -> None:
        assert self._network is not None
        hw = self.hw
        for d in self._drives:
            d.node.nmt.send_command(NMT_ENTER_PREOPERATIONAL)
        for d in self._drives:
            s = d.spec
            self._check_device(d)
            self._map_pdos(d)
            self._write_obj(d, "modes_of_operation", hw.mode_code)
            self._write_obj(d, "max_torque", s.max_torque_permille)
            self._write_obj(d, "max_motor_speed", s.max_motor_speed_rpm)
            self._write_obj(d, "quick_stop_option", 6)
            lim = self._position_limits.get(s.name)
            if lim is not None:
                ends = sorted((s.to_counts(lim[0]), s.to_counts(lim[1])))   # (direction -1 swaps them)
                self._write_obj(d, "position_limit_min", ends[0])            # 0x607D: the soft URDF limits
                self._write_obj(d, "position_limit_max", ends[1])
            self._write_obj(d, "cycle_period", round(self.sync_period * 1e6))
            d.target = DriveState.SWITCH_ON_DISABLED
            d.last_cw = None
            d.state = None
            d.sampled = False
            d.raw = d.jraw = None
            d.missing = 0
        for d in self._drives:
            d.node.nmt.send_command(NMT_START)

    # ---------------------------------------------------------------------------- state steps

    def enable(self, timeout: float = 2.0) -> None:
        """Bring every drive to operation enabled (faults reset); MasterError if one does not get there.

        Enabled again (after a stop or a lost bus), the drives then hold position (quick stop active) until
        a fresh command comes (:meth:`~rdja_drivers.safety.supervisor.Supervisor.releases_hold`). Enabled
        the first time in torque mode with the ``hold`` stop reaction, they hold until the first command
        (:meth:`startup_hold`); with ``limp`` they apply zero torque until then."""
        with self._lock:
            self._require_cycle()
            hold = self._enabled_once
            startup = not hold and self.startup_hold()
            self.supervisor.holding = False
            self.fault = ""
            self.halted = False
            self._command = None            # nothing from before: a controller's next command is the first
            self._want_enabled = True
            for d in self._drives:          # a drive holding already (a hold stop) keeps holding: no moment of
                d.target = (DriveState.QUICK_STOP_ACTIVE        # operation enabled at zero torque in between
                            if hold and d.state is DriveState.QUICK_STOP_ACTIVE else DriveState.OPERATION_ENABLED)
                d.cw_age = 0
            try:
                self._wait_states(lambda d: d.state is d.target, timeout, "operation enabled")
            except MasterError:
                self._want_enabled = False             # a failed bring-up leaves the power stages off
                for d in self._drives:
                    d.target = DriveState.READY_TO_SWITCH_ON
                raise
            self._enabled_once = True
            self.supervisor.restart(hold or startup, self.now, startup=startup)
            if hold or startup:
                for d in self._drives:
                    d.target = DriveState.QUICK_STOP_ACTIVE
                self._wait_states(lambda d: d.state is DriveState.QUICK_STOP_ACTIVE or not self.supervisor.holding,
                                  timeout, "quick stop active (holding until a fresh command)")

    def enabled_text(self) -> str:
        """What the drives do once enabled, for the log and ``~/init``."""
        if self.supervisor.holding:
            return f"drives enabled, {hold_text(self.supervisor.startup)}"
        return "drives in operation enabled"

    def startup_hold(self) -> bool:
        """Whether the first enable holds position until the first command: in torque mode with the ``hold``
        stop reaction (no controller yet is a controller not there; a free loaded joint would run away). A
        position-mode drive holds its position set-point anyway."""
        return not self.csp and self.safety.stop_reaction == "hold"

    def disable(self, timeout: float = 1.0) -> None:
        """Power the drives off: shutdown (0x06) to ready to switch on; commands are no longer applied."""
        with self._lock:
            self._want_enabled = False
            self._command = None
            if not self.cycle_running:
                return
            for d in self._drives:
                d.target = DriveState.READY_TO_SWITCH_ON
            self._wait_states(lambda d: d.state in (DriveState.READY_TO_SWITCH_ON, DriveState.FAULT), timeout,
                              "ready to switch on")

    def halt(self, timeout: float = 1.0) -> None:
        """Quick stop every drive (the drives hold position); ``recover`` or ``enable`` resumes."""
        with self._lock:
            self._require_cycle()
            self.halted = True
            for d in self._drives:
                if d.state is not DriveState.FAULT:
                    d.target = DriveState.QUICK_STOP_ACTIVE
            self._wait_states(lambda d: d.state in (DriveState.QUICK_STOP_ACTIVE, DriveState.SWITCH_ON_DISABLED,
                                                    DriveState.FAULT), timeout, "quick stop")

    def recover(self, timeout: float = 2.0) -> None:
        """Clear a fault stop or a halt: fault reset where needed, then every drive to operation enabled."""
        self.enable(timeout)

    def _reached(self, d: DriveRuntime) -> bool:
        """Whether a drive is where its target says (a faulted drive counts as off)."""
        t = d.target
        if t in (DriveState.READY_TO_SWITCH_ON, DriveState.SWITCH_ON_DISABLED):
            return d.state in (t, DriveState.FAULT)
        return d.state is t

    def _require_cycle(self) -> None:
        if not self.cycle_running:
            raise MasterError(f"the bus is {self.bus_state}: no cycle runs (configure or re-initialise first)")

    def _wait_states(self, ok: Callable[[DriveRuntime], bool], timeout: float, what: str) -> None:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if all(d.state is not None and ok(d) for d in self._drives):
                return
            if not self.cycle_running:
                break
            time.sleep(0.002)
        bad = [f"{d.spec.name} is {d.state or 'silent'}" + (f" ({d.emcy})" if d.emcy else "")
               for d in self._drives if d.state is None or not ok(d)]
        raise MasterError(f"drives did not reach {what} within {timeout:g} s: {'; '.join(bad)}")
