"""Talking to an emulated drive frame by frame, as a master would (tests, a REPL): no bus, no thread.

:class:`DriveProbe` sends its requests through :meth:`EmulatedDrive.receive` and reads the answers it
returns: expedited SDO reads and writes (with the abort code of a refusal), NMT, controlwords in RPDO2,
and the CiA 301 mapping sequence a master writes (invalidate, clear, entries, count, parameters,
validate), skipping the communication sub-indices the caller leaves out.
"""

from __future__ import annotations

import struct
from collections.abc import Sequence

from rdja_drivers.object_dictionary import OBJECTS
from rdja_drivers.pdo import mapping_entry
from rdja_drivers.sim.emulated import EmulatedDrive
from rdja_drivers.sim.od_server import CanFrame

__all__ = ["DriveProbe", "SdoRefusedError"]


class SdoRefusedError(Exception):
    """The drive answered an SDO request with an abort."""

    def __init__(self, index: int, sub: int, code: int) -> None:
        super().__init__(f"SDO 0x{index:04X}:{sub} aborted with 0x{code:08X}")
        self.code = code


class DriveProbe:
    """A master's requests to one emulated drive, answered in the same call (see the module)."""

    def __init__(self, drive: EmulatedDrive) -> None:
        self.drive = drive
        self.frames: list[CanFrame] = []      # every frame the drive sent, in order

    def send(self, can_id: int, data: bytes, t: float = 0.0) -> list[CanFrame]:
        out = self.drive.receive(can_id, data, t)
        self.frames += out
        return out

    def _sdo(self, request: bytes, t: float) -> bytes:
        nid = self.drive.id
        answers = [data for cob, data in self.send(0x600 + nid, request, t) if cob == 0x580 + nid]
        if len(answers) != 1:
            raise AssertionError(f"node {nid} answered an SDO request with {len(answers)} frames")
        answer = answers[0]
        if answer[0] == 0x80:
            raise SdoRefusedError(answer[1] | answer[2] << 8, answer[3], int(struct.unpack_from("<I", answer, 4)[0]))
        return answer

    def write(self, index: int, sub: int, data: bytes, t: float = 0.0) -> None:
        """An expedited SDO download of ``data`` (1-4 bytes); SdoRefusedError on an abort."""
        n = len(data)
        self._sdo(bytes([0x23 | ((4 - n) << 2), index & 0xFF, index >> 8, sub]) + data.ljust(4, b"\x00"), t)

    def read(self, index: int, sub: int = 0, t: float = 0.0) -> bytes:
        """An SDO upload: the data bytes; SdoRefusedError on an abort."""
        answer = self._sdo(bytes([0x40, index & 0xFF, index >> 8, sub, 0, 0, 0, 0]), t)
        size = 4 - ((answer[0] >> 2) & 0x3) if answer[0] & 0x01 else 4
        return answer[4:4 + size]

    def abort(self, index: int, sub: int, data: bytes | None = None) -> int | None:
        """The abort code of a write of ``data`` (a read if None), None if it is accepted."""
        try:
            if data is None:
                self.read(index, sub)
            else:
                self.write(index, sub, data)
        except SdoRefusedError as exc:
            return exc.code
        return None

    def write_object(self, name: str, value: int, t: float = 0.0) -> None:
        obj = OBJECTS[name]
        self.write(obj.index, obj.subindex, obj.pack(value), t)

    def read_object(self, name: str) -> int:
        obj = OBJECTS[name]
        return obj.unpack(self.read(obj.index, obj.subindex))

    def nmt(self, command: int, t: float = 0.0) -> list[CanFrame]:
        return self.send(0x000, bytes([command, self.drive.id]), t)

    def controlword(self, cw: int, t: float = 0.0) -> list[CanFrame]:
        """Controlword ``cw`` in RPDO2 (as :meth:`map_pdo` maps it by :meth:`configure`)."""
        return self.send(0x300 + self.drive.id, struct.pack("<H", cw), t)

    def map_pdo(self, comm: int, cob: int, objects: Sequence[str], transmission: int,
                params: dict[int, int] | None = None) -> None:
        """Map ``objects`` into the PDO of communication record ``comm`` in the CiA 301 order, writing its
        sub-indices ``params`` ({sub: value}: 3 inhibit time, 5 event timer) besides the type."""
        mapping = comm + 0x200
        self.write(comm, 1, struct.pack("<I", cob | 0x80000000))
        self.write(mapping, 0, b"\x00")
        for i, name in enumerate(objects, start=1):
            self.write(mapping, i, struct.pack("<I", mapping_entry(OBJECTS[name])))
        self.write(mapping, 0, bytes([len(objects)]))
        self.write(comm, 2, bytes([transmission]))
        for sub, value in (params or {}).items():
            self.write(comm, sub, struct.pack("<H", value))
        self.write(comm, 1, struct.pack("<I", cob))

    def configure(self, rpdo1: str, tpdo1: Sequence[str], mode: int, deadline_ms: int | None = None,
                  tpdo2: Sequence[str] = (), event_timer_ms: int | None = None) -> None:
        """RPDO1 ``rpdo1`` synchronous (deadline in sub 5 if given), RPDO2 the controlword, TPDO1 on every
        SYNC, TPDO2 event-driven (its event timer in sub 5 if given); the mode; NMT start."""
        nid = self.drive.id
        self.map_pdo(0x1400, 0x200 + nid, (rpdo1,), 1, None if deadline_ms is None else {5: deadline_ms})
        self.map_pdo(0x1401, 0x300 + nid, ("controlword",), 255)
        self.map_pdo(0x1800, 0x180 + nid, tpdo1, 1)
        if tpdo2:
            self.map_pdo(0x1801, 0x280 + nid, tpdo2, 255, None if event_timer_ms is None else {5: event_timer_ms})
        self.write_object("modes_of_operation", mode)
        self.nmt(0x01)

    def enable(self, t: float = 0.0) -> None:
        """Shutdown, switch on, enable operation."""
        for cw in (0x06, 0x07, 0x0F):
            self.controlword(cw, t)
