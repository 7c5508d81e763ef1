"""The second kind of emulated drive, on the ``canopen`` library's LocalNode: brought up by plain SDO writes
from a ``canopen`` client over a python-can virtual bus, run in CST through its PDOs, and its own SDO
server's answers (segmented transfers, the minimal dictionary's aborts)."""

from __future__ import annotations

import itertools
import struct
import time
from collections.abc import Iterator

import can
import canopen
import pytest
from canopen.objectdictionary import ODRecord, ODVariable
from canopen.sdo import SdoAbortedError

from rdja_drivers.cia402 import DriveState, decode_statusword
from rdja_drivers.eds import GENERIC_EDS, resolve_eds
from rdja_drivers.hardware import load_hardware
from rdja_drivers.object_dictionary import OBJECTS
from rdja_drivers.pdo import mapping_entry
from rdja_drivers.sdo import SDO_ABORT
from rdja_drivers.sim.canopen_drive import CanopenDrive
from rdja_drivers.sim.drive import NmtState
from rdja_drivers.sim.drive_host import DriveHost
from rdja_drivers.sim.probe import DriveProbe
from rdja_drivers.sim.profile import MINIMAL_EDS, DriveProfile

RDJA = load_hardware("nagai2011")
T = 1e-3
_channels = itertools.count()


@pytest.fixture
def bus_drive() -> Iterator[tuple[canopen.RemoteNode, can.BusABC, CanopenDrive]]:
    """A CanopenDrive alone on a virtual bus, a canopen client (RemoteNode) and a raw bus beside it."""
    channel = f"test-canopen-drive-{next(_channels)}"
    drive = CanopenDrive(RDJA.drives[0], T)
    host = DriveHost([drive], channel, inertia=1e-4, damping=1e-6)
    host.start()
    network = canopen.Network()
    network.connect(interface="virtual", channel=channel)
    node = network.add_node(1, str(resolve_eds(GENERIC_EDS)))
    raw = can.Bus(interface="virtual", channel=channel)
    try:
        yield node, raw, drive
    finally:
        raw.shutdown()
        network.disconnect()
        host.stop()
    assert host.error is None, host.error


def _write(node: canopen.RemoteNode, name: str, value: int) -> None:
    o = OBJECTS[name]
    node.sdo.download(o.index, o.subindex, o.pack(value))


def _read(node: canopen.RemoteNode, name: str) -> int:
    o = OBJECTS[name]
    return o.unpack(node.sdo.upload(o.index, o.subindex))


def test_the_localnode_drive_is_brought_up_by_plain_sdo_writes_and_runs_cst(
        bus_drive: tuple[canopen.RemoteNode, can.BusABC, CanopenDrive]) -> None:
    """The bring-up a master does, by hand: device checks, the CiA 301 mapping order, mode, NMT start,
    controlword 0x06 -> 0x07 -> 0x0F (by SDO, read back in 0x6041); then a torque in RPDO1 acts from the
    next SYNC and TPDO1 reports it, and the free shaft turns."""
    node, raw, drive = bus_drive
    node.nmt.send_command(0x80)
    assert _read(node, "device_type") & 0xFFFF == 402
    assert _read(node, "supported_modes") >> 9 & 1                     # cst
    assert _read(node, "rated_torque") == 346
    for comm, mapping, cob, objs, ttype in ((0x1400, 0x1600, 0x201, ("target_torque",), 1),
                                            (0x1800, 0x1A00, 0x181, ("statusword", "position_actual",
                                                                     "torque_actual"), 1)):
        node.sdo.download(comm, 1, struct.pack("<I", cob | 0x80000000))
        node.sdo.download(mapping, 0, b"\x00")
        for i, name in enumerate(objs, start=1):
            node.sdo.download(mapping, i, struct.pack("<I", mapping_entry(OBJECTS[name])))
        node.sdo.download(mapping, 0, bytes([len(objs)]))
        node.sdo.download(comm, 2, bytes([ttype]))
        node.sdo.download(comm, 1, struct.pack("<I", cob))
    _write(node, "modes_of_operation", 10)
    assert _read(node, "modes_of_operation_display") == 10
    node.nmt.send_command(0x01)
    for cw, state in ((0x06, DriveState.READY_TO_SWITCH_ON), (0x07, DriveState.SWITCHED_ON),
                      (0x0F, DriveState.OPERATION_ENABLED)):
        _write(node, "controlword", cw)
        assert decode_statusword(_read(node, "statusword")) is state
    assert drive.nmt is NmtState.OPERATIONAL
    raw.send(can.Message(arbitration_id=0x201, data=struct.pack("<h", 100), is_extended_id=False))
    reports = []
    for _ in range(60):                                                # 60 SYNCs, 2 ms apart
        raw.send(can.Message(arbitration_id=0x080, data=b"", is_extended_id=False))
        msg = raw.recv(timeout=1.0)
        while msg is not None and msg.arbitration_id != 0x181:
            msg = raw.recv(timeout=1.0)
        assert msg is not None, "no TPDO1 after a SYNC"
        reports.append(struct.unpack("<Hih", msg.data))
        time.sleep(0.002)
    assert all(decode_statusword(sw) is DriveState.OPERATION_ENABLED for sw, _, _ in reports)
    assert reports[0][2] == 0 and reports[-1][2] == 100                # latched on the SYNC after it
    assert reports[-1][1] > reports[1][1] + 100                        # the shaft turned (counts)


def test_its_sdo_server_is_canopen_s(bus_drive: tuple[canopen.RemoteNode, can.BusABC, CanopenDrive]) -> None:
    """A segmented download (the project's emulator refuses those) writes like an expedited one; what the
    dictionary lacks or refuses is aborted by canopen's server with the CiA 301 code."""
    node, _, drive = bus_drive
    node.sdo.download(0x6072, 0, struct.pack("<H", 1500), force_segment=True)
    assert drive.device.motion.max_torque == 1500
    for index, sub, data, code in ((0x2000, 0, b"\x00", SDO_ABORT["no_object"]),
                                   (0x6041, 0, b"\x00\x00", SDO_ABORT["read_only"]),
                                   (0x6060, 0, b"\x03", SDO_ABORT["range"]),       # (the drive's own check)
                                   (0x6072, 0, struct.pack("<H", 2001), SDO_ABORT["range"]),
                                   (0x6060, 0, b"\x0a\x00", SDO_ABORT["length"])):
        with pytest.raises(SdoAbortedError) as info:
            node.sdo.download(index, sub, data)
        assert info.value.code == code, (hex(index), hex(info.value.code))


def test_the_minimal_localnode_drive_lacks_the_optional_sub_indices() -> None:
    """Frame by frame: the same aborts as the project's minimal drive, from canopen's server."""
    for profile, code in ((DriveProfile(dictionary="minimal"), SDO_ABORT["no_subindex"]), (DriveProfile(), None)):
        p = DriveProbe(CanopenDrive(RDJA.drives[0], T, profile=profile))
        assert p.abort(0x1401, 3, struct.pack("<H", 0)) == code
        assert p.abort(0x1400, 5, struct.pack("<H", 250)) == code
    assert DriveProbe(CanopenDrive(RDJA.drives[0], T, profile=DriveProfile(dictionary="minimal"))).abort(
        0x607D, 1, struct.pack("<i", 0)) == SDO_ABORT["no_object"]


def test_the_localnode_drive_keeps_the_cia402_behaviour_of_its_profile() -> None:
    """The same CiA 402 application as the project's drive: a fault reaction without EMCY, heartbeats at
    the producer time (canopen's NMT slave), the RPDO deadline, a reset node's boot-up."""
    d = CanopenDrive(RDJA.drives[0], T, profile=DriveProfile(fault="reaction", emcy=False))
    p = DriveProbe(d)
    p.configure("target_torque", ("statusword", "position_actual", "torque_actual"), 10, deadline_ms=100)
    p.write(0x1017, 0, struct.pack("<H", 100))
    p.enable()
    assert d.state is DriveState.OPERATION_ENABLED
    assert d.poll(1.0) == [(0x701, b"\x05")] and d.poll(1.05) == [] and d.poll(1.1) == [(0x701, b"\x05")]
    p.send(0x201, struct.pack("<h", 100), 1.1)
    (cob, data), = d.sync(1.101, 0.0, 0.0)
    assert cob == 0x181 and struct.unpack("<Hih", data)[2] == 0
    assert d.poll(1.15) == []
    out = d.poll(1.21)                                      # 110 ms without RPDO1: the deadline
    assert d.state is DriveState.FAULT_REACTION_ACTIVE and not [f for f in out if f[0] == 0x81]
    assert p.read_object("error_code") == 0x8250
    d.poll(1.24)
    assert d.state is DriveState.FAULT
    assert p.nmt(0x81) == [(0x701, b"\x00")]                  # reset node: boot-up, then pre-operational
    assert d.nmt is NmtState.PRE_OPERATIONAL and d.state is DriveState.SWITCH_ON_DISABLED
    assert p.read(0x1017) == b"\x00\x00" and p.read(0x1400, 1) == struct.pack("<I", 0x201)


def test_the_minimal_eds_is_a_readable_canopen_dictionary() -> None:
    od = canopen.import_od(str(resolve_eds(MINIMAL_EDS)), 1)
    record, option = od[0x1400], od[0x605A]
    assert isinstance(record, ODRecord) and isinstance(option, ODVariable)
    assert 0x607D not in od and list(record.subindices) == [0, 1, 2] and option.access_type == "const"
