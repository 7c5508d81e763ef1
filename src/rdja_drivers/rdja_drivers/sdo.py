"""Expedited SDO frames: the requests a drive's server decodes, its responses and aborts, their COB-IDs.

SDO client→server 0x600 + id, server→client 0x580 + id.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

from rdja_drivers.frame import FrameError

__all__ = ["SDO_ABORT", "SdoRequest", "decode_sdo_request", "sdo_abort", "sdo_download_response",
           "sdo_rx_cob_id", "sdo_tx_cob_id", "sdo_upload_response"]


def sdo_rx_cob_id(node_id: int) -> int:
    """COB-ID the drive's SDO server listens on (client → server)."""
    return 0x600 + node_id


def sdo_tx_cob_id(node_id: int) -> int:
    """COB-ID the drive's SDO server answers on (server → client)."""
    return 0x580 + node_id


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
