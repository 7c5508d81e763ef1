"""CANopen frames the master and the drives exchange: objects, PDO layouts, COB-IDs, SDO, EMCY, NMT.

Only what this stack uses (CiA 301 for the communication, CiA 402 for the drive objects). Every decoder
checks the frame it is given and raises :class:`FrameError` with a sentence for a malformed one.

COB-IDs (predefined connection set): NMT 0x000, SYNC 0x080, EMCY 0x080 + id, TPDOn 0x180 + 0x100 (n-1)
+ id, RPDOn 0x200 + 0x100 (n-1) + id, SDO server→client 0x580 + id, client→server 0x600 + id,
heartbeat 0x700 + id.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass, field

__all__ = [
    "EMCY_DESCRIPTIONS",
    "NMT_ENTER_PREOPERATIONAL",
    "NMT_RESET_COMMUNICATION",
    "NMT_RESET_NODE",
    "NMT_START",
    "NMT_STOP",
    "OBJECTS",
    "PDO_MAX_BYTES",
    "SDO_ABORT",
    "SYNC_COB_ID",
    "EmcyRecord",
    "FrameError",
    "OdObject",
    "PdoLayout",
    "SdoRequest",
    "decode_emcy",
    "decode_nmt",
    "decode_sdo_request",
    "emcy_cob_id",
    "encode_emcy",
    "mapping_entry",
    "object_at",
    "rpdo_cob_id",
    "sdo_abort",
    "sdo_download_response",
    "sdo_rx_cob_id",
    "sdo_tx_cob_id",
    "sdo_upload_response",
    "tpdo_cob_id",
    "unpack_mapping_entry",
    "wrap_int32",
]

PDO_MAX_BYTES = 8
SYNC_COB_ID = 0x080

NMT_START = 0x01
NMT_STOP = 0x02
NMT_ENTER_PREOPERATIONAL = 0x80
NMT_RESET_NODE = 0x81
NMT_RESET_COMMUNICATION = 0x82
_NMT_COMMANDS = (NMT_START, NMT_STOP, NMT_ENTER_PREOPERATIONAL, NMT_RESET_NODE, NMT_RESET_COMMUNICATION)


class FrameError(ValueError):
    """A CAN frame that does not decode as the protocol it claims."""


@dataclass(frozen=True)
class OdObject:
    """One object of the drives' object dictionary (index, sub-index, size in bytes, signedness)."""

    name: str
    index: int
    subindex: int
    size: int
    signed: bool

    @property
    def fmt(self) -> str:
        """struct format letter (little endian in the frame)."""
        letter = {1: "b", 2: "h", 4: "i"}[self.size]
        return letter if self.signed else letter.upper()

    @property
    def bits(self) -> int:
        return 8 * self.size

    def pack(self, value: int) -> bytes:
        """The value's bytes, little endian (SDO data, PDO field)."""
        return struct.pack("<" + self.fmt, value)

    def unpack(self, data: bytes) -> int:
        if len(data) < self.size:
            raise FrameError(f"{self.name} (0x{self.index:04X}) needs {self.size} bytes, got {len(data)}")
        return int(struct.unpack_from("<" + self.fmt, data)[0])


def _obj(name: str, index: int, subindex: int, size: int, signed: bool) -> tuple[str, OdObject]:
    return name, OdObject(name, index, subindex, size, signed)


#: The objects the master reads or writes, by name.
OBJECTS: dict[str, OdObject] = dict([
    _obj("device_type", 0x1000, 0, 4, False),
    _obj("error_register", 0x1001, 0, 1, False),
    _obj("cycle_period", 0x1006, 0, 4, False),            # µs
    _obj("error_code", 0x603F, 0, 2, False),
    _obj("controlword", 0x6040, 0, 2, False),
    _obj("statusword", 0x6041, 0, 2, False),
    _obj("quick_stop_option", 0x605A, 0, 2, True),
    _obj("modes_of_operation", 0x6060, 0, 1, True),
    _obj("modes_of_operation_display", 0x6061, 0, 1, True),
    _obj("position_actual", 0x6064, 0, 4, True),          # counts
    _obj("velocity_actual", 0x606C, 0, 4, True),          # counts/s
    _obj("target_torque", 0x6071, 0, 2, True),            # thousandths of rated torque
    _obj("max_torque", 0x6072, 0, 2, False),              # thousandths of rated torque
    _obj("rated_torque", 0x6076, 0, 4, False),            # mN m
    _obj("torque_actual", 0x6077, 0, 2, True),            # thousandths of rated torque
    _obj("target_position", 0x607A, 0, 4, True),          # counts
    _obj("position_limit_min", 0x607D, 1, 4, True),       # counts: software position limits
    _obj("position_limit_max", 0x607D, 2, 4, True),       # counts (min = max: none)
    _obj("max_motor_speed", 0x6080, 0, 4, False),         # rpm
    _obj("additional_position", 0x60E4, 1, 4, True),      # counts of the joint encoder
    _obj("supported_modes", 0x6502, 0, 4, False),
])

_BY_ADDRESS = {(o.index, o.subindex): o for o in OBJECTS.values()}


def object_at(index: int, subindex: int) -> OdObject | None:
    """The object at (index, sub-index), if this stack knows it."""
    return _BY_ADDRESS.get((index, subindex))


def mapping_entry(obj: OdObject) -> int:
    """A PDO mapping entry (0x1600/0x1A00 sub n): index << 16 | sub-index << 8 | bit length."""
    return (obj.index << 16) | (obj.subindex << 8) | obj.bits


def unpack_mapping_entry(entry: int) -> tuple[int, int, int]:
    """(index, sub-index, bit length) of a mapping entry."""
    return (entry >> 16) & 0xFFFF, (entry >> 8) & 0xFF, entry & 0xFF


@dataclass(frozen=True)
class PdoLayout:
    """The objects of one PDO in frame order, with their packed struct."""

    objects: tuple[OdObject, ...]
    _struct: struct.Struct = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        size = sum(o.size for o in self.objects)
        if size > PDO_MAX_BYTES:
            raise ValueError(f"PDO of {[o.name for o in self.objects]} is {size} bytes, more than {PDO_MAX_BYTES}")
        object.__setattr__(self, "_struct", struct.Struct("<" + "".join(o.fmt for o in self.objects)))

    @property
    def size(self) -> int:
        """Frame length (DLC), bytes."""
        return self._struct.size

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(o.name for o in self.objects)

    def pack(self, *values: int) -> bytes:
        try:
            return self._struct.pack(*values)
        except struct.error as exc:
            raise ValueError(f"values {values} do not fit {self.names}: {exc}") from exc

    def pack_into(self, buffer: bytearray, *values: int) -> None:
        self._struct.pack_into(buffer, 0, *values)

    def unpack(self, data: bytes | bytearray) -> tuple[int, ...]:
        """The mapped values of a PDO frame; FrameError if its length is not the layout's."""
        if len(data) != self._struct.size:
            raise FrameError(f"PDO of {list(self.names)} has {len(data)} bytes, expected {self._struct.size}")
        return self._struct.unpack(data)


def wrap_int32(v: int) -> int:
    """``v`` wrapped to a signed 32-bit value, as an int32 object (0x6064, 0x607A, 0x20A0) rolls over; also
    the signed difference of two such readings across a roll-over."""
    return ((v + 2**31) % 2**32) - 2**31


def rpdo_cob_id(n: int, node_id: int) -> int:
    """COB-ID of RPDOn (n = 1..4)."""
    return 0x200 + 0x100 * (n - 1) + node_id


def tpdo_cob_id(n: int, node_id: int) -> int:
    """COB-ID of TPDOn (n = 1..4)."""
    return 0x180 + 0x100 * (n - 1) + node_id


def emcy_cob_id(node_id: int) -> int:
    return 0x080 + node_id


def sdo_rx_cob_id(node_id: int) -> int:
    """COB-ID the drive's SDO server listens on (client → server)."""
    return 0x600 + node_id


def sdo_tx_cob_id(node_id: int) -> int:
    """COB-ID the drive's SDO server answers on (server → client)."""
    return 0x580 + node_id


# ---------------------------------------------------------------------------------------------- NMT


def decode_nmt(data: bytes | bytearray) -> tuple[int, int]:
    """(command, node id; 0 = all) of an NMT frame."""
    if len(data) != 2:
        raise FrameError(f"NMT frame has {len(data)} bytes, expected 2")
    cmd, node = data[0], data[1]
    if cmd not in _NMT_COMMANDS:
        raise FrameError(f"unknown NMT command 0x{cmd:02X}")
    if node > 127:
        raise FrameError(f"NMT node id {node} is not in 0..127")
    return cmd, node


# ---------------------------------------------------------------------------------------------- SDO

#: SDO abort codes (CiA 301) used by the drive emulator.
SDO_ABORT = {
    "command": 0x05040001,        # client/server command specifier not valid
    "read_only": 0x06010002,      # attempt to write a read only object
    "write_only": 0x06010001,
    "no_object": 0x06020000,      # object does not exist in the object dictionary
    "not_mappable": 0x06040041,   # object cannot be mapped to the PDO
    "pdo_length": 0x06040042,     # the number and length of the objects would exceed PDO length
    "incompatible": 0x06040043,   # general parameter incompatibility
    "length": 0x06070010,         # data type does not match, length of service parameter does not match
    "no_subindex": 0x06090011,
    "range": 0x06090030,          # value range of parameter exceeded
    "state": 0x08000022,          # data cannot be transferred because of the present device state
}


@dataclass(frozen=True)
class SdoRequest:
    """An expedited SDO request to a server: download (write) with data, or upload (read)."""

    kind: str        # "download", "upload" or "abort"
    index: int
    subindex: int
    data: bytes = b""


def decode_sdo_request(data: bytes | bytearray) -> SdoRequest:
    """The request in a client→server SDO frame (initiate download/upload, abort)."""
    if len(data) != 8:
        raise FrameError(f"SDO frame has {len(data)} bytes, expected 8")
    cmd = data[0]
    ccs = cmd >> 5
    index = data[1] | (data[2] << 8)
    sub = data[3]
    if ccs == 1:  # initiate download
        expedited = bool(cmd & 0x02)
        size_given = bool(cmd & 0x01)
        if not expedited:
            return SdoRequest("segmented", index, sub)
        n = (cmd >> 2) & 0x3 if size_given else 0
        return SdoRequest("download", index, sub, bytes(data[4:8 - n]))
    if ccs == 2:
        return SdoRequest("upload", index, sub)
    if ccs == 4:
        return SdoRequest("abort", index, sub)
    raise FrameError(f"SDO command specifier {ccs} (byte 0x{cmd:02X}) is not one this server handles")


def _sdo_head(cmd: int, index: int, sub: int) -> bytearray:
    out = bytearray(8)
    out[0] = cmd
    out[1] = index & 0xFF
    out[2] = (index >> 8) & 0xFF
    out[3] = sub
    return out


def sdo_download_response(index: int, sub: int) -> bytes:
    """Server's confirmation of an expedited download."""
    return bytes(_sdo_head(0x60, index, sub))


def sdo_upload_response(index: int, sub: int, value: bytes) -> bytes:
    """Server's expedited upload response carrying 1..4 bytes."""
    if not 1 <= len(value) <= 4:
        raise ValueError(f"an expedited upload carries 1..4 bytes, got {len(value)}")
    out = _sdo_head(0x43 | ((4 - len(value)) << 2), index, sub)
    out[4:4 + len(value)] = value
    return bytes(out)


def sdo_abort(index: int, sub: int, code: int) -> bytes:
    """Server's abort of a transfer with a CiA 301 abort code."""
    out = _sdo_head(0x80, index, sub)
    struct.pack_into("<I", out, 4, code)
    return bytes(out)


# --------------------------------------------------------------------------------------------- EMCY

#: Error codes this stack raises or knows by name (CiA 301 / CiA 402); others are named by their class.
EMCY_DESCRIPTIONS: dict[int, str] = {
    0x0000: "error reset / no error",
    0x2310: "continuous over-current",
    0x3210: "DC link over-voltage",
    0x4310: "excess temperature, drive",
    0x5530: "EEPROM error",
    0x8130: "life guard or heartbeat error",
    0x8140: "recovered from bus-off",
    0x8210: "PDO not processed due to length error",
    0x8250: "RPDO timeout",
    0x8400: "velocity speed controller (over-speed)",
    0x8611: "following error",
    0xFF00: "device specific",
}


@dataclass(frozen=True)
class EmcyRecord:
    """A decoded emergency frame."""

    code: int
    register: int
    vendor: bytes
    description: str

    def __str__(self) -> str:
        return f"EMCY 0x{self.code:04X} ({self.description}), error register 0x{self.register:02X}"


def decode_emcy(data: bytes | bytearray) -> EmcyRecord:
    """The error code, error register and description of an EMCY frame (8 bytes)."""
    from canopen.emcy import EmcyError

    if len(data) != 8:
        raise FrameError(f"EMCY frame has {len(data)} bytes, expected 8")
    code, register = struct.unpack_from("<HB", data)
    desc = EMCY_DESCRIPTIONS.get(code) or EmcyError(code, register, bytes(data[3:]), 0.0).get_desc() or "unknown"
    return EmcyRecord(code, register, bytes(data[3:]), desc.lower())


def encode_emcy(code: int, register: int, vendor: bytes = b"") -> bytes:
    """An EMCY frame's 8 bytes."""
    return struct.pack("<HB5s", code, register, vendor)
