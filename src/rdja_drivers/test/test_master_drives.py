"""The master against CiA 402 drives that do only what the standard obliges (the emulators' vendor profiles),
in lockstep: a fault shown by the statusword alone, a drive that lacks the optional entries (the minimal
dictionary), a drive that acknowledges a mode and stays where it was, and the timeouts' reports."""

from __future__ import annotations

import re

import pytest
from rdja_master_rig import RDJA, Rig, rdja_with

from rdja_drivers.cia402 import DriveState
from rdja_drivers.eds import check_hardware_eds, resolve_eds
from rdja_drivers.master import BusConfig, Cia402Master, MasterError
from rdja_drivers.master.timing import MasterTiming
from rdja_drivers.sim.profile import MINIMAL_EDS, DriveProfile

FAULT = DriveState.FAULT


def test_a_fault_shown_by_the_statusword_alone_latches_the_stop_until_recover() -> None:
    """Actuator 2 passes through Fault reaction active (20 ms) into Fault and sends no EMCY (CiA 402 does not
    oblige one): the master latches the fault stop at Fault reaction active, powers the other drive off
    (fault_reaction limp), reports ERROR naming the drive and its statusword, reads 0x603F by SDO off the
    cycle and reports the code when it answers; the faulted drive is never reset by the master (before,
    it reset it itself within a SYNC and enabled it again), only ~/recover does."""
    hw = rdja_with((DriveProfile(), DriveProfile(fault="reaction", emcy=False)))
    with Rig(hw, controller=lambda s: (0.0, 0.0)) as r:
        r.m.configure()
        r.m.enable()
        r.run(0.3)                                           # the drives follow the controller
        assert not r.m.fault and r.sim.drives[1].state is DriveState.OPERATION_ENABLED
        r.sim.inject_fault("actuator2")
        r.wait(lambda: r.m.fault, 10.0, "the fault stop")
        assert r.m.fault == "drive actuator2 (node 2) faulted", r.m.fault
        errors = r.texts("error")
        assert any(re.fullmatch(r"drive actuator2 \(node 2\): fault reaction active \(statusword 0x[0-9A-F]{2}1F\), "
                                r"no EMCY: error code 0x603F requested by SDO", t) for t in errors), errors
        r.wait(lambda: any("0x603F = 0x2310" in t for t in r.texts("error")), 10.0, "the error code read by SDO")
        code = next(t for t in r.texts("error") if "0x603F = 0x2310" in t)
        assert code.startswith("drive actuator2 (node 2): error code 0x603F = 0x2310 (continuous over-current)")
        r.run(0.5)                                           # 25 times the fault reaction
        assert r.sim.drives[1].state is FAULT and r.sim.drives[0].state is DriveState.SWITCH_ON_DISABLED
        assert r.m.fault and [d.state for d in r.m.drives] == [DriveState.SWITCH_ON_DISABLED, FAULT]
        st = r.m.status()
        assert st.drives[1].error_code == "0x2310 (continuous over-current)" and st.drives[1].state == "fault"
        r.m.recover()                     # ~/recover: fault reset, enabled (the controller's command releases the hold)
        assert not r.m.fault and r.sim.drives[1].state in (DriveState.QUICK_STOP_ACTIVE, DriveState.OPERATION_ENABLED)


@pytest.mark.parametrize("eds", ["given", "none"])
@pytest.mark.parametrize("implementation", ["emulator", "canopen"])
def test_a_minimal_drive_is_brought_up_by_what_it_has_and_what_is_lost_is_said(eds: str, implementation: str) -> None:
    """Drives whose PDO records end at sub-index 2 (no RPDO deadline, no inhibit time), without 0x607D and
    with 0x605A fixed at 6: with their EDS the master writes nothing they lack; without one it tolerates
    "sub-index/object does not exist" on the optional entries; either way it warns once per entry, naming the
    drive, the entry and what is lost, and the drives run the joint (0.5 N m moves it)."""
    profile = DriveProfile(implementation=implementation, dictionary="minimal")  # type: ignore[arg-type]
    hw = rdja_with((profile, profile), eds=resolve_eds(MINIMAL_EDS) if eds == "given" else None)
    if eds == "given":
        notes = check_hardware_eds(hw)
        assert any("drive actuator1 (node 1)" in n and "has no 0x1400:5" in n for n in notes), notes
        assert any("has no 0x607D:1 (position_limit_min)" in n for n in notes), notes
    with Rig(hw, controller=lambda s: (0.5, 0.0)) as r:
        r.m.configure()
        r.m.enable()
        r.run(0.3)
        assert not r.m.fault, r.m.status().last_error
        q = [s.position[0] for s in r.samples]
    assert q[-1] - q[0] > 0.05                               # 0.5 N m on M ~ 0.012 kg m^2: tenths of a rad
    warns = r.texts("warn")
    how = "its EDS .*cia402_minimal.eds lists no" if eds == "given" else "it has no"
    for drive in ("actuator1 (node 1)", "actuator2 (node 2)"):
        for entry, lost in (("0x1400:5", "no RPDO deadline monitoring"), ("0x607D:1", "no software position limits")):
            pattern = rf"drive {re.escape(drive)}: {how} {re.escape(entry)} .*{lost}"
            assert sum(bool(re.match(pattern, w)) for w in warns) == 1, (pattern, warns)
    if eds == "none":
        assert any("SDO abort 0x06090011: sub-index does not exist" in w for w in warns), warns
    assert not r.texts("error")


def test_a_drive_that_acknowledges_a_mode_and_stays_where_it_was_is_named_with_both_values() -> None:
    """0x6060 = 10 written, 0x6061 still 0 (the drive refuses CST): configure fails naming the drive and both
    modes after state_timeout, and the bus is down again."""
    hw = rdja_with((DriveProfile(refused_modes=(10,)), DriveProfile()))
    channel = "test-master-drives-refused"
    from rdja_drivers.sim.simulated_hardware import SimulatedHardware
    sim = SimulatedHardware(hw, channel, 1e-3)
    sim.start()
    try:
        m = Cia402Master(hw, BusConfig("virtual", channel), timing=MasterTiming(state_timeout=0.1))
        with pytest.raises(MasterError, match=r"drive actuator1 \(node 1\) did not switch modes of operation: 0x6060 = "
                                              r"10 \(cyclic synchronous torque\) written, 0x6061 shows 0 \(none\) "
                                              r"after 0\.1 s"):
            m.configure()
        assert m.bus_state == "down" and not m.cycle_running
    finally:
        sim.stop()


def test_a_silent_drive_is_named_with_the_object_and_the_time_waited() -> None:
    """No drive on the bus: the first SDO names the drive, the object and the time it waited (timeout x
    tries), and the bring-up is tried bringup_retries times more before configure fails."""
    events: list[tuple[str, str]] = []
    m = Cia402Master(RDJA, BusConfig("virtual", "test-master-drives-silent"), on_event=lambda *e: events.append(e),
                     timing=MasterTiming(sdo_timeout=0.02, sdo_retries=2, bringup_retries=1))
    with pytest.raises(MasterError, match=r"drive actuator1 \(node 1\) does not answer SDO \(device_type 0x1000\): "
                                          r"no answer within 0\.02 s x 2 tries \(0\.04 s\)"):
        m.configure()
    assert [t for lv, t in events if lv == "warn" and t.startswith("bring-up 1 of 2 failed")], events
    assert m.bus_state == "down"


@pytest.mark.parametrize(("timing", "message"), [
    (MasterTiming(sdo_timeout=0.0), r"sdo_timeout must be in \[0\.001, 60\], got 0\.0"),
    (MasterTiming(state_timeout=float("nan")), r"state_timeout must be in \[0\.01, 600\], got nan"),
    (MasterTiming(heartbeat_factor=1.0), r"heartbeat_factor must be in \[1\.5, 100\], got 1\.0"),
    (MasterTiming(sdo_retries=0), r"sdo_retries must be in \[1, 100\], got 0"),
    (MasterTiming(bringup_retries=-1), r"bringup_retries must be in \[0, 100\], got -1"),
    (MasterTiming(heartbeat_period=0.0005), r"heartbeat_period must be 0 \(off\) or in \[0\.001, 65\.535\] s"),
    (MasterTiming(heartbeat_period=20.0, heartbeat_factor=5.0),
     r"heartbeat_period x heartbeat_factor = 100 s does not fit the drives' consumer heartbeat time \(0x1016"),
])
def test_timings_out_of_range_are_refused_naming_the_figure(timing: MasterTiming, message: str) -> None:
    """A timeout, a try count or a heartbeat out of its range (or a consumer time 0x1016 cannot hold) is refused
    when the master is made, naming the figure; nothing is opened."""
    with pytest.raises(ValueError, match=message):
        Cia402Master(RDJA, BusConfig("virtual", "test-master-drives-timing"), timing=timing)
