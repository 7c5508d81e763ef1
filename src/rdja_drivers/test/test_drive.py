"""One drive of the master, alone: TPDO bytes in, SI values and events out; set-points and controlwords in,
frames out. No bus, no thread: the RDJ-DA's actuator 1 (N1 = 60, 16384 counts/rev, rated 0.346 N m, limits
0.692 N m, 4050 rad/s, 50 W) and the arm's mono drive (CSP) of the hardware files."""

from __future__ import annotations

import math
import struct

import can
import pytest

from rdja_drivers.cia402 import (
    CW_DISABLE_VOLTAGE,
    CW_ENABLE_OPERATION,
    CW_FAULT_RESET,
    CW_SHUTDOWN,
    DriveState,
    statusword_of,
)
from rdja_drivers.emcy import encode_emcy
from rdja_drivers.hardware import load_hardware
from rdja_drivers.master.clock import SyncClock
from rdja_drivers.master.cycle import Cycle
from rdja_drivers.master.drive import CW_REPEAT, EMCY, FAULT, LOST, MALFORMED, NOTICE, Drive, DriveEvent

RDJA_HW = load_hardware("nagai2011")
ARM_HW = load_hardware("salvucci2013")
T = 0.001
ENABLED = statusword_of(DriveState.OPERATION_ENABLED)
TPDO1 = struct.Struct("<Hih")          # statusword, position_actual (counts), torque_actual (thousandths)


def rdja_drive(index: int = 0, lost_cycles: int = 250) -> Drive:
    return Drive(RDJA_HW, RDJA_HW.drives[index], lost_cycles=lost_cycles, period=T)


def sync(d: Drive, clock: SyncClock, counts: int, permille: int = 0, sw: int = ENABLED) -> DriveEvent | None:
    """SYNC k+1 and the drive's TPDO1 of it, decoded: the event."""
    clock.advance()
    clock.after_send(True)
    assert d.on_tpdo1(bytearray(TPDO1.pack(sw, counts, permille)), clock.index, Cycle.MAX_LAG)
    return d.decode(clock)


def test_counts_and_thousandths_decode_into_actuator_side_si_values() -> None:
    clock = SyncClock(T, lockstep=True)
    d = rdja_drive()
    s = d.spec
    assert s.rad_per_count == pytest.approx(2 * math.pi / (16384 * 60))
    assert sync(d, clock, 16384 * 60, 100) is None          # one motor revolution x N1 = 2 pi at the actuator
    assert d.position == pytest.approx(2 * math.pi) and d.velocity == 0.0     # no interval yet
    assert d.effort == pytest.approx(100 * 0.346e-3 * 60)                   # 2.076 N m actuator side
    assert d.state is DriveState.OPERATION_ENABLED and d.statusword == ENABLED
    sync(d, clock, 16384 * 60 + 1000)
    assert d.velocity == pytest.approx(1000 * s.rad_per_count / T)          # over one SYNC period
    # two SYNCs later (the TPDO1 of the one between decoded with it): the velocity over both periods
    clock.advance()
    clock.after_send(True)
    d.on_tpdo1(bytearray(TPDO1.pack(ENABLED, 16384 * 60 + 1500, 0)), clock.index, Cycle.MAX_LAG)
    sync(d, clock, 16384 * 60 + 3000)
    assert d.velocity == pytest.approx(2000 * s.rad_per_count / (2 * T))
    row = d.row(clock.index)
    assert row[0] == clock.index and row[1] == d.position and row[3] == d.effort


def test_the_velocity_is_over_the_interval_between_the_syncs_sampled_in_wall_clock() -> None:
    clock = SyncClock(T, lockstep=False)
    d = rdja_drive()
    sync(d, clock, 0)
    clock.advance()
    clock.after_send(True)
    clock.perf[clock.index % clock.RING] = clock.perf[(clock.index - 1) % clock.RING] + 0.0013   # a late SYNC
    d.on_tpdo1(bytearray(TPDO1.pack(ENABLED, 1300, 0)), clock.index, Cycle.MAX_LAG)
    d.decode(clock)
    assert d.velocity == pytest.approx(1300 * d.spec.rad_per_count / 0.0013)


def test_positions_continue_over_the_int32_roll_over() -> None:
    clock = SyncClock(T, lockstep=True)
    d = rdja_drive()
    top = 2**31 - 256
    sync(d, clock, top)
    sync(d, clock, -(2**31) + 256)                          # 512 counts on, wrapped
    assert d.counts == top + 512
    assert d.position == pytest.approx((top + 512) * d.spec.rad_per_count)
    assert d.velocity == pytest.approx(512 * d.spec.rad_per_count / T) and d.velocity > 0.0


def test_a_drive_entering_fault_is_an_event_once_and_names_its_emcy() -> None:
    clock = SyncClock(T, lockstep=True)
    d = rdja_drive()
    sync(d, clock, 0)
    event = d.on_emcy(bytearray(encode_emcy(0x2310, 0x03)))
    assert event is not None and event.kind == EMCY and event.emcy is not None and event.emcy.code == 0x2310
    assert event.text.startswith("drive actuator1 (node 1) sent EMCY 0x2310") and d.emcy_count == 1
    fault = statusword_of(DriveState.FAULT)
    event = sync(d, clock, 0, sw=fault)
    assert event is not None and event.kind == FAULT and d.state is DriveState.FAULT
    assert event.text == f"drive actuator1 (node 1) faulted: {d.emcy}"
    assert sync(d, clock, 0, sw=fault) is None               # still in Fault: no new event
    reset = d.on_emcy(bytearray(encode_emcy(0x0000, 0x00)))
    assert reset is not None and reset.kind == NOTICE and d.emcy_count == 1


def test_malformed_frames_are_events_and_change_nothing() -> None:
    clock = SyncClock(T, lockstep=True)
    d = rdja_drive()
    sync(d, clock, 1000, 50)
    before = (d.position, d.velocity, d.effort, d.decoded_index)
    clock.advance()
    clock.after_send(True)
    d.on_tpdo1(bytearray(b"\x27\x00\x01"), clock.index, Cycle.MAX_LAG)    # 3 bytes, not 8
    event = d.decode(clock)
    assert event is not None and event.kind == MALFORMED and "actuator1" in event.text
    assert (d.position, d.velocity, d.effort, d.decoded_index) == before
    event = d.on_emcy(bytearray(7))
    assert event is not None and event.kind == MALFORMED and d.emcy_count == 0


def test_a_drive_that_stops_answering_is_lost_after_its_cycles_once() -> None:
    clock = SyncClock(T, lockstep=True)
    d = rdja_drive(lost_cycles=20)
    sync(d, clock, 0)
    events = []
    for _ in range(40):
        clock.advance()
        clock.after_send(True)
        events.append(d.decode(clock))                       # no TPDO1 came
    lost = [(k, e) for k, e in enumerate(events) if e is not None]
    assert len(lost) == 1 and lost[0][0] == 19 and lost[0][1].kind == LOST
    assert lost[0][1].text == "drive actuator1 (node 1) stopped answering: no TPDO1 for 20 SYNCs"
    assert d.missing == 40 == d.missing_total


def test_a_late_tpdo1_counts_for_the_sync_it_sampled() -> None:
    clock = SyncClock(T, lockstep=True)
    d = rdja_drive()
    d.start_pairing(clock.index)
    clock.advance()
    clock.advance()                                          # SYNC 2 went out before SYNC 1's TPDO1 came
    assert not d.on_tpdo1(bytearray(TPDO1.pack(ENABLED, 0, 0)), clock.index, Cycle.MAX_LAG)
    assert d.data1_index == 1
    assert d.on_tpdo1(bytearray(TPDO1.pack(ENABLED, 0, 0)), clock.index, Cycle.MAX_LAG)
    assert d.data1_index == 2


def _sent(msgs: list[can.Message]) -> list[int]:
    return [struct.unpack("<h", bytes(m.data))[0] for m in msgs]


def test_torque_set_points_are_packed_after_the_torque_power_speed_and_stroke_limits() -> None:
    clock = SyncClock(T, lockstep=True)
    out: list[can.Message] = []

    def send(msg: can.Message) -> bool:
        out.append(can.Message(arbitration_id=msg.arbitration_id, data=bytes(msg.data)))
        return True

    d = rdja_drive()
    sync(d, clock, 0)
    enabled = DriveState.OPERATION_ENABLED
    assert not d.write_setpoint(10.0, enabled, send)
    assert out[-1].arbitration_id == 0x201 and _sent(out[-1:]) == [round(10.0 / (0.346e-3 * 60))]
    assert d.write_setpoint(100.0, enabled, send)            # beyond N tau_max = 41.52 N m (eq. 46)
    assert d.sent == pytest.approx(60 * 0.692) and _sent(out[-1:]) == [2000]
    assert _sent([out[-1]])[0] * 0.346e-3 * 60 == pytest.approx(41.52)
    assert not d.write_setpoint(None, enabled, send) and _sent(out[-1:]) == [0]     # None: zero torque
    # at 10 rad/s a motoring torque is held to P_max / q_A' = 5 N m (eq. 47); braking is not
    step = round(10.0 * T / d.spec.rad_per_count)
    sync(d, clock, step)
    assert d.velocity == pytest.approx(10.0, rel=1e-3)
    assert d.write_setpoint(20.0, enabled, send) and d.sent == pytest.approx(50.0 / d.velocity)
    assert not d.write_setpoint(-20.0, enabled, send) and d.sent == -20.0
    # at the speed limit 4050 / 60 = 67.5 rad/s (eq. 45): no torque that drives it faster
    sync(d, clock, step + round(70.0 * T / d.spec.rad_per_count))
    assert d.velocity > 67.5 and d.write_setpoint(1.0, enabled, send) and d.sent == 0.0
    # actuator 2 at its spring stroke 0.331 rad (eq. 44): no torque pushing further out
    d2 = rdja_drive(1)
    clock2 = SyncClock(T, lockstep=True)
    sync(d2, clock2, round(0.34 / d2.spec.rad_per_count))
    sync(d2, clock2, round(0.34 / d2.spec.rad_per_count))
    assert d2.write_setpoint(1.0, enabled, send) and d2.sent == 0.0
    assert not d2.write_setpoint(-1.0, enabled, send) and d2.sent == -1.0


def test_position_set_points_follow_the_soft_speed_profile() -> None:
    spec = ARM_HW.drives[0]
    clock = SyncClock(T, lockstep=True)
    d = Drive(ARM_HW, spec, lost_cycles=250, speed_fraction=0.95, period=T)
    tpdo2 = d.map.tpdo2
    assert tpdo2 is not None and tpdo2.names == ("statusword", "torque_actual")      # mono: the event TPDO2
    assert d.on_tpdo2(bytearray(tpdo2.pack(ENABLED, 0))) is None and d.state is DriveState.OPERATION_ENABLED
    clock.advance()
    d.on_tpdo1(bytearray(d.map.tpdo1.pack(spec.to_counts(0.5), 0)), clock.index, Cycle.MAX_LAG)
    d.decode(clock)
    assert d.position == pytest.approx(0.5, abs=spec.rad_per_count) and d.joint is not None
    out: list[bytes] = []

    def send(msg: can.Message) -> bool:
        out.append(bytes(msg.data))
        return True

    v_max = 0.95 * spec.speed_A_max
    sent = []
    for _ in range(200):                                     # a step of 1 rad: ramped, at most the soft speed
        d.write_setpoint(1.5, DriveState.OPERATION_ENABLED, send)
        sent.append(d.sent)
    steps = [b - a for a, b in zip([0.5, *sent], sent, strict=False)]
    assert max(steps) <= v_max * T * (1 + 1e-9) and steps[0] < steps[5]
    assert struct.unpack("<i", out[-1])[0] == spec.to_counts(d.sent)
    for _ in range(5000):                                    # None (a stale command): back to the hold, ramped
        d.write_setpoint(None, DriveState.OPERATION_ENABLED, send)
    assert d.sent == pytest.approx(d.position) and struct.unpack("<i", out[-1])[0] == spec.to_counts(d.position)


def test_controlwords_step_towards_the_target_given_and_repeat_when_unanswered() -> None:
    clock = SyncClock(T, lockstep=True)
    d = rdja_drive()
    words: list[int] = []

    def send(msg: can.Message) -> bool:
        words.append(int.from_bytes(bytes(msg.data), "little"))
        return True

    enabled = DriveState.OPERATION_ENABLED
    sync(d, clock, 0, sw=statusword_of(DriveState.SWITCH_ON_DISABLED))
    d.write_controlword(enabled, send)
    assert words == [CW_SHUTDOWN]
    for _ in range(CW_REPEAT + 1):
        d.write_controlword(enabled, send)                   # unanswered: sent again after CW_REPEAT cycles
    assert words == [CW_SHUTDOWN, CW_SHUTDOWN]
    sync(d, clock, 0, sw=statusword_of(DriveState.FAULT))
    words.clear()
    d.write_controlword(enabled, send)
    for _ in range(CW_REPEAT + 1):
        d.write_controlword(enabled, send)
    assert words == [CW_FAULT_RESET, CW_DISABLE_VOLTAGE]     # a rising edge of bit 7 again, not 0x80 twice
    # held (quick stop active), told to enable: only once a set-point has gone out with a SYNC
    sync(d, clock, 0, sw=statusword_of(DriveState.QUICK_STOP_ACTIVE))
    words.clear()
    d.write_controlword(enabled, send)
    assert words == [] and not d.armed
    d.write_setpoint(0.5, enabled, send)
    assert d.armed
    words.clear()
    d.write_controlword(enabled, send)
    assert words == [CW_ENABLE_OPERATION]
