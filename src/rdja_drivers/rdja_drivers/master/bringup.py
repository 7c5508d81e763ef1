"""Bring-up by SDO: the device checks, the PDO mapping and the limits of every drive.

:meth:`BringUp.configure`, per drive of the hardware file:

1. NMT enter pre-operational; SDO reads of 0x1000 (must be a CiA 402 drive), 0x6502 (the mode must be
   supported) and 0x6076 (the rated torque must match the hardware file, it scales every torque);
2. SDO writes of the compact PDO mapping: RPDO1 (synchronous, with the ``rpdo_timeout`` deadline
   monitoring in sub 5) = the target (0x6071 target torque, 2 bytes, or 0x607A target position, 4 bytes);
   RPDO2 (asynchronous, sent only when it changes) = the controlword; TPDO1 (on every SYNC) and the
   optional event-driven TPDO2 as the hardware file maps them; every other PDO invalid;
3. SDO writes of 0x6060 modes of operation, 0x6072 max torque, 0x6080 max motor speed (the motor's
   limits), 0x605A quick stop option 6 (stay in quick stop active), 0x607D the software position limits
   (the soft URDF limits: the drive's own loop holds a joint before its hard limit, however late the
   host is), 0x1006 the SYNC period;
4. NMT start.

The drives are then stepped through the CiA 402 state machine by the cycle (:mod:`rdja_drivers.master.steps`).
"""

from __future__ import annotations

import struct
import time
from collections.abc import Callable
from typing import TypeVar

import can
import canopen
from canopen.sdo import SdoAbortedError, SdoCommunicationError

from rdja_drivers.hardware import HardwareSpec
from rdja_drivers.master.bus import MasterError
from rdja_drivers.master.drive import Drive
from rdja_drivers.nmt import NMT_ENTER_PREOPERATIONAL, NMT_START
from rdja_drivers.object_dictionary import OBJECTS
from rdja_drivers.pdo import PdoLayout, mapping_entry, rpdo_cob_id, tpdo_cob_id

__all__ = ["SDO_RETRIES", "SDO_TIMEOUT", "BringUp"]

T_ = TypeVar("T_")
_INVALID = 0x80000000

#: SDO response timeout, s, and tries per request (a loaded host may answer slowly).
SDO_TIMEOUT = 1.0
SDO_RETRIES = 3


class BringUp:
    """The SDO configuration of the drives of ``hw`` (see the module)."""

    def __init__(self, hw: HardwareSpec, sync_period: float, position_limits: dict[str, tuple[float, float]], *,
                 sdo_timeout: float = SDO_TIMEOUT, sdo_retries: int = SDO_RETRIES) -> None:
        self.hw = hw
        self.sync_period = sync_period
        self.position_limits = position_limits     # actuator name -> (lower, upper) rad, the soft limits
        self.sdo_timeout = sdo_timeout
        self.sdo_retries = sdo_retries

    def configure(self, drives: list[Drive]) -> None:
        """Configure every drive (pre-operational, checks, mapping, limits), then NMT start them all."""
        for d in drives:
            _node(d).nmt.send_command(NMT_ENTER_PREOPERATIONAL)
        hw = self.hw
        for d in drives:
            s = d.spec
            self._check_device(d)
            self._map_pdos(d)
            self._write_obj(d, "modes_of_operation", hw.mode_code)
            self._write_obj(d, "max_torque", s.max_torque_permille)
            self._write_obj(d, "max_motor_speed", s.max_motor_speed_rpm)
            self._write_obj(d, "quick_stop_option", 6)
            lim = self.position_limits.get(s.name)
            if lim is not None:
                ends = sorted((s.to_counts(lim[0]), s.to_counts(lim[1])))   # (direction -1 swaps them)
                self._write_obj(d, "position_limit_min", ends[0])            # 0x607D: the soft URDF limits
                self._write_obj(d, "position_limit_max", ends[1])
            self._write_obj(d, "cycle_period", round(self.sync_period * 1e6))
        for d in drives:
            _node(d).nmt.send_command(NMT_START)

    # ------------------------------------------------------------------------------------ SDO

    def _sdo_write(self, d: Drive, name: str, index: int, sub: int, value: int, fmt: str) -> None:
        data = struct.pack("<" + fmt, value)
        node = _node(d)
        try:
            self._sdo_retry(lambda: node.sdo.download(index, sub, data))
        except SdoCommunicationError as exc:
            raise MasterError(
                f"drive {d.spec.name} (node {d.spec.node_id}) does not answer SDO writes ({name} 0x{index:04X}:{sub}): "
                f"{exc}; check power, wiring, node id and can_interface/can_channel") from exc
        except SdoAbortedError as exc:
            raise MasterError(f"drive {d.spec.name} (node {d.spec.node_id}) refused {name} 0x{index:04X}:{sub} = "
                              f"{value}: {exc}") from exc
        except can.CanError as exc:
            raise MasterError(f"drive {d.spec.name}: sending an SDO failed: {exc}") from exc

    def _sdo_read(self, d: Drive, name: str) -> int:
        obj = OBJECTS[name]
        node = _node(d)
        try:
            data = self._sdo_retry(lambda: node.sdo.upload(obj.index, obj.subindex))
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
        for attempt in range(self.sdo_retries):
            try:
                return transfer()
            except SdoCommunicationError:
                if attempt == self.sdo_retries - 1:
                    raise
                time.sleep(0.05)                  # let a late answer arrive before asking again
        raise AssertionError("unreachable")

    def _write_obj(self, d: Drive, name: str, value: int) -> None:
        obj = OBJECTS[name]
        self._sdo_write(d, name, obj.index, obj.subindex, value, obj.fmt)

    # ---------------------------------------------------------------------------- PDO mapping

    def _map_pdo(self, d: Drive, comm: int, mapping: int, cob: int, layout: PdoLayout, transmission: int,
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

    def _map_pdos(self, d: Drive) -> None:
        """The compact mapping: RPDO1 target, RPDO2 controlword, TPDO1 (and TPDO2); every other PDO invalid."""
        hw, s, nid, m = self.hw, d.spec, d.spec.node_id, d.map
        for n in (1, 2, 3, 4):
            self._sdo_write(d, "RPDO", 0x1400 + n - 1, 1, rpdo_cob_id(n, nid) | _INVALID, "I")
            self._sdo_write(d, "TPDO", 0x1800 + n - 1, 1, tpdo_cob_id(n, nid) | _INVALID, "I")
        timeout_ms = max(1, round(hw.rpdo_timeout * 1000.0))
        self._map_pdo(d, 0x1400, 0x1600, rpdo_cob_id(1, nid), m.rpdo1, 1, timeout_ms)
        self._map_pdo(d, 0x1401, 0x1601, rpdo_cob_id(2, nid), PdoLayout((OBJECTS["controlword"],)), 255)
        self._map_pdo(d, 0x1800, 0x1A00, tpdo_cob_id(1, nid), m.tpdo1, 1)
        if m.tpdo2 is not None:
            self._map_pdo(d, 0x1801, 0x1A01, tpdo_cob_id(2, nid), m.tpdo2, 255,
                          round(s.tpdo2_event_timer * 1000.0), inhibit=10)

    def _check_device(self, d: Drive) -> None:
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


def _node(d: Drive) -> canopen.RemoteNode:
    """The drive's canopen node (attached when the bus was opened)."""
    assert d.node is not None, f"drive {d.spec.name} has no canopen node: the bus is not open"
    return d.node
