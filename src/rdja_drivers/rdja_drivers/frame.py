"""The CAN frames this package sends: :class:`Frame`, a ``can.Message`` that python-can's virtual bus copies
cheaply; :class:`FrameError`, what every decoder raises with a sentence for a malformed frame.

python-can's ``virtual`` interface deep-copies every frame once per receiver; ``can.Message.__deepcopy__``
copies its fields through ``copy.deepcopy`` (about 5 µs a frame, a few thousand frames a second here).
A :class:`Frame` is the same message with a direct copy of the same fields (about 1 µs); on any other
interface it is an ordinary ``can.Message``. :func:`rx_frame` makes the received data frames of the
synchronous simulation bus without ``can.Message.__init__`` (its keyword arguments cost as much as the
rest of a frame's way to the master).
"""

from __future__ import annotations

from typing import Any

import can

__all__ = ["Frame", "FrameError", "rx_frame"]


class FrameError(ValueError):
    """A CAN frame that does not decode as the protocol it claims."""


class Frame(can.Message):
    """A ``can.Message`` whose deep copy is a plain ``can.Message`` with its own copy of the data."""

    __slots__ = ()

    def __deepcopy__(self, memo: dict[int, Any] | None) -> can.Message:
        return can.Message(
            timestamp=self.timestamp, arbitration_id=self.arbitration_id, is_extended_id=self.is_extended_id,
            is_remote_frame=self.is_remote_frame, is_error_frame=self.is_error_frame, channel=self.channel,
            dlc=self.dlc, data=bytearray(self.data), is_fd=self.is_fd, is_rx=self.is_rx,
            bitrate_switch=self.bitrate_switch, error_state_indicator=self.error_state_indicator)


_new = object.__new__


def rx_frame(timestamp: float, arbitration_id: int, data: bytes | bytearray, channel: str | None) -> Frame:
    """A received classical data frame with an 11-bit identifier: the same :class:`Frame` as
    ``Frame(timestamp=timestamp, arbitration_id=arbitration_id, data=data, is_extended_id=False, is_rx=True,
    channel=channel)``, made field by field."""
    f: Frame = _new(Frame)
    f.timestamp = timestamp
    f.arbitration_id = arbitration_id
    f.is_extended_id = False
    f.is_remote_frame = False
    f.is_error_frame = False
    f.channel = channel
    f.is_fd = False
    f.is_rx = True
    f.bitrate_switch = False
    f.error_state_indicator = False
    f.data = buf = data if isinstance(data, bytearray) else bytearray(data)
    f.dlc = len(buf)
    return f
