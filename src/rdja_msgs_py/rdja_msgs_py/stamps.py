"""Message stamps as seconds, ROS-free: the one sum every reader of a stamp uses, so that stamps compare
equal whichever path a sample took (a message's header, or the composed loop's :class:`~rdja_msgs_py.loop.Sample`)."""

from __future__ import annotations

__all__ = ["stamp_seconds"]


def stamp_seconds(sec: int, nanosec: int) -> float:
    """A stamp's ``sec`` and ``nanosec`` fields as seconds (one sum everywhere, so stamps compare equal)."""
    return float(sec) + 1e-9 * float(nanosec)
