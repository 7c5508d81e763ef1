"""The SDO server of an emulated drive: its object dictionary as SDO sees it, and the PDO parameters.

An expedited SDO server over the objects of :data:`rdja_drivers.object_dictionary.OBJECTS`, the PDO
communication (0x1400-0x1403, 0x1800-0x1803) and mapping (0x1600-0x1603, 0x1A00-0x1A03) parameters, with
the CiA 301 rules (a mapping changes only while its PDO is invalid, at most 8 bytes, mappable objects only)
and the producer heartbeat time 0x1017. Access, mappability and the constant entries (identity 0x1018) are
those of the generic CiA 402 EDS shipped with the package (:data:`rdja_drivers.eds.GENERIC_EDS`).
Malformed or unknown requests are answered with the abort a drive sends. The drive
(:class:`~rdja_drivers.sim.drive.SimDrive`) supplies the objects' values and what a write of one does.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Callable
from dataclasses import dataclass, field

from rdja_drivers.eds import generic_dictionary
from rdja_drivers.frame import FrameError
from rdja_drivers.hardware import JointEncoderSpec
from rdja_drivers.object_dictionary import OBJECTS, OdObject, object_at
from rdja_drivers.pdo import PdoLayout, unpack_mapping_entry
from rdja_drivers.sdo import (
    SDO_ABORT,
    decode_sdo_request,
    sdo_abort,
    sdo_download_response,
    sdo_tx_cob_id,
    sdo_upload_response,
)

__all__ = ["CanFrame", "ObjectDictionaryServer", "PdoParameters", "SdoAbortError", "int_of"]

#: A frame out of a drive: (COB-ID, data).
CanFrame = tuple[int, bytes]

# The generic CiA 402 EDS shipped with this package is the emulated drive's object dictionary: which
# objects are read-only or mappable, and the constant entries (identity 0x1018, sub-index counts).
_GENERIC = generic_dictionary()
_READ_ONLY = _GENERIC.read_only
_RPDO_MAPPABLE = _GENERIC.rpdo_mappable
_TPDO_MAPPABLE = _GENERIC.tpdo_mappable
_ENCODER_INDEX = OBJECTS["additional_position"].index


@dataclass
class PdoParameters:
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


class ObjectDictionaryServer:
    """The SDO server part of an emulated drive (a base of :class:`~rdja_drivers.sim.drive.SimDrive`)."""

    id: int
    encoder: JointEncoderSpec | None
    rpdo: list[PdoParameters]
    tpdo: list[PdoParameters]
    heartbeat_ms: int
    _values: dict[str, Callable[[], int]]

    def _write_object(self, obj: OdObject, value: int, t: float) -> list[CanFrame]:
        """What writing ``value`` to the writable object ``obj`` does (the drive decides); the frames it sends."""
        raise TypeError(f"{type(self).__name__} is not a drive: it must define _write_object")

    def _pdo_changed(self) -> None:
        """Called after any change of the PDO parameters (the drive recomputes its frame paths)."""
        raise TypeError(f"{type(self).__name__} is not a drive: it must define _pdo_changed")

    def _sdo(self, data: bytes, t: float) -> list[CanFrame]:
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
        except SdoAbortError as exc:
            return [(tx, sdo_abort(req.index, req.subindex, exc.code))]

    def _comm_pdo(self, index: int) -> tuple[PdoParameters, str] | None:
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
                    raise SdoAbortError(SDO_ABORT["no_subindex"])
                v, f = values[sub]
                return struct.pack("<" + f, v)
            if sub == 0:
                return struct.pack("<B", pdo.count)
            if 1 <= sub <= 8:
                return struct.pack("<I", pdo.entries[sub - 1])
            raise SdoAbortError(SDO_ABORT["no_subindex"])
        if index == 0x1017 and sub == 0:
            return struct.pack("<H", self.heartbeat_ms)
        constant = self._constant(index, sub)
        if constant is not None:
            return constant
        obj = self._object(index, sub)
        return obj.pack(self._value(obj.name))

    def _constant(self, index: int, sub: int) -> bytes | None:
        """A constant entry of the generic EDS (None: not one); 0x60E4 only with a joint encoder."""
        if index == _ENCODER_INDEX and self.encoder is None:
            raise SdoAbortError(SDO_ABORT["no_object"])
        return _GENERIC.constants.get((index, sub))

    def _object(self, index: int, sub: int) -> OdObject:
        obj = object_at(index, sub)
        if obj is None:
            known = any(o.index == index for o in OBJECTS.values())
            raise SdoAbortError(SDO_ABORT["no_subindex"] if known else SDO_ABORT["no_object"])
        if obj.name == "additional_position" and self.encoder is None:
            raise SdoAbortError(SDO_ABORT["no_object"])
        return obj

    def _value(self, name: str) -> int:
        getter = self._values.get(name)
        if getter is None:
            raise SdoAbortError(SDO_ABORT["no_object"])
        return getter()

    def _write(self, index: int, sub: int, data: bytes, t: float) -> list[CanFrame]:
        found = self._comm_pdo(index)
        if found is not None:
            self._write_pdo(found[0], found[1], index, sub, data)
            self._pdo_changed()
            return []
        if index == 0x1017 and sub == 0:
            self.heartbeat_ms = int_of(data, 2, False)
            return []
        if self._constant(index, sub) is not None:
            raise SdoAbortError(SDO_ABORT["read_only"])
        obj = self._object(index, sub)
        if obj.name in _READ_ONLY:
            raise SdoAbortError(SDO_ABORT["read_only"])
        value = int_of(data, obj.size, obj.signed)
        return self._write_object(obj, value, t)

    def _write_pdo(self, pdo: PdoParameters, kind: str, index: int, sub: int, data: bytes) -> None:
        is_rpdo = pdo in self.rpdo
        if kind == "comm":
            if sub == 1:
                cob = int_of(data, 4, False)
                if not cob & 0x80000000:
                    if pdo.valid and (cob & 0x7FF) != (pdo.cob_id & 0x7FF):
                        raise SdoAbortError(SDO_ABORT["incompatible"])   # change the COB-ID only while invalid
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
                transmission = int_of(data, 1, False)
                if 241 <= transmission <= 251:
                    raise SdoAbortError(SDO_ABORT["range"])
                pdo.transmission = transmission
            elif sub == 3:
                if pdo.valid:
                    raise SdoAbortError(SDO_ABORT["incompatible"])
                pdo.inhibit = int_of(data, 2, False)
            elif sub == 5:
                pdo.event_timer = int_of(data, 2, False)
            else:
                raise SdoAbortError(SDO_ABORT["no_subindex"])
            return
        if pdo.valid:
            raise SdoAbortError(SDO_ABORT["incompatible"])              # map only while the PDO is invalid
        if sub == 0:
            count = int_of(data, 1, False)
            if count > 8:
                raise SdoAbortError(SDO_ABORT["range"])
            if count and count != pdo.count:
                if pdo.count != 0:
                    raise SdoAbortError(SDO_ABORT["incompatible"])      # sub 0 must be cleared before remapping
                objs = [self._mappable(e, is_rpdo) for e in pdo.entries[:count]]
                if sum(o.size for o in objs) > 8:
                    raise SdoAbortError(SDO_ABORT["pdo_length"])
            pdo.count = count
        elif 1 <= sub <= 8:
            if pdo.count != 0:
                raise SdoAbortError(SDO_ABORT["incompatible"])
            entry = int_of(data, 4, False)
            self._mappable(entry, is_rpdo)
            pdo.entries[sub - 1] = entry
        else:
            raise SdoAbortError(SDO_ABORT["no_subindex"])

    def _mappable(self, entry: int, is_rpdo: bool) -> OdObject:
        index, sub, bits = unpack_mapping_entry(entry)
        obj = object_at(index, sub)
        allowed = _RPDO_MAPPABLE if is_rpdo else _TPDO_MAPPABLE
        if obj is None or obj.name not in allowed or bits != obj.bits:
            raise SdoAbortError(SDO_ABORT["not_mappable"])
        if obj.name == "additional_position" and self.encoder is None:
            raise SdoAbortError(SDO_ABORT["not_mappable"])
        return obj

    def _compile(self, pdo: PdoParameters, is_rpdo: bool) -> PdoLayout:
        return PdoLayout(tuple(self._mappable(e, is_rpdo) for e in pdo.entries[:pdo.count]))
