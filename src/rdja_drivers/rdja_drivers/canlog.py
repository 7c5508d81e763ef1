"""Reading back a CAN log written with ``can_log`` (python-can's LogReader: .asc, .blf, .log, .csv ...).

:func:`read_frames` gives the data frames in order as :class:`LoggedFrame` (error and remote frames are
left out); :func:`log_bus_load` the worst-case bus load of a log (:mod:`rdja_drivers.busload`).
"""

from __future__ import annotations

import struct
from dataclasses import dataclass
from pathlib import Path

import can

from rdja_drivers.busload import BusLoad, bus_load

__all__ = ["LoggedFrame", "log_bus_load", "read_frames"]


@dataclass(frozen=True)
class LoggedFrame:
    """One data frame of a log."""

    t: float          # s, the log's timestamp
    can_id: int
    data: bytes
    extended: bool
    rx: bool          # received by the logging node (False: sent by it)


def read_frames(path: str | Path) -> list[LoggedFrame]:
    """The data frames of a CAN log, in order; ValueError for a file python-can cannot read."""
    p = Path(path)
    if not p.is_file():
        raise ValueError(f"{p}: no such CAN log")
    out: list[LoggedFrame] = []
    try:
        for msg in can.LogReader(str(p)):
            if msg.is_error_frame or msg.is_remote_frame:
                continue
            out.append(LoggedFrame(float(msg.timestamp), int(msg.arbitration_id), bytes(msg.data),
                                   bool(msg.is_extended_id), bool(msg.is_rx)))
    except (OSError, ValueError, TypeError, IndexError, struct.error, can.CanError) as exc:
        raise ValueError(f"{p}: not a CAN log python-can reads: {exc}") from exc
    return out


def log_bus_load(frames: list[LoggedFrame], bitrate: float, start: float | None = None,
                 end: float | None = None) -> BusLoad:
    """Worst-case load of the logged frames between ``start`` and ``end`` (s; default: all)."""
    lo = frames[0].t if (start is None and frames) else (start or 0.0)
    hi = frames[-1].t if (end is None and frames) else (end or 0.0)
    sel = [(f.t, len(f.data), f.extended) for f in frames if lo <= f.t <= hi]
    return bus_load(sel, bitrate, duration=hi - lo if hi > lo else None)
