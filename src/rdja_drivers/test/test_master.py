"""The CiA 402 master against the simulated drives in one process (python-can virtual bus), without ROS:
bring-up checks, bus loss and re-initialisation, command checks, lockstep time; and against emulated
drives of other vendors' kinds: the independent LocalNode drive runs the RDJ-DA as the project's drive
does, and the minimal dictionary's drives (PDO records to sub-index 2, no 0x607D, 0x605A fixed) are
brought up by what they have."""

from __future__ import annotations

import itertools
import re
import time
from collections.abc import Callable, Iterator
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

from rdja_drivers.cia402 import DriveState
from rdja_drivers.hardware import HardwareSpec, hardware_path, load_hardware
from rdja_drivers.master import BusConfig, Cia402Master, MasterError, Sample
from rdja_drivers.safety.supervisor import SafetyConfig
from rdja_drivers.sim.canopen_drive import CanopenDrive
from rdja_drivers.sim.drive import SimDrive
from rdja_drivers.sim.profile import DriveProfile
from rdja_drivers.sim.simulated_hardware import SimulatedHardware

_channels = itertools.count()


@pytest.fixture
def channel() -> str:
    return f"test-master-{next(_channels)}"


@pytest.fixture
def sim(channel: str) -> Iterator[SimulatedHardware]:
    s = SimulatedHardware(load_hardware("nagai2011"), channel, 0.001)
    s.start()
    yield s
    s.stop()


def wait(pred: Callable[[], object], timeout: float, what: str) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if pred():
            return
        time.sleep(0.01)
    raise AssertionError(f"timed out waiting for {what}")


def test_bus_loss_is_counted_and_recovered_without_a_restart(sim: SimulatedHardware, channel: str) -> None:
    events: list[tuple[str, str]] = []
    m = Cia402Master(load_hardware("nagai2011"), BusConfig("virtual", channel), on_event=lambda *e: events.append(e))
    try:
        m.configure()
        m.enable()
        bus = m.link.bus
        assert bus is not None
        bus.shutdown()                              # the interface goes away under the running cycle
        wait(lambda: m.bus_state == "recovering", 5.0, "the loss to be noticed")
        assert m.wait_recovered(10.0), events
        st = m.status()
        assert st.send_failures + st.receive_errors >= 1 and st.reinitialisations == 1
        # enabled again, holding position (quick stop active) until a fresh command: then they follow it
        assert st.cycle_running and st.safety.holding and all(d.state == "quick stop active" for d in st.drives)
        assert any("re-initialising" in text for _, text in events)
        m.set_command([0.0, 0.0])
        wait(lambda: all(d.state is DriveState.OPERATION_ENABLED for d in m.drives), 5.0, "the hold to end")
        n = m.counters.cycles
        wait(lambda: m.counters.cycles > n + 50, 5.0, "cycles after the recovery")
    finally:
        m.shutdown()
    assert all(d.state is DriveState.SWITCH_ON_DISABLED for d in sim.drives)


def test_commands_are_checked(sim: SimulatedHardware, channel: str) -> None:
    m = Cia402Master(load_hardware("nagai2011"), BusConfig("virtual", channel))
    for bad, why in (([1.0], "2 values"), ([1.0, 2.0, 3.0], "2 values"), ([np.nan, 0.0], "finite"),
                     ([np.inf, 0.0], "finite")):
        with pytest.raises(ValueError, match=why):
            m.set_command(bad)
    assert m.counters.commands == 0 and m.commands.latest is None


def test_a_drive_with_another_rated_torque_is_refused(sim: SimulatedHardware, channel: str, tmp_path: Path) -> None:
    data = yaml.safe_load(hardware_path("nagai2011").read_text())
    data["drives"]["actuator2"]["rated_torque"] = 0.3
    path = tmp_path / "other.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    m = Cia402Master(load_hardware(str(path)), BusConfig("virtual", channel))
    with pytest.raises(MasterError, match=r"actuator2 \(node 2\) has rated torque 0x6076 = 346 mN m"):
        m.configure()
    assert m.bus_state == "down" and not m.cycle_running


def test_missing_drives_are_named(channel: str) -> None:
    m = Cia402Master(load_hardware("nagai2011"), BusConfig("virtual", channel), sdo_timeout=0.05, sdo_retries=1)
    with pytest.raises(MasterError, match=r"actuator1 \(node 1\) does not answer SDO .*node id"):
        m.configure()


def test_lockstep_time_is_sync_periods(channel: str) -> None:
    hw = load_hardware("nagai2011")
    sim = SimulatedHardware(hw, channel, 0.001, lockstep=True)
    sim.start()
    samples: list[Sample] = []
    m = Cia402Master(hw, BusConfig("virtual", channel), lockstep=True, lockstep_wait=0.001,
                     on_sample=samples.append)
    try:
        m.configure()
        m.enable()
        wait(lambda: len(samples) > 200, 10.0, "lockstep samples")
        m.set_command([0.5, 0.0])
        wait(lambda: len(samples) > 400, 10.0, "more lockstep samples")
    finally:
        m.shutdown()
        sim.stop()
    stamps = np.array([s.stamp for s in samples])
    assert np.allclose(np.diff(stamps), 1e-3, atol=1e-12)          # every SYNC, exactly one period apart
    assert abs(sim.now() - m.now) < 1e-12                           # the plant's clock is the master's


def test_lockstep_rate_caps_the_real_time_factor(channel: str) -> None:
    """lockstep_rate = 0.2: the simulated time runs at most 0.2 x the wall clock (an upper bound: a loaded
    host may run it slower), and a rate that is no real-time factor is refused."""
    hw = load_hardware("nagai2011")
    with pytest.raises(ValueError, match="lockstep_rate"):
        Cia402Master(hw, BusConfig("virtual", channel), lockstep=True, lockstep_rate=-1.0)
    sim = SimulatedHardware(hw, channel, 0.001, lockstep=True)
    sim.start()
    samples: list[tuple[float, float]] = []
    m = Cia402Master(hw, BusConfig("virtual", channel), lockstep=True, lockstep_rate=0.2,
                     on_sample=lambda s: samples.append((s.stamp, time.perf_counter())))
    try:
        m.configure()
        m.enable()
        wait(lambda: len(samples) > 400, 20.0, "lockstep samples")
    finally:
        m.shutdown()
        sim.stop()
    (s0, w0), (s1, w1) = samples[100], samples[-1]
    factor = (s1 - s0) / (w1 - w0)
    assert factor <= 0.2 * 1.05, f"real-time factor {factor:.3f} above the cap 0.2"


def test_enable_after_disable_does_not_apply_the_command_from_before(sim: SimulatedHardware, channel: str) -> None:
    """A command set before a disable (a deactivation) is forgotten: enabled again, the drives get zero
    torque until a controller commands anew, however soon that is (well within command_timeout)."""
    m = Cia402Master(load_hardware("nagai2011"), BusConfig("virtual", channel), command_timeout=5.0)
    try:
        m.configure()
        m.enable()
        m.set_command([0.5, 0.2])
        wait(lambda: abs(sim.drives[0].motor_torque(0.0, 0.0, 1e-4)) > 0.0, 5.0, "the torque applied")
        m.disable()
        m.enable()
        n = sim.syncs
        wait(lambda: sim.syncs > n + 50, 10.0, "50 SYNCs after the enable")
        assert m.status().command_state == "none"
        assert sim.drives[0].target_torque == 0 and sim.drives[1].target_torque == 0
    finally:
        m.shutdown()


def test_a_failing_receive_path_is_a_lost_bus(sim: SimulatedHardware, channel: str) -> None:
    """A listener of the receive path that raises (a CAN log on a full disk) stops the cycle and starts a
    re-initialisation, as a failing interface does: the cycle never dies silently with the drives on."""
    events: list[tuple[str, str]] = []
    m = Cia402Master(load_hardware("nagai2011"), BusConfig("virtual", channel), on_event=lambda *e: events.append(e))

    class Failing:
        armed = True

        def on_message_received(self, msg: object) -> None:
            if Failing.armed:
                Failing.armed = False
                raise OSError(28, "No space left on device")

    try:
        m.configure()
        m.enable()
        m.link.add_listener(Failing())  # type: ignore[arg-type]  # a failing listener beside the master's own
        assert m.wait_recovered(10.0) or m.bus_state == "up", events
        wait(lambda: m.counters.reinitialisations >= 1 and m.bus_state == "up", 10.0, "the re-initialisation")
        assert any("handling a received frame failed" in text for _, text in events), events
        assert m.status().receive_errors >= 1
        n = m.counters.cycles
        wait(lambda: m.counters.cycles > n + 50, 5.0, "cycles after the recovery")
    finally:
        m.shutdown()


@pytest.mark.parametrize("reaction", ["hold", "limp"])
def test_the_first_enable_holds_a_loaded_joint_until_the_first_command(channel: str, reaction: str) -> None:
    """Torque mode, 1 N m on the output, no controller yet (lockstep: the same on any host). With the hold
    reaction the drives hold position from the first enable (quick stop active) and the first command
    releases them, the watchdog not armed by it; with limp they apply zero torque and the joint runs off."""
    hw = load_hardware("nagai2011")
    sim = SimulatedHardware(hw, channel, 0.001, lockstep=True)
    sim.start()
    samples: list[Sample] = []
    events: list[tuple[str, str]] = []
    m = Cia402Master(hw, BusConfig("virtual", channel), lockstep=True, lockstep_wait=0.001,
                     on_sample=samples.append, on_event=lambda *e: events.append(e),
                     safety=SafetyConfig(stop_reaction=reaction))
    try:
        m.configure()
        sim.set_external((0.0, 0.0, 0.0), (0.0, 0.0, 1.0))
        m.enable()
        assert m.startup_hold() is (reaction == "hold")
        wait(lambda: len(samples) > 500, 10.0, "0.5 s of lockstep samples")
        st = m.status()
        q = np.array([s.position for s in samples[-300:]])
        if reaction == "limp":
            assert not st.safety.holding and all(d.state == "operation enabled" for d in st.drives)
            assert np.ptp(q[:, 0]) > 0.01          # free: 1 N m on M ~ 0.012 kg m^2 runs it off
            return
        assert st.safety.holding and st.safety.startup
        assert all(d.state == "quick stop active" for d in st.drives)
        assert np.max(np.ptp(q, axis=0)) < 1e-3    # held by the drives' own loops, within a mrad
        # The drives leave the hold with the command's torque already latched, not the zero of the hold.
        entered: list[int] = []
        for drive in sim.drives:
            assert isinstance(drive, SimDrive)
            def controlword(cw: int, t: float, d: SimDrive = drive, f: Any = drive.pdo.on_controlword) -> Any:
                before = d.state
                out = f(cw, t)
                if d.state is DriveState.OPERATION_ENABLED and before is DriveState.QUICK_STOP_ACTIVE:
                    entered.append(d.target_torque)
                return out
            drive.pdo.on_controlword = controlword           # the controlwords of its RPDO2
        m.set_command([0.5, 0.2], stamp_ns=round(samples[-1].stamp * 1e9))   # answering the newest sample
        wait(lambda: all(d.state is DriveState.OPERATION_ENABLED for d in m.drives), 5.0, "the hold to end")
        assert len(entered) == 2 and all(v != 0 for v in entered), entered
        st = m.status()
        assert not st.safety.holding and not st.safety.startup and not m.supervisor.watchdog.armed
        assert any("the first command: the drives follow commands" in text for _, text in events)
    finally:
        m.shutdown()
        sim.stop()


@pytest.mark.parametrize("stall", [0.04, 0.15])
def test_a_stall_of_the_cycle_longer_than_the_watchdog_stops_and_holds(sim: SimulatedHardware, channel: str,
                                                                       stall: float) -> None:
    """Wall clock, the chain in the cycle (as composed): every sample answered at once, on time. Once the
    loop is established, the cycle stalls ``stall`` s after one answer: it skips the SYNCs it could not
    send, the drives ran open loop that long, and the watchdog counts them as missing: a fault stop that
    holds, though the command the SYNC after the stall finds answers the sample before it (40 ms) or has
    gone stale (0.15 s, beyond the 0.1 s command timeout and within the drives' 0.25 s RPDO timeout, past
    which they fault by themselves); the fresh commands after it do not release it, only recover does."""
    events: list[tuple[str, str]] = []
    stalled: list[float] = []
    m: Cia402Master

    def answer(s: Sample) -> None:
        m.set_command([0.0, 0.0], stamp_ns=round(s.stamp * 1e9))
        if m.supervisor.watchdog.armed and not m.supervisor.holding and not stalled and not m.fault:
            time.sleep(stall)       # after the answer: the command the SYNC after the stall finds is as old
            stalled.append(time.monotonic())

    def event(level: str, text: str) -> None:
        events.append((level, text))
        if text.startswith("fault stop") and stalled and not stopped:
            stopped.append(time.monotonic())

    stopped: list[float] = []
    m = Cia402Master(load_hardware("nagai2011"), BusConfig("virtual", channel), on_sample=answer, on_event=event)
    try:
        m.configure()
        m.enable()
        for _ in range(5):
            wait(lambda: m.fault, 10.0, "a fault stop")
            if stalled:
                break
            m.recover()                 # a loaded host's own stall stopped it before the injected one
        assert stalled, f"stopped before the stall: {m.fault}"
        assert "timing watchdog" in m.fault and "never sent" in m.fault, m.fault
        # the stop is the injected stall's, at the SYNC after it (not a later stall of a loaded host)
        never_sent = re.search(r"the last (\d+) never sent", m.fault)
        assert never_sent is not None and int(never_sent[1]) >= 0.9 * stall / 1e-3, m.fault
        assert stopped and stopped[0] - stalled[0] < 0.05, (stopped, stalled, m.fault)
        assert m.counters.missed_cycles >= 20
        wait(lambda: all(d.state is DriveState.QUICK_STOP_ACTIVE for d in m.drives), 2.0, "the hold")
        assert any("fault stop: timing watchdog" in text for _, text in events)
        fault, n = m.fault, m.counters.commands
        wait(lambda: m.counters.commands > n + 300, 10.0, "fresh commands after the stop")
        assert m.fault == fault and all(d.state is DriveState.QUICK_STOP_ACTIVE for d in m.drives)
        m.recover()
        assert not m.fault
    finally:
        m.shutdown()


def test_a_take_over_that_falls_behind_holds_again_until_the_controller_keeps_up(sim: SimulatedHardware,
                                                                                 channel: str) -> None:
    """Wall clock, the chain in the cycle. After a fault stop and ~/recover the controller takes over on
    time, then falls 8 SYNCs behind (a restarted controller still cold): the take-over is lost, the
    drives hold again, and no fault is latched; once it answers on time again the drives follow it."""
    from collections import deque
    events: list[tuple[str, str]] = []
    stamps: deque[int] = deque(maxlen=9)
    mode = {"lag": 0, "answered": 0, "held": 0}
    m: Cia402Master

    def answer(s: Sample) -> None:
        stamps.append(round(s.stamp * 1e9))
        if mode["lag"] < 0:                                    # no controller: the watchdog stops
            return
        if m.supervisor.holding:                               # the recovery's hold
            mode["held"] = 1
        elif mode["held"]:                                     # the take-over's SYNCs: the hold has ended
            mode["answered"] += 1
        lag = mode["lag"] if mode["answered"] > 20 else 0      # on time into the take-over for 20 SYNCs, then behind
        if len(stamps) > lag:
            m.set_command([0.0, 0.0], stamp_ns=stamps[-1 - lag])

    m = Cia402Master(load_hardware("nagai2011"), BusConfig("virtual", channel), on_sample=answer,
                     on_event=lambda *e: events.append(e))
    try:
        m.configure()
        m.enable()
        for _ in range(5):
            wait(lambda: (m.supervisor.watchdog.armed and not m.supervisor.holding) or m.fault, 10.0,
                 "the loop established")
            if not m.fault:
                break
            m.recover()                 # a loaded host's own stall stopped it before the loop was established
        mode["lag"] = -1
        wait(lambda: m.fault, 5.0, "the watchdog's stop")
        for _ in range(5):
            mode.update(lag=8, answered=0, held=0)
            m.recover()
            wait(lambda: m.counters.take_overs_lost >= 1 or m.fault, 5.0, "a lost take-over or a stop")
            if m.counters.take_overs_lost:
                break                   # (else a loaded host's own stall stopped the take-over first: again)
        wait(lambda: m.counters.take_overs_lost >= 1, 5.0, "a lost take-over")
        assert not m.fault, m.fault
        lost = [text for _, text in events if "take-over lost" in text]
        assert lost and "a command answering a sample 8 SYNCs old" in lost[0], events
        wait(lambda: all(d.state is DriveState.QUICK_STOP_ACTIVE for d in m.drives), 2.0, "the hold")
        mode.update(lag=0)
        wait(lambda: all(d.state is DriveState.OPERATION_ENABLED for d in m.drives) or m.fault, 5.0,
             "following again")
        assert not m.fault or "never sent" in m.fault, m.fault    # (a stall of a loaded host may stop it)
    finally:
        m.shutdown()


# ------------------------------------------------------------------- other kinds of drive

def run(hw: HardwareSpec, syncs: int = 300, torque: float = 0.5) -> np.ndarray:
    """Bring the drives of ``hw`` up with the master (lockstep), command ``torque`` N m on actuator 1 from
    every sample for ``syncs`` SYNCs; the actuator positions of each sample."""
    channel = f"test-master-kinds-{next(_channels)}"
    sim = SimulatedHardware(hw, channel, 0.001, lockstep=True)
    sim.start()
    samples: list[Sample] = []
    m: Cia402Master

    def answer(s: Sample) -> None:
        samples.append(s)
        m.set_command([torque, 0.0], stamp_ns=round(s.stamp * 1e9))

    m = Cia402Master(hw, BusConfig("virtual", channel), lockstep=True, lockstep_wait=0.001, on_sample=answer)
    try:
        m.configure()
        m.enable()
        wait(lambda: len(samples) > syncs, 20.0, f"{syncs} lockstep samples")
        assert not m.fault, m.status().last_error
    finally:
        m.shutdown()
        sim.stop()
    assert sim.error is None, sim.error
    return np.array([s.position for s in samples[:syncs]])


def test_the_master_runs_the_localnode_drives_as_the_project_s_own() -> None:
    """Both RDJ-DA drives on canopen's LocalNode: the master's bring-up (NMT, SDO checks, the CiA 301
    mapping, 0x06 -> 0x07 -> 0x0F) and cycle work, and 0.5 N m on actuator 1 moves the joint as it moves
    it on the project's drives: each sample within two SYNCs of the same one there (the master takes a
    command that comes late in its cycle a SYNC later, and the two runs' threads differ in timing)."""
    hw = load_hardware("nagai2011")
    canopen_hw = replace(hw, profiles=(DriveProfile(implementation="canopen"),) * 2)
    assert all(isinstance(d, CanopenDrive) for d in SimulatedHardware(canopen_hw, "kinds", 0.001).drives)
    assert all(isinstance(d, SimDrive) for d in SimulatedHardware(hw, "kinds", 0.001).drives)
    ours, theirs = run(hw), run(canopen_hw)
    moved = ours[-1, 0] - ours[0, 0]
    assert moved > 0.05                                   # 0.5 N m on M ~ 0.012 kg m^2: tenths of a rad
    q, lo, hi = theirs[2:-2, 0], ours[:-4, 0], ours[4:, 0]       # (actuator 1 moves one way: monotonic)
    assert np.all((lo - 1e-9 <= q) & (q <= hi + 1e-9)), np.max(np.abs(theirs - ours))
    assert np.allclose(theirs[:, 1], ours[:, 1], atol=1e-3 * moved)   # actuator 2 on its spring, alike


@pytest.mark.parametrize("implementation", ["emulator", "canopen"])
def test_the_master_brings_up_a_minimal_dictionary_drive(implementation: str) -> None:
    profile = DriveProfile(implementation=implementation, dictionary="minimal")   # type: ignore[arg-type]
    positions = run(replace(load_hardware("nagai2011"), profiles=(profile,) * 2))
    assert positions[-1, 0] - positions[0, 0] > 0.05
