"""The SDO server of an emulated drive (the CiA 301 SDO service): its object dictionary as SDO sees it.

An expedited SDO server (a segmented or block transfer is refused with 0x05040001, as a drive without them
does) over exactly the entries of the drive's EDS (:class:`~rdja_drivers.sim.dictionary.DriveDictionary`):
the objects of :data:`rdja_drivers.object_dictionary.OBJECTS` the drive has (their values and what a
write does are the drive's: ``values`` and ``write_object``), the PDO records (the
:class:`~rdja_drivers.sim.pdo_engine.PdoEngine`'s), the heartbeat objects 0x1016/0x1017 (the
:class:`~rdja_drivers.sim.heartbeat.Heartbeat`'s) and the EDS's constant entries (identity 0x1018,
sub-index counts). Access is the EDS's. Malformed or unknown requests are answered with the abort a drive
sends: an entry the EDS lacks 0x06020000 (no such object) or 0x06090011 (no such sub-index), a read-only
one 0x06010002, data of the wrong length 0x06070010.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

from rdja_drivers.frame import FrameError
from rdja_drivers.object_dictionary import OBJECTS, OdObject, object_at
from rdja_drivers.sdo import (
    SDO_ABORT,
    decode_sdo_request,
    sdo_abort,
    sdo_download_response,
    sdo_tx_cob_id,
    sdo_upload_response,
)

if TYPE_CHECKING:
    from rdja_drivers.sim.dictionary import DriveDictionary
    from rdja_drivers.sim.heartbeat import Heartbeat
    from rdja_drivers.sim.pdo_engine import PdoEngine

__all__ = ["CanFrame", "ObjectDictionaryServer", "SdoAbortError", "int_of"]

#: A frame out of a drive: (COB-ID, data).
CanFrame = tuple[int, bytes]

_ENCODER_INDEX = OBJECTS["additional_position"].index


class SdoAbortError(Exception):
    """A request the server refuses with a CiA 301 abort code."""

    def __init__(self, code: int) -> None:
        super().__init__(f"SDO abort 0x{code:08X}")
        self.code = code


def int_of(data: bytes, size: int, signed: bool) -> int:
    """The little-endian integer of an SDO download's data of ``size`` bytes (abort on another length)."""
    if len(data) != size:
        raise SdoAbortError(SDO_ABORT["length"])
    return int.from_bytes(data, "little", signed=signed)


#: What writing a value to a writable object does (the drive decides): (object, value, time) -> frames sent.
WriteObject = Callable[[OdObject, int, float], list[CanFrame]]


class ObjectDictionaryServer:
    """One drive's SDO server (see the module); ``has_encoder``: 0x60E4 is wired to a joint encoder."""

    def __init__(self, node_id: int, dictionary: DriveDictionary, has_encoder: bool,
                 values: dict[str, Callable[[], int]], write_object: WriteObject, pdo: PdoEngine,
                 heartbeat: Heartbeat) -> None:
        self.id = node_id
        self.dictionary = dictionary
        self._tx = sdo_tx_cob_id(node_id)
        self._has_encoder = has_encoder
        self._values = values
        self._write_object = write_object
        self._pdo = pdo
        self._heartbeat = heartbeat

    def request(self, data: bytes, t: float) -> list[CanFrame]:
        """An SDO request frame at ``t``: the response (or abort) and any frames the write set off."""
        tx = self._tx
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
                return [(tx, sdo_upload_response(req.index, req.subindex, self.read(req.index, req.subindex)))]
            events = self.write(req.index, req.subindex, req.data, t)
            return [(tx, sdo_download_response(req.index, req.subindex)), *events]
        except SdoAbortError as exc:
            return [(tx, sdo_abort(req.index, req.subindex, exc.code))]

    def read(self, index: int, sub: int) -> bytes:
        """The bytes of entry (index, sub), or the SdoAbortError a drive answers with."""
        if self._pdo.record(index) is not None:
            return self._pdo.read(index, sub)
        if index in (0x1016, 0x1017) and index in self.dictionary.indices:
            return self._heartbeat.read(index, sub)
        constant = self._constant(index, sub)
        if constant is not None:
            return constant
        obj = self._object(index, sub)
        return obj.pack(self._value(obj.name))

    def write(self, index: int, sub: int, data: bytes, t: float) -> list[CanFrame]:
        """Write entry (index, sub) at ``t``; the frames the write sets off (SdoAbortError: refused)."""
        if self._pdo.record(index) is not None:
            self._pdo.write(index, sub, data)
            return []
        if index in (0x1016, 0x1017) and index in self.dictionary.indices:
            self._heartbeat.write(index, sub, data)
            return []
        if self._constant(index, sub) is not None:
            raise SdoAbortError(SDO_ABORT["read_only"])
        obj = self._object(index, sub)
        if obj.name in self.dictionary.read_only:
            raise SdoAbortError(SDO_ABORT["read_only"])
        value = int_of(data, obj.size, obj.signed)
        return self._write_object(obj, value, t)

    def _constant(self, index: int, sub: int) -> bytes | None:
        """A constant entry of the EDS (None: not one); 0x60E4 only with a joint encoder."""
        if index == _ENCODER_INDEX and not self._has_encoder:
            raise SdoAbortError(SDO_ABORT["no_object"])
        return self.dictionary.constants.get((index, sub))

    def _object(self, index: int, sub: int) -> OdObject:
        obj = object_at(index, sub)
        if obj is None or obj.name not in self.dictionary.present:
            known = index in self.dictionary.indices
            raise SdoAbortError(SDO_ABORT["no_subindex"] if known else SDO_ABORT["no_object"])
        return obj

    def _value(self, name: str) -> int:
        getter = self._values.get(name)
        if getter is None:
            raise SdoAbortError(SDO_ABORT["no_object"])
        return getter()
