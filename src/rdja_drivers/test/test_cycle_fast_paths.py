"""The per-SYNC fast paths against plain references: frame lengths, statusword decoding, the URDF limit
check and cut, the command check, and one lockstep run over the synchronous simulation bus."""

from __future__ import annotations

import enum
import math
import random
import threading
from collections.abc import Sequence

import numpy as np
import pytest

from rdja_drivers.busload import INTERFRAME_BITS, frame_bits
from rdja_drivers.cia402 import DriveState, decode_statusword
from rdja_drivers.hardware import load_hardware
from rdja_drivers.master import BusConfig, Cia402Master, Sample
from rdja_drivers.safety.joint_limits import EFFORT_TOLERANCE, STOP_FACTOR, Channel, LimitMonitor, limits_of
from rdja_drivers.sim.simulated_hardware import SimulatedHardware
from rdja_drivers.sim.sync_bus import SyncSimulation

RDJA_HW = load_hardware("nagai2011")
ARM_HW = load_hardware("salvucci2013")


def test_frame_bits_of_every_length_and_identifier() -> None:
    class Dlc(enum.IntEnum):
        EIGHT = 8

    for extended, (fixed, stuffed) in ((False, (44, 34)), (True, (64, 54))):
        for dlc in range(9):
            n = 8 * dlc
            assert frame_bits(dlc, extended) == fixed + n + (stuffed + n - 1) // 4 + INTERFRAME_BITS
    assert frame_bits(Dlc.EIGHT) == frame_bits(8)          # an int subclass is an int
    with pytest.raises(ValueError, match=r"0\.\.8"):
        frame_bits(False)


def _reference_state(sw: int) -> DriveState:
    """CiA 402's statusword table, pattern by pattern."""
    for mask, value, state in ((0x4F, 0x00, DriveState.NOT_READY_TO_SWITCH_ON),
                               (0x4F, 0x40, DriveState.SWITCH_ON_DISABLED),
                               (0x6F, 0x21, DriveState.READY_TO_SWITCH_ON), (0x6F, 0x23, DriveState.SWITCHED_ON),
                               (0x6F, 0x27, DriveState.OPERATION_ENABLED), (0x6F, 0x07, DriveState.QUICK_STOP_ACTIVE),
                               (0x4F, 0x0F, DriveState.FAULT_REACTION_ACTIVE), (0x4F, 0x08, DriveState.FAULT)):
        if sw & mask == value:
            return state
    return DriveState.FAULT if sw & 0x08 else DriveState.NOT_READY_TO_SWITCH_ON


def test_every_statusword_decodes_as_the_table_says() -> None:
    assert all(decode_statusword(sw) is _reference_state(sw) for sw in range(0x10000))


def _reference_check(channels: Sequence[Channel], position: Sequence[float], velocity: Sequence[float],
                     effort: Sequence[float], joint_position: Sequence[float], joint_velocity: Sequence[float],
                     reaction: float) -> str:
    """Which channel a sample violates first (its name and quantity), from the channels' own methods."""
    for ch in channels:
        lim = ch.limit
        if ch.joint >= 0:
            q, v = float(joint_position[ch.joint]), float(joint_velocity[ch.joint])
        else:
            q = sum(a * b for a, b in zip(ch.coeffs, position, strict=True))
            v = sum(a * b for a, b in zip(ch.coeffs, velocity, strict=True))
        horizon = min(reaction, ch.quarter_period())
        ahead = q + v * horizon + math.copysign(STOP_FACTOR * ch.stopping_distance(v), v)
        if (lim.upper is not None and (q > lim.upper or ahead > lim.upper)) or (
                lim.lower is not None and (q < lim.lower or ahead < lim.lower)):
            return f"{lim.name} position"
        if lim.velocity is not None and abs(v) > lim.velocity:
            return f"{lim.name} velocity"
        if lim.effort is not None and ch.actuator >= 0 and abs(effort[ch.actuator]) > lim.effort * (
                1.0 + EFFORT_TOLERANCE):
            return f"{lim.name} effort"
    return ""


def _reference_cut(monitor: LimitMonitor, tau: list[float], position: Sequence[float],
                   velocity: Sequence[float]) -> bool:
    cut = False
    for ch, (lo, hi, vmax) in zip(monitor.channels, monitor.soft, strict=True):
        if not ch.coeffs:
            continue
        q = sum(a * b for a, b in zip(ch.coeffs, position, strict=True))
        v = sum(a * b for a, b in zip(ch.coeffs, velocity, strict=True))
        out = 1.0 if hi is not None and q >= hi else (-1.0 if lo is not None and q <= lo else 0.0)
        fast = 1.0 if vmax is not None and v >= vmax else (-1.0 if vmax is not None and v <= -vmax else 0.0)
        for direction in (out, fast):
            for i, c in enumerate(ch.coeffs):
                if direction != 0.0 and c * tau[i] * direction > 0.0:
                    tau[i] = 0.0
                    cut = True
    return cut


@pytest.mark.parametrize("hw", [RDJA_HW, ARM_HW], ids=["rdja", "arm"])
def test_the_limit_check_and_cut_agree_with_the_channels_figures(hw: object) -> None:
    channels = limits_of(hw)  # type: ignore[arg-type]  # a HardwareSpec
    monitor = LimitMonitor(channels, brake_time=0.01)
    n = len(hw.drives)  # type: ignore[attr-defined]
    joints = len(hw.joint_encoders)  # type: ignore[attr-defined]
    rng = random.Random(7)
    found: set[str] = set()
    for _ in range(4000):
        scale = rng.choice((0.1, 1.0, 5.0))
        position = [rng.gauss(0.0, scale) for _ in range(n)]
        velocity = [rng.gauss(0.0, 3.0 * scale) for _ in range(n)]
        effort = [rng.gauss(0.0, 10.0 * scale) for _ in range(n)]
        jp = [rng.gauss(0.0, scale) for _ in range(joints)]
        jv = [rng.gauss(0.0, 3.0 * scale) for _ in range(joints)]
        latency = rng.choice((0.0, 0.002, 0.03))
        why = monitor.check(position, velocity, effort, jp, jv, latency)
        expected = _reference_check(channels, position, velocity, effort, jp, jv, 0.01 + latency)
        assert (why == "") == (expected == ""), (why, expected)
        assert not expected or why.startswith(f"limit: {expected} "), (why, expected)
        found.add(expected.rsplit(" ", 1)[-1] if expected else "")
        tau = [rng.gauss(0.0, 5.0) for _ in range(n)]
        ref = list(tau)
        assert monitor.cut_torques(tau, position, velocity) == _reference_cut(monitor, ref, position, velocity)
        assert tau == ref
    assert {"", "position"} <= found and len(found) >= 3      # and velocity or effort
    with pytest.raises(ValueError, match="actuator values"):
        monitor.check([0.0] * (n + 1), [0.0] * (n + 1), [0.0] * (n + 1), [0.0] * joints, [0.0] * joints)


def test_a_command_is_finite_however_large() -> None:
    m = Cia402Master(RDJA_HW, BusConfig("virtual", "test-fast-paths-unused"))
    m.set_command([1e308, 1e308])                          # their sum overflows; each value is finite
    assert m.commands.latest is not None and tuple(m.commands.latest[0]) == (1e308, 1e308)
    for bad in ([math.inf, -math.inf], [math.nan, 0.0], [0.0, -math.inf]):
        with pytest.raises(ValueError, match="finite"):
            m.set_command(bad)
    assert m.counters.commands == 1


def test_a_lockstep_loop_over_the_synchronous_bus_answers_every_sample_on_time() -> None:
    """The composed loop's path: the controller answers each sample from ``on_sample`` in the cycle thread."""
    sim = SimulatedHardware(RDJA_HW, "test-fast-paths", 0.001, lockstep=True)
    sync = SyncSimulation(sim)
    sync.start()
    samples: list[Sample] = []
    done = threading.Event()
    # The 400 samples from the first command the drives applied. enable() waits in wall-clock time while the
    # lockstep cycle runs free, so how many SYNCs the bring-up takes (commands not applied yet: the drives
    # hold) depends on the host's speed; from the first applied command on, the run is the same on any host.
    first: list[int] = []
    on_time: list[int] = []
    m: Cia402Master

    def on_sample(s: Sample) -> None:
        samples.append(s)
        m.set_command([0.2 - 5.0 * s.position[0], -0.5 * s.velocity[1]], stamp_ns=round(s.stamp * 1e9))
        if not first and m.counters.commands_on_time > 0:
            first.append(len(samples) - 1)
        if first and len(samples) == first[0] + 400:
            on_time.append(m.counters.commands_on_time)
            done.set()

    m = Cia402Master(RDJA_HW, BusConfig("virtual", "test-fast-paths"), lockstep=True, on_sample=on_sample,
                     bus_factory=sync.open_bus)
    try:
        m.configure()
        m.enable()
        assert done.wait(30.0)
        c = m.counters
        assert c.malformed_frames == 0 and c.late_tpdo == 0 and not m.fault
        assert on_time[0] >= 300 and c.commands_late == 0
    finally:
        m.shutdown()
        sync.stop()
    n = first[0] + 400                                         # the bring-up and the 400 samples after it
    stamps = np.array([s.stamp for s in samples[:n]])
    assert np.allclose(np.diff(stamps), 1e-3, atol=1e-12)     # one sample per SYNC, none skipped
    assert all(s.fresh == (True, True) for s in samples[:n])
    assert samples[n - 1].position[0] > 0.0                   # the command moved actuator 1
