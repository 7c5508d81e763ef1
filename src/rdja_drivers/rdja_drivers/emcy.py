"""EMCY: emergency frames (COB-ID 0x080 + id), their error codes, decoding and encoding."""

from __future__ import annotations

import struct
from dataclasses import dataclass

from rdja_drivers.frame import FrameError

__all__ = ["EMCY_DESCRIPTIONS", "EmcyRecord", "decode_emcy", "describe_error", "emcy_cob_id", "encode_emcy"]


def emcy_cob_id(node_id: int) -> int:
    return 0x080 + node_id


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


def describe_error(code: int) -> str:
    """What an error code (an EMCY's, 0x603F's) means: this stack's name for it, else its CiA 301 class."""
    from canopen.emcy import EmcyError

    return (EMCY_DESCRIPTIONS.get(code) or EmcyError(code, 0, b"", 0.0).get_desc() or "unknown").lower()


def decode_emcy(data: bytes | bytearray) -> EmcyRecord:
    """The error code, error register and description of an EMCY frame (8 bytes)."""
    if len(data) != 8:
        raise FrameError(f"EMCY frame has {len(data)} bytes, expected 8")
    code, register = struct.unpack_from("<HB", data)
    return EmcyRecord(code, register, bytes(data[3:]), describe_error(code))


def encode_emcy(code: int, register: int, vendor: bytes = b"") -> bytes:
    """An EMCY frame's 8 bytes."""
    return struct.pack("<HB5s", code, register, vendor)
