"""The command slot, alone: the checks of a command, its freshness and timeout, what is new at a SYNC, the
on-time and late answers it counts, and the event the lockstep cycle waits on (lockstep clock: time is
SYNCs x 1 ms, so every age below is exact)."""

from __future__ import annotations

import math
import threading
import time

import numpy as np
import pytest

from rdja_drivers.master.clock import SyncClock
from rdja_drivers.master.commands import CommandSlot

T = 0.001


def lockstep_slot(timeout: float = 0.1) -> tuple[SyncClock, CommandSlot]:
    clock = SyncClock(T, lockstep=True)
    return clock, CommandSlot(2, clock, timeout)


def syncs(clock: SyncClock, n: int) -> None:
    for _ in range(n):
        clock.advance()
        clock.after_send(True)


def test_a_command_is_checked_and_a_bad_one_keeps_nothing() -> None:
    _, slot = lockstep_slot()
    for bad, why in (([1.0], "2 values, got 1"), ([1.0, 2.0, 3.0], "2 values, got 3"),
                     ([math.nan, 0.0], "finite"), ((0.0, -math.inf), "finite"), (np.array([1.0, np.inf]), "finite")):
        with pytest.raises(ValueError, match=why):
            slot.set(bad)
    assert slot.latest is None and slot.counters.commands == 0
    slot.set(np.array([1, 2]), 7)
    assert slot.latest == ((1.0, 2.0), 0.0, 7) and slot.counters.commands == 1


def test_fresh_until_the_timeout_then_stale_once_and_none_after_a_clear() -> None:
    clock, slot = lockstep_slot(timeout=0.1)
    assert slot.take(clock.now()) == (None, False, False, False) and slot.state == "none"
    slot.set([0.1, 0.2])
    cmd = slot.latest
    syncs(clock, 100)                                        # 0.100 s old: still fresh (<= command_timeout)
    assert slot.take(clock.now()) == (cmd, True, False, True) and slot.state == "fresh" and slot.present(clock.now())
    assert slot.take(clock.now()) == (cmd, True, False, False)          # the same command: not new
    syncs(clock, 1)                                          # 0.101 s: stale, a timeout counted once
    assert slot.take(clock.now()) == (cmd, False, True, False) and slot.state == "stale"
    assert slot.take(clock.now()) == (cmd, False, False, False) and slot.counters.command_timeouts == 1
    assert not slot.present(clock.now())
    slot.set_timeout(0.5)                                    # set live: 0.101 s is fresh again
    assert slot.take(clock.now())[1] and slot.present(clock.now())
    slot.clear()
    assert slot.take(clock.now()) == (None, False, False, True) and slot.state == "none"


def test_answers_to_the_newest_sample_count_on_time_and_to_earlier_ones_late() -> None:
    _, slot = lockstep_slot()
    stamps = [slot.publish(k * T) for k in range(1, 4)]     # three samples published
    assert stamps == [1_000_000, 2_000_000, 3_000_000] and slot.published_ns == 3_000_000
    slot.count_answer(3_000_000)                             # the newest: on time
    slot.count_answer(1_000_000)                             # an earlier one: late
    slot.count_answer(123)                                   # stamped otherwise: answers no sample
    slot.count_answer(None)
    assert (slot.counters.commands_on_time, slot.counters.commands_late) == (1, 1)
    for k in range(4, 4 + CommandSlot.PUBLISHED_MEMORY + 1):   # the first sample falls out of the memory
        slot.publish(k * T)
    slot.count_answer(1_000_000)
    assert slot.counters.commands_late == 1


def test_a_command_ends_the_lockstep_wait_at_once_and_wake_ends_it_without_one() -> None:
    _, slot = lockstep_slot()
    slot.wait(0.0)                                           # (clears the event)
    timer = threading.Timer(0.05, slot.set, args=([0.0, 0.0],))
    timer.start()
    t0 = time.monotonic()
    slot.wait(5.0)
    waited = time.monotonic() - t0
    timer.join()
    assert slot.latest is not None and 0.04 <= waited < 2.0
    threading.Timer(0.05, slot.wake).start()
    t0 = time.monotonic()
    slot.wait(5.0)
    assert time.monotonic() - t0 < 2.0
