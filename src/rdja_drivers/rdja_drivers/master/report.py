"""The master's reports: the last error for the diagnostics, and the events it hands to ``on_event``.

Every part of the master reports through one :class:`Reporter` it is given (as it would a logger): a
stop, a loss, a timeout or a take-over is an event with a level (``error``, ``warn``, ``info``); a
malformed frame or a failed send is only noted as the last error. The reporter is the only writer of
``last_error``.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable

__all__ = ["Reporter"]


class Reporter:
    """The master's last error and its event callback (``on_event(level, text)``; its failures are dropped)."""

    def __init__(self, on_event: Callable[[str, str], None] | None = None) -> None:
        self._on_event = on_event
        self.last_error = ""

    def emit(self, level: str, text: str) -> None:
        """An event for the driver's log (and the last error, when ``level`` is ``error``)."""
        if level == "error":
            self.last_error = text
        cb = self._on_event
        if cb is not None:
            with contextlib.suppress(Exception):
                cb(level, text)

    def note(self, text: str) -> None:
        """The last error, without an event (a malformed frame, a failed send, a failing observer)."""
        self.last_error = text
