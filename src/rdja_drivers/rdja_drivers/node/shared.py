"""What the driver node and its helpers share: the inputs it refused, and whether it still publishes.

Each is the only writer of its state; the node hands them to the helpers (diagnostics, services, the
simulation) that report a refusal or a failed publish.
"""

from __future__ import annotations

import math
import time
from typing import Any

__all__ = ["Publishing", "Refusals"]


class Refusals:
    """The inputs the driver refused (a command, a wrench): how many, the last one, a warning a second."""

    #: Seconds between two warnings in the log (every refusal is counted).
    LOG_INTERVAL = 1.0

    def __init__(self, logger: Any) -> None:
        self._logger = logger
        self.count = 0
        self.last = ""
        self._last_log = -math.inf

    def refuse(self, what: str, why: str) -> None:
        """``what`` (an input on a topic) is refused because ``why``: nothing of it is applied."""
        self.count += 1
        self.last = f"{what}: {why}"
        now = time.monotonic()
        if now - self._last_log >= self.LOG_INTERVAL:
            self._last_log = now
            self._logger.warning(f"refused {what} (nothing sent; {self.count} refused so far): {why}")


class Publishing:
    """Whether the driver publishes: off for good once a publish failed (the context is shutting down)."""

    def __init__(self) -> None:
        self.on = True

    def stop(self) -> None:
        self.on = False
