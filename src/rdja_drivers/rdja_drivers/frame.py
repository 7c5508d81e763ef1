"""The CAN frames this package sends: :class:`Frame`, a ``can.Message`` that python-can's virtual bus copies
cheaply; :class:`FrameError`, what every decoder raises with a sentence for a malformed frame.

python-can's ``virtual`` interface deep-copies every frame once per receiver; ``can.Message.__deepcopy__``
copies its fields through ``copy.deepcopy`` (about 5 µs a frame, a few thousand frames a second here).
A :class:`Frame` is the same message with a direct copy of the same fields (about 1 µs); on any other
interface it is an ordinary ``can.Message``.
"""

from __future__ import annotations

from typing import Any

import can

__all__ = ["Frame", "FrameError"]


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
