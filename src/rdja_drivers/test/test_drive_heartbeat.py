"""Heartbeats of the emulated drives (the CiA 301 heartbeat protocol): the producer (0x1017) frame by frame and on a
python-can virtual bus, the consumer (0x1016) whose missing heartbeat faults the drive (EMCY 0x8130), and
a drive pulled off the bus that stops its motor by itself."""

from __future__ import annotations

import itertools
import struct
import time

import can
import pytest

from rdja_drivers.cia402 import DriveState
from rdja_drivers.hardware import load_hardware
from rdja_drivers.sdo import SDO_ABORT
from rdja_drivers.sim.drive import NmtState, SimDrive
from rdja_drivers.sim.drive_host import DriveHost
from rdja_drivers.sim.probe import DriveProbe
from rdja_drivers.sim.profile import DriveProfile

RDJA = load_hardware("nagai2011")
T = 1e-3
TPDO1 = ("statusword", "position_actual", "torque_actual")
MASTER = 0x7F                                                   # the master's node id in these tests
_channels = itertools.count()


def enabled(profile: DriveProfile | None = None, deadline_ms: int | None = 250) -> tuple[SimDrive, DriveProbe]:
    d = SimDrive(RDJA.drives[0], T, profile=profile)
    p = DriveProbe(d)
    p.configure("target_torque", TPDO1, 10, deadline_ms=deadline_ms)
    p.enable()
    return d, p


def test_the_producer_sends_the_nmt_state_every_producer_time() -> None:
    d = SimDrive(RDJA.drives[0], T)
    p = DriveProbe(d)
    assert d.poll(0.0) == []                                    # 0x1017 = 0: no heartbeat
    p.write(0x1017, 0, struct.pack("<H", 100))
    assert p.read(0x1017) == struct.pack("<H", 100)
    assert d.poll(1.000) == [(0x701, bytes([0x7F]))]             # pre-operational
    assert d.poll(1.099) == []
    p.nmt(0x01)
    assert d.poll(1.100) == [(0x701, bytes([0x05]))]             # operational
    p.nmt(0x02)
    assert d.poll(1.2001) == [(0x701, bytes([0x04]))]            # stopped: the heartbeat goes on
    assert p.nmt(0x82) == [(0x701, b"\x00")]                     # reset communication: boot-up, 0x1017 = 0
    assert d.poll(1.300) == []


def test_a_missing_heartbeat_of_a_consumed_node_faults_the_drive() -> None:
    """0x1016 sub 1 = node 0x7F, 50 ms: the watch starts at its first heartbeat; 50 ms without one is a
    heartbeat event: EMCY 0x8130 (error register: communication), 0x603F = 0x8130, Fault, no torque."""
    d, p = enabled(deadline_ms=None)
    p.write(0x1016, 1, struct.pack("<I", MASTER << 16 | 50))
    assert p.read(0x1016, 0) == b"\x02" and p.read(0x1016, 1) == struct.pack("<I", MASTER << 16 | 50)
    assert d.poll(5.0) == []                                    # no heartbeat yet: not watched
    for k in range(10):                                         # a master beating every 40 ms
        p.send(0x700 + MASTER, b"\x05", 5.0 + 0.04 * k)
        assert d.poll(5.0 + 0.04 * k + 0.03) == []
    assert d.state is DriveState.OPERATION_ENABLED
    out = d.poll(5.36 + 0.051)                                  # the last one at 5.36 s: 51 ms ago
    assert [(cob, struct.unpack_from("<HB", data)) for cob, data in out if cob == 0x81] == [(0x81, (0x8130, 0x11))]
    assert d.state is DriveState.FAULT and p.read_object("error_code") == 0x8130
    assert d.motor_torque(0.0, 0.0, 1e-4) == 0.0
    assert d.poll(5.5) == []                                    # one event per loss
    p.send(0x700 + MASTER, b"\x05", 5.6)                         # the master is back: watched again
    assert d.poll(5.64) == [] and len(d.poll(5.66)) == 1


def test_a_consumer_heartbeat_fault_takes_the_profile_s_fault_path() -> None:
    d, p = enabled(DriveProfile(fault="reaction", emcy=False), deadline_ms=None)
    p.write(0x1016, 1, struct.pack("<I", MASTER << 16 | 50))
    p.send(0x700 + MASTER, b"\x05", 0.0)
    assert d.poll(0.06) == []                                   # no EMCY (the profile sends none) ...
    assert d.state is DriveState.FAULT_REACTION_ACTIVE and p.read_object("error_code") == 0x8130
    d.poll(0.09)
    assert d.state is DriveState.FAULT


def test_consumer_entries_follow_the_cia301_rules() -> None:
    p = DriveProbe(SimDrive(RDJA.drives[0], T))
    p.write(0x1016, 1, struct.pack("<I", 0x05 << 16 | 100))
    assert p.abort(0x1016, 2, struct.pack("<I", 0x05 << 16 | 200)) == SDO_ABORT["incompatible"]   # the same node
    assert p.abort(0x1016, 2, struct.pack("<I", 0x06 << 16 | 200)) is None
    assert p.abort(0x1016, 0, b"\x01") == SDO_ABORT["read_only"]
    assert p.abort(0x1016, 3, struct.pack("<I", 0)) == SDO_ABORT["no_subindex"]                    # two entries
    minimal = DriveProbe(SimDrive(RDJA.drives[0], T, profile=DriveProfile(dictionary="minimal")))
    assert minimal.read(0x1016, 0) == b"\x01"


def test_a_drive_pulled_off_the_bus_says_nothing_and_stops_by_itself() -> None:
    """Off the bus it answers no SDO, sends no TPDO, EMCY or heartbeat; its RPDO deadline (250 ms) still
    runs out and faults it, so the motor stops; back on the bus it says why (0x603F = 0x8250)."""
    d, p = enabled()
    p.write(0x1017, 0, struct.pack("<H", 100))
    p.send(0x201, struct.pack("<h", 500), 1.0)
    assert d.sync(1.001, 0.0, 0.0) != [] and d.motor_torque(0.0, 0.0, 1e-4) > 0.0
    d.pull_off_bus()
    assert d.receive(0x601, bytes([0x40, 0x41, 0x60, 0, 0, 0, 0, 0]), 1.01) == []
    assert d.sync(1.002, 0.0, 0.0) == [] and d.poll(1.1) == [] and d.inject_fault(0x2310, 1.1) == []
    assert d.state is DriveState.FAULT and d.motor_torque(0.0, 0.0, 1e-4) == 0.0
    d.pull_off_bus(False)
    assert p.read_object("error_code") == 0x2310
    d, p = enabled()
    p.send(0x201, struct.pack("<h", 500), 1.0)
    d.pull_off_bus()
    assert d.poll(1.24) == [] and d.state is DriveState.OPERATION_ENABLED
    assert d.poll(1.26) == [] and d.state is DriveState.FAULT      # the deadline, silently
    d.pull_off_bus(False)
    assert p.read_object("error_code") == 0x8250 and d.nmt is NmtState.OPERATIONAL
    from rdja_drivers.sim.simulated_hardware import SimulatedHardware

    sim = SimulatedHardware(RDJA, "off-bus", T, lockstep=True)          # the simulation's way, by name
    sim.pull_off_bus("actuator2")
    assert [d.on_bus for d in sim.drives] == [True, False]
    with pytest.raises(KeyError, match="no drive named 'actuator3'"):
        sim.pull_off_bus("actuator3")


def test_heartbeats_on_a_python_can_virtual_bus() -> None:
    """A drive on a bus of its own: its heartbeat every 50 ms on COB-ID 0x701 (the period itself is checked
    frame by frame above: wall-clock delivery jitters); pulled off, none."""
    channel = f"test-heartbeat-{next(_channels)}"
    d = SimDrive(RDJA.drives[0], T)
    DriveProbe(d).write(0x1017, 0, struct.pack("<H", 50))
    with DriveHost([d], channel), can.Bus(interface="virtual", channel=channel) as bus:
        seen = []
        end = time.monotonic() + 1.0
        while time.monotonic() < end:
            msg = bus.recv(timeout=0.1)
            if msg is not None and msg.arbitration_id == 0x701:
                seen.append(msg.timestamp)
        d.pull_off_bus()
        time.sleep(0.05)
        while bus.recv(timeout=0.0) is not None:
            pass
        after = [m for m in iter(lambda: bus.recv(timeout=0.3), None) if m.arbitration_id == 0x701]
    assert 10 <= len(seen) <= 21, seen                          # 20 in 1 s (a loaded host delays some)
    assert after == []


@pytest.mark.parametrize("node", [0, MASTER])
def test_nmt_and_heartbeats_reach_every_drive_of_the_simulation(node: int) -> None:
    """The simulated hardware hands NMT and every node's heartbeat to all its drives (their consumers)."""
    from rdja_drivers.sim.simulated_hardware import SimulatedHardware

    sim = SimulatedHardware(RDJA, "heartbeats", T, lockstep=True)
    sim.deliver = lambda frames: None
    for d in sim.drives:
        DriveProbe(d).write(0x1016, 1, struct.pack("<I", MASTER << 16 | 50))
    if node:
        sim.frame(0x700 + MASTER, b"\x05", 0.0)
        for _ in range(60):
            sim.frame(0x080, b"", 0.0)
            sim.after_sync()
        assert all(d.state is DriveState.FAULT for d in sim.drives)
    else:
        sim.frame(0x000, bytes([0x01, 0x00]), 0.0)
        assert all(d.nmt is NmtState.OPERATIONAL for d in sim.drives if isinstance(d, SimDrive))
