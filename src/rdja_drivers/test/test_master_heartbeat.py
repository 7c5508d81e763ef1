"""Heartbeats: the master sets each drive's producer (0x1017) and its consumer of the master's heartbeat
(0x1016), sends its own, and a drive whose heartbeat stops, that leaves NMT operational or that reboots is
a fault stop naming it, whatever its PDOs do. Lockstep: the heartbeats run on the simulated time."""

from __future__ import annotations

from dataclasses import replace

import can
from rdja_master_rig import RDJA, Rig

from rdja_drivers.master.bus import MasterError
from rdja_drivers.master.heartbeat import MASTER_NODE_ID
from rdja_drivers.master.timing import MasterTiming
from rdja_drivers.nmt import NMT_ENTER_PREOPERATIONAL
from rdja_drivers.sim.drive import NmtState, SimDrive

TIMING = MasterTiming(heartbeat_period=0.02, heartbeat_factor=3.0)      # lost after 60 ms


def test_the_bring_up_sets_the_drives_heartbeats_and_the_master_sends_its_own() -> None:
    with Rig(RDJA, timing=TIMING) as r:
        r.m.configure()
        r.run(0.2)
        for d in r.sim.drives:
            assert isinstance(d, SimDrive)
            assert d.heartbeat.producer_ms == 20
            assert d.heartbeat.entries[0] == (MASTER_NODE_ID << 16) | 60     # the master's, 3 x 20 ms
        st = r.m.status()
        # at most one producer period, and the SYNC in which the master sees the heartbeat frame arrive
        ages = [d.heartbeat_age for d in st.drives]
        assert all(0.0 <= age <= 0.02 + 1e-3 + 1e-9 for age in ages), ages
        assert not r.m.fault and not r.texts("error")
    for d in r.sim.drives:              # shut down on purpose: the drives no longer watch the master
        assert isinstance(d, SimDrive) and d.heartbeat.entries[0] == 0


def test_a_drive_pulled_off_the_bus_is_a_fault_stop_naming_it_within_the_heartbeat_bound() -> None:
    """The drives enabled and holding (the start-up hold: no controller, so no timing watchdog, which would
    see the samples stop within 20 SYNCs). Pulled off the bus, actuator 2 sends nothing: its missing TPDOs
    would take rpdo_timeout (250 SYNCs) to count, its heartbeat is lost heartbeat_factor x heartbeat_period
    after the last one, 60 ms."""
    with Rig(RDJA, timing=TIMING) as r:
        r.m.configure()
        r.m.enable()
        r.run(0.2)
        t0 = r.m.now
        r.sim.pull_off_bus("actuator2")
        r.wait(lambda: r.m.fault, 30.0, "the fault stop")
        assert r.m.fault.startswith("heartbeat of drive actuator2 (node 2) lost: none for "), r.m.fault
        t_stop = next(t for t, (lv, text) in zip(r.event_times, r.events, strict=True)
                      if text.startswith("fault stop"))
        assert t_stop - t0 <= TIMING.heartbeat_timeout + 2e-3, (t_stop - t0)    # the bound, a SYNC to see it
        assert t_stop - t0 >= TIMING.heartbeat_timeout - TIMING.heartbeat_period
        r.sim.pull_off_bus("actuator2", off=False)


def test_a_drive_that_leaves_operational_is_a_fault_stop_naming_it() -> None:
    """An NMT enter pre-operational for actuator 2 (another master, a drive's own reset of communication):
    its PDOs fall silent, its heartbeat says pre-operational: a fault stop naming it at once."""
    with Rig(RDJA, timing=TIMING, controller=lambda s: (0.0, 0.0)) as r:
        r.m.configure()
        r.m.enable()
        r.run(0.2)
        t0 = r.m.now
        with can.Bus(interface="virtual", channel=r.channel, receive_own_messages=False) as bus:
            bus.send(can.Message(arbitration_id=0x000, data=bytes([NMT_ENTER_PREOPERATIONAL, 2]),
                                 is_extended_id=False))
            r.wait(lambda: r.m.fault, 30.0, "the fault stop")
        assert r.m.fault == "drive actuator2 (node 2) is not in NMT operational: its heartbeat says pre-operational"
        t_stop = next(t for t, (lv, text) in zip(r.event_times, r.events, strict=True)
                      if text.startswith("fault stop"))
        assert t_stop - t0 <= TIMING.heartbeat_period + 2e-3


def test_a_drive_silent_in_pre_operational_is_a_fault_stop_naming_it_by_its_heartbeat() -> None:
    """Right after the bring-up, actuator 2 goes pre-operational (its PDOs fall silent) and then off the bus,
    before the master expects its heartbeat to say operational: no TPDO names it (its RPDO deadline, and so
    the count of missing TPDOs, is 1 s here), no state does; its heartbeat is lost heartbeat_factor x
    heartbeat_period after the last one, and that is the fault stop."""
    timing = MasterTiming(heartbeat_period=0.1, heartbeat_factor=3.0)
    with Rig(replace(RDJA, rpdo_timeout=1.0), timing=timing) as r:
        r.m.configure()
        drive = r.sim.drives[1]
        assert isinstance(drive, SimDrive)
        with can.Bus(interface="virtual", channel=r.channel, receive_own_messages=False) as bus:
            bus.send(can.Message(arbitration_id=0x000, data=bytes([NMT_ENTER_PREOPERATIONAL, 2]),
                                 is_extended_id=False))
            r.wait(lambda: drive.nmt is NmtState.PRE_OPERATIONAL, 10.0, "actuator2 pre-operational")
        t0 = r.m.now
        r.sim.pull_off_bus("actuator2")
        assert t0 < timing.heartbeat_timeout, t0           # (before its state is judged)
        r.wait(lambda: r.m.fault, 30.0, "the fault stop")
        assert r.m.fault.startswith("heartbeat of drive actuator2 (node 2) lost: none for "), r.m.fault
        t_stop = next(t for t, (lv, text) in zip(r.event_times, r.events, strict=True)
                      if text.startswith("fault stop"))
        assert t_stop - t0 <= timing.heartbeat_timeout + 2e-3, (t_stop - t0)
        r.sim.pull_off_bus("actuator2", off=False)


def test_an_enable_that_a_fault_stop_interrupts_fails_at_once_naming_the_stop() -> None:
    """Actuator 2 off the bus before the enable: it never reaches operation enabled, and its lost heartbeat
    (60 ms) latches a fault stop while the enable waits; the enable fails then, naming that stop, not after
    its 5 s timeout with the drives' states alone."""
    with Rig(RDJA, timing=TIMING) as r:
        r.m.configure()
        r.run(0.1)
        r.sim.pull_off_bus("actuator2")
        t0 = r.m.now
        try:
            r.m.enable(timeout=5.0)
        except MasterError as exc:
            text = str(exc)
        else:
            raise AssertionError("enabled with a drive off the bus")
        assert "a fault stop latched after" in text and "heartbeat of drive actuator2 (node 2) lost" in text, text
        assert r.m.now - t0 < 1.0, (r.m.now - t0)          # simulated s: the heartbeat bound, not the timeout
        r.sim.pull_off_bus("actuator2", off=False)
