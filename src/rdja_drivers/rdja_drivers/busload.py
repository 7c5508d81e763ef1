"""CAN bus load: worst-case frame lengths with bit stuffing, and the load of a recorded frame stream.

A classical CAN data frame with n data bytes has 44 + 8n bits before stuffing (11-bit identifier; 64 + 8n
with a 29-bit one). Of them 34 + 8n (54 + 8n) are subject to stuffing, which in the worst case adds one
bit per four after the first: ⌊(34 + 8n − 1) / 4⌋. Three bits of interframe space follow. So a SYNC
(n = 0) takes 55 bits, a 2-byte PDO 75, a 4-byte one 95 and an 8-byte one 135.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

__all__ = ["FRAME_BITS_11", "INTERFRAME_BITS", "BusLoad", "bus_load", "frame_bits"]

INTERFRAME_BITS = 3


def _bits(dlc: int, extended: bool) -> int:
    fixed, stuffed = (64, 54) if extended else (44, 34)
    n = 8 * dlc
    return fixed + n + (stuffed + n - 1) // 4 + INTERFRAME_BITS


#: :func:`frame_bits` of 0..8 data bytes, 11-bit identifiers (row 0) and 29-bit ones (row 1).
_FRAME_BITS = (tuple(_bits(n, False) for n in range(9)), tuple(_bits(n, True) for n in range(9)))
#: :func:`frame_bits` of 0..8 data bytes with an 11-bit identifier (the master looks its frames up here).
FRAME_BITS_11 = _FRAME_BITS[0]


def frame_bits(dlc: int, extended: bool = False) -> int:
    """Worst-case length of one data frame on the bus, bits (stuffing and interframe space included).

    The master counts every frame it sends and receives: a table look-up for a plain int ``dlc``."""
    if type(dlc) is int and 0 <= dlc <= 8:
        return _FRAME_BITS[1 if extended else 0][dlc]
    if isinstance(dlc, bool) or not isinstance(dlc, int) or not 0 <= dlc <= 8:
        raise ValueError(f"a classical CAN frame carries 0..8 data bytes, got {dlc!r}")
    return _bits(dlc, extended)            # an int subclass (IntEnum)


@dataclass(frozen=True)
class BusLoad:
    """Bus load of a stretch of frames."""

    frames: int
    bits: int
    duration: float          # s
    bits_per_second: float
    load: float              # fraction of the bitrate

    def __str__(self) -> str:
        return (f"{self.frames} frames, {self.bits_per_second:.0f} bit/s worst case "
                f"({100.0 * self.load:.1f} % of the bitrate over {self.duration:.3f} s)")


def bus_load(frames: Iterable[tuple[float, int, bool]], bitrate: float, duration: float | None = None) -> BusLoad:
    """Worst-case load of frames given as (timestamp s, dlc, extended id).

    ``duration`` defaults to the span from the first to the last timestamp; the load is the bits of the
    frames over it, divided by ``bitrate``.
    """
    if not bitrate > 0:
        raise ValueError(f"bitrate must be > 0, got {bitrate}")
    count = 0
    bits = 0
    t_first = t_last = 0.0
    for t, dlc, ext in frames:
        if count == 0:
            t_first = t
        t_last = t
        count += 1
        bits += frame_bits(dlc, ext)
    span = (t_last - t_first) if duration is None else duration
    if count == 0 or span <= 0.0:
        return BusLoad(count, bits, max(span, 0.0), 0.0, 0.0)
    bps = bits / span
    return BusLoad(count, bits, span, bps, bps / bitrate)
