"""NMT: the network management commands (COB-ID 0x000) and their decoding."""

from __future__ import annotations

from rdja_drivers.frame import FrameError

__all__ = ["NMT_ENTER_PREOPERATIONAL", "NMT_RESET_COMMUNICATION", "NMT_RESET_NODE", "NMT_START", "NMT_STOP",
           "decode_nmt"]

NMT_START = 0x01
NMT_STOP = 0x02
NMT_ENTER_PREOPERATIONAL = 0x80
NMT_RESET_NODE = 0x81
NMT_RESET_COMMUNICATION = 0x82
_NMT_COMMANDS = (NMT_START, NMT_STOP, NMT_ENTER_PREOPERATIONAL, NMT_RESET_NODE, NMT_RESET_COMMUNICATION)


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
