"""The master's heartbeat watch after a stall of the master itself (ROS-free, no bus): a gap between two
ticks is the master not running, not the drives falling silent, whether the cycle counted SYNCs it skipped
or the stall came inside a SYNC, after its send and before its tick."""

from __future__ import annotations

from types import SimpleNamespace
from typing import Any

from rdja_drivers.master.clock import SyncClock
from rdja_drivers.master.heartbeat import Heartbeats

PERIOD = 0.1          # s, heartbeat_period
FACTOR = 5.0          # lost after 0.5 s
T = 0.001             # s, the SYNC period


def _watch() -> tuple[Heartbeats, Any]:
    drive: Any = SimpleNamespace(spec=SimpleNamespace(node_id=1), map=SimpleNamespace(label="drive actuator1 (node 1)"))
    beats = Heartbeats([drive], SyncClock(T, lockstep=False), PERIOD, FACTOR)
    beats.watch(0, True, 0.0)
    beats.start(0.0)
    return beats, beats.routes()[0x701]


def _sent(_msg: Any) -> bool:
    return True


def test_a_stall_inside_a_sync_restarts_the_watch_and_a_silent_drive_is_still_lost() -> None:
    beats, heartbeat = _watch()
    t = 0.0
    while t < 1.0:                                   # heartbeats every 0.1 s, ticks every SYNC
        t = round(t + T, 6)
        if abs(t / PERIOD - round(t / PERIOD)) < 1e-9:
            heartbeat(bytearray([0x05]), t)
        assert beats.tick(t, 0, _sent) is None
    # the whole process stopped 2 s inside a SYNC: the next tick comes 2 s on, no SYNC counted as skipped
    t = 3.0
    assert beats.tick(t, 0, _sent) is None           # the master's stall, not the drive's
    # the drive stays silent from now on: lost once the timeout has passed from the restarted watch
    lost = None
    while lost is None and t < 4.0:
        t = round(t + T, 6)
        lost = beats.tick(t, 0, _sent)
    assert lost is not None and lost[0][0] == 0 and "heartbeat of drive actuator1 (node 1) lost" in lost[0][1], lost
    assert 3.0 + PERIOD * FACTOR <= t <= 3.0 + PERIOD * FACTOR + 2 * T, t


def test_a_silent_drive_without_a_stall_is_lost_after_the_timeout() -> None:
    beats, heartbeat = _watch()
    heartbeat(bytearray([0x05]), T)                 # (a frame's timestamp 0 would mean: none, take the clock)
    t, lost = T, None
    while lost is None and t < 2.0:
        t = round(t + T, 6)
        lost = beats.tick(t, 0, _sent)
    assert lost is not None and T + PERIOD * FACTOR <= t <= T + PERIOD * FACTOR + 2 * T, t
