"""What happened to a node's per-sample input: the drop/count function its parts are given.

:class:`InputBook` counts the samples a node did not use by kind (malformed, stale, implausible: an
impossible state) since its start and since its last diagnostics, logs each (throttled to one line in 2 s;
ERROR for an impossible state, WARN otherwise) and keeps the last one for the diagnostics; it times the
per-sample steps (:class:`~rdja_msgs_py.publishing.StepTimes`). The estimator and the controllers hand it
to their parts, in separate processes and in the composed loop's observers alike, so a drop is counted and
logged the same way on either path.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import Any

from rdja_msgs_py.publishing import StepTimes

__all__ = ["Accepted", "InputBook"]


class InputBook:
    """Dropped samples by kind, the last one, the step times (see the module); ``logger``: the node's."""

    def __init__(self, logger: Any, kinds: Sequence[str] = ("malformed", "stale", "implausible")) -> None:
        self.logger = logger
        self.dropped = dict.fromkeys(kinds, 0)
        self.recent = 0                 # since the last diagnostics (reset by take_recent)
        self.last: tuple[str, str, str] | None = None    # (kind, topic, reason) of the last drop
        self.step_times = StepTimes()

    def drop(self, kind: str, topic: str, reason: str, throttled: bool = True) -> None:
        """Count, log and keep a sample on ``topic`` that is not used (an unknown kind counts as malformed);
        ``throttled=False``: logged every time (a user's input refused: each refusal is news to its sender)."""
        self.dropped[kind if kind in self.dropped else "malformed"] += 1
        self.recent += 1
        self.last = (kind, topic, reason)
        text = f"dropped {kind} sample on {topic}: {reason}"
        # (rclpy: one severity and one throttle per call site, else a ValueError)
        if kind == "implausible":
            self.logger.error(text, throttle_duration_sec=2.0)
        elif throttled:
            self.logger.warning(text, throttle_duration_sec=2.0)
        else:
            self.logger.warning(text)

    def take_recent(self) -> int:
        """The drops since the last call."""
        n, self.recent = self.recent, 0
        return n


class Accepted:
    """The samples a node used: how many, the restarts of its filters, when the last one came (time.monotonic())."""

    def __init__(self) -> None:
        self.count = 0
        self.restarts = 0
        self.last_arrival: float | None = None

    def accept(self) -> None:
        self.count += 1
        self.last_arrival = time.monotonic()
