"""The backlog guard: a stream's samples are judged by their age against the stream's own latency."""

from __future__ import annotations

import pytest

from rdja_msgs_py.backlog import BacklogGuard

MS = 1_000_000
T0 = 1_797_480_000 * 1_000_000_000          # a wall-clock time, ns


def test_a_stream_that_keeps_up_passes_whatever_its_clock_offset() -> None:
    for offset in (0, 5_000 * MS, 3_600_000 * MS):        # live, a bag of 5 s ago, one of an hour ago
        g = BacklogGuard()
        for k in range(3000):
            now = T0 + k * MS
            assert g.reason(now - offset - (k % 7) * 50_000, now) is None     # a jitter of up to 0.3 ms
        assert g.dropped == 0


def test_a_growing_backlog_is_dropped_until_the_reader_has_caught_up() -> None:
    g = BacklogGuard(max_excess=0.1)
    now = T0
    for k in range(1000):                        # 1 s keeping up, latency 0.2 ms
        now = T0 + k * MS
        assert g.reason(now - 200_000, now) is None
    why = None
    for k in range(1, 800):                      # then 75 % of the rate: the age grows 0.25 s a second
        t = now + k * MS
        why = why or g.reason(t - 200_000 - k * MS // 4, t)
    assert why is not None and "backlog" in why and g.dropped > 0
    t = now + 800 * MS
    assert g.reason(t - 200_000, t) is None      # caught up: fresh samples pass at once


def test_another_clock_is_not_judged() -> None:
    g = BacklogGuard()
    assert g.reason(5 * MS, T0) is None          # simulated time from zero
    assert g.reason(T0 + 2 * 86_400_000 * MS, T0) is None


def test_the_bounds_must_be_positive() -> None:
    with pytest.raises(ValueError, match="> 0"):
        BacklogGuard(max_excess=0.0)


def test_only_samples_over_a_transport_are_judged() -> None:
    """Serialized bytes came through DDS and may have waited; a message handed over in-process did not (and
    the reader's clock is not read for it)."""
    g = BacklogGuard(max_excess=0.1)
    for k in range(100):
        now = T0 + k * MS
        assert g.reason_for(b"\x00", now - 200_000, lambda: now) is None   # noqa: B023 (called at once)

    def no_clock() -> int:
        raise AssertionError("the clock is read for an in-process sample")

    assert g.reason_for(object(), T0, no_clock) is None
    assert "backlog" in (g.reason_for(b"\x00", T0, lambda: T0 + 600 * MS) or "")
