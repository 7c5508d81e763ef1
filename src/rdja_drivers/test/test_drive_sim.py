"""The CiA 402 drive emulator, driven frame by frame: SDO server, PDO rules, state machine, CST/CSP, EMCY,
RPDO deadline monitoring."""

from __future__ import annotations

import math
import struct

import pytest

from rdja_drivers.cia402 import DriveState, decode_statusword
from rdja_drivers.hardware import MODES, ArmSimSpec, load_hardware
from rdja_drivers.object_dictionary import OBJECTS
from rdja_drivers.pdo import mapping_entry
from rdja_drivers.sdo import SDO_ABORT
from rdja_drivers.sim.drive import DEVICE_TYPE, NmtState, SimDrive

RDJA = load_hardware("nagai2011")
ARM = load_hardware("salvucci2013")
T = 1e-3


def sdo_write(d: SimDrive, index: int, sub: int, data: bytes, t: float = 0.0) -> bytes:
    n = len(data)
    req = bytes([0x23 | ((4 - n) << 2), index & 0xFF, index >> 8, sub]) + data.ljust(4, b"\x00")
    out = d.receive(0x600 + d.id, req, t)
    return out[0][1]


def sdo_read(d: SimDrive, index: int, sub: int = 0) -> bytes:
    return d.receive(0x600 + d.id, bytes([0x40, index & 0xFF, index >> 8, sub, 0, 0, 0, 0]), 0.0)[0][1]


def abort_code(resp: bytes) -> int:
    assert resp[0] == 0x80, resp.hex()
    return int(struct.unpack_from("<I", resp, 4)[0])


def configure(d: SimDrive, rpdo1: str, tpdo1: tuple[str, ...], timeout_ms: int = 0) -> None:
    """What the master writes: RPDO1 synchronous, RPDO2 = controlword asynchronous, TPDO1 on every SYNC."""
    for comm, mapping, cob, objs, ttype, timer in (
            (0x1400, 0x1600, 0x200, (rpdo1,), 1, timeout_ms), (0x1401, 0x1601, 0x300, ("controlword",), 255, 0),
            (0x1800, 0x1A00, 0x180, tpdo1, 1, 0)):
        cob_id = cob + d.id
        assert sdo_write(d, comm, 1, struct.pack("<I", cob_id | 0x80000000))[0] == 0x60
        assert sdo_write(d, mapping, 0, b"\x00")[0] == 0x60
        for i, name in enumerate(objs, start=1):
            assert sdo_write(d, mapping, i, struct.pack("<I", mapping_entry(OBJECTS[name])))[0] == 0x60
        assert sdo_write(d, mapping, 0, bytes([len(objs)]))[0] == 0x60
        assert sdo_write(d, comm, 2, bytes([ttype]))[0] == 0x60
        assert sdo_write(d, comm, 5, struct.pack("<H", timer))[0] == 0x60
        assert sdo_write(d, comm, 1, struct.pack("<I", cob_id))[0] == 0x60


def controlword(d: SimDrive, cw: int, t: float = 0.0) -> list[tuple[int, bytes]]:
    return d.receive(0x300 + d.id, struct.pack("<H", cw), t)


def enabled_cst_drive() -> SimDrive:
    d = SimDrive(RDJA.drives[0], T)
    configure(d, "target_torque", ("statusword", "position_actual", "torque_actual"), timeout_ms=250)
    assert sdo_write(d, 0x6060, 0, bytes([10]))[0] == 0x60
    d.receive(0x000, bytes([0x01, d.id]), 0.0)
    for cw in (0x06, 0x07, 0x0F):
        controlword(d, cw)
    assert d.state is DriveState.OPERATION_ENABLED
    return d


def test_sdo_server_answers_what_the_master_asks() -> None:
    d = SimDrive(RDJA.drives[0], T)
    assert struct.unpack_from("<I", sdo_read(d, 0x1000), 4)[0] == DEVICE_TYPE
    assert struct.unpack_from("<I", sdo_read(d, 0x6076), 4)[0] == 346                  # rated torque, mN m
    assert struct.unpack_from("<I", sdo_read(d, 0x6502), 4)[0] & (1 << 9)                # cst supported
    assert sdo_write(d, 0x6060, 0, bytes([10]))[:4] == bytes([0x60, 0x60, 0x60, 0])
    assert sdo_read(d, 0x6060)[4] == 10 and sdo_read(d, 0x6061)[4] == 10


@pytest.mark.parametrize(("index", "sub", "data", "code"), [
    (0x6060, 0, bytes([3]), SDO_ABORT["range"]),            # profile velocity: not supported
    (0x6041, 0, b"\x00\x00", SDO_ABORT["read_only"]),
    (0x6076, 0, b"\x00\x00\x00\x00", SDO_ABORT["read_only"]),
    (0x2000, 0, b"\x00", SDO_ABORT["no_object"]),
    (0x6060, 5, b"\x00", SDO_ABORT["no_subindex"]),
    (0x6060, 0, b"\x0a\x00", SDO_ABORT["length"]),
    (0x6072, 0, struct.pack("<H", 2001), SDO_ABORT["range"]),   # beyond the motor's limit
    (0x60E4, 1, b"\x00\x00\x00\x00", SDO_ABORT["no_object"]),  # no joint encoder on this drive
])
def test_sdo_server_refuses_with_abort_codes(index: int, sub: int, data: bytes, code: int) -> None:
    assert abort_code(sdo_write(SimDrive(RDJA.drives[0], T), index, sub, data)) == code


def test_segmented_transfers_and_garbage_are_refused() -> None:
    d = SimDrive(RDJA.drives[0], T)
    seg = d.receive(0x601, bytes([0x21, 0x08, 0x10, 0, 20, 0, 0, 0]), 0.0)[0][1]
    assert abort_code(seg) == SDO_ABORT["command"]
    assert abort_code(d.receive(0x601, bytes([0xE0, 0x41, 0x60, 0, 0, 0, 0, 0]), 0.0)[0][1]) == SDO_ABORT["command"]
    assert abort_code(d.receive(0x601, b"\x40\x41", 0.0)[0][1]) == SDO_ABORT["command"]


def test_pdo_mapping_follows_the_cia301_rules() -> None:
    d = SimDrive(RDJA.drives[0], T)
    tpdo1_map = 0x1A00
    # TPDO1 is valid after a reset: its mapping cannot change until it is invalidated.
    assert abort_code(sdo_write(d, tpdo1_map, 0, b"\x00")) == SDO_ABORT["incompatible"]
    sdo_write(d, 0x1800, 1, struct.pack("<I", 0x80000181))
    assert sdo_write(d, tpdo1_map, 0, b"\x00")[0] == 0x60
    entry = struct.pack("<I", mapping_entry(OBJECTS["position_actual"]))
    for sub in (1, 2, 3):
        assert sdo_write(d, tpdo1_map, sub, entry)[0] == 0x60
    assert abort_code(sdo_write(d, tpdo1_map, 0, b"\x03")) == SDO_ABORT["pdo_length"]       # 12 bytes
    bad = struct.pack("<I", mapping_entry(OBJECTS["target_torque"]))
    assert abort_code(sdo_write(d, tpdo1_map, 1, bad)) == SDO_ABORT["not_mappable"]          # an RPDO object
    wrong_len = struct.pack("<I", 0x60640010)
    assert abort_code(sdo_write(d, tpdo1_map, 1, wrong_len)) == SDO_ABORT["not_mappable"]    # 16 of 32 bits
    encoder = struct.pack("<I", mapping_entry(OBJECTS["additional_position"]))
    assert abort_code(sdo_write(d, tpdo1_map, 1, encoder)) == SDO_ABORT["not_mappable"]      # no encoder here
    assert abort_code(sdo_write(d, 0x1800, 2, bytes([245]))) == SDO_ABORT["range"]          # reserved type


def test_cst_cycle_latches_on_sync_and_reports_on_sync() -> None:
    d = enabled_cst_drive()
    s = d.spec
    d.receive(0x201, struct.pack("<h", 1000), 0.0005)          # synchronous: acts from the next SYNC
    assert d.motor_torque(0.0, 0.0, 1e-4) == 0.0
    theta = 0.1                                                 # shaft angle at the SYNC, rad
    out = d.sync(0.001, theta, 0.0)
    assert d.motor_torque(theta, 0.0, 1e-4) == pytest.approx(s.rated_torque)    # 1000 thousandths
    (cob, data), = out
    assert cob == 0x181
    sw, counts, torque = struct.unpack("<Hih", data)
    assert decode_statusword(sw) is DriveState.OPERATION_ENABLED and sw & 0x1000     # following the target
    assert counts == math.floor(theta / (2 * math.pi) * s.counts_per_rev)            # encoder quantisation
    assert torque == 0                                          # sampled before the new target acted
    assert struct.unpack("<Hih", d.sync(0.002, theta, 0.0)[0][1])[2] == 1000
    # Capped by 0x6072 (the motor's limit) and by the motor's power at speed.
    d.receive(0x201, struct.pack("<h", 5000), 0.0025)
    d.sync(0.003, theta, 0.0)
    assert d.motor_torque(theta, 0.0, 1e-4) == pytest.approx(s.tau_max)
    assert d.motor_torque(theta, 100.0, 1e-4) == pytest.approx(s.power_max / 100.0)
    overspeed = s.max_motor_speed_rpm * 2 * math.pi / 60 + 1.0
    assert d.motor_torque(theta, overspeed, 1e-4) == 0.0
    assert d.motor_torque(theta, -overspeed, 1e-4) > 0.0        # braking is allowed


def test_wrong_length_rpdo_is_an_emcy_and_changes_nothing() -> None:
    d = enabled_cst_drive()
    d.receive(0x201, struct.pack("<h", 200), 0.0)
    d.sync(0.001, 0.0, 0.0)
    out = d.receive(0x201, b"\x01\x02\x03", 0.0015)
    assert [(cob, struct.unpack_from("<H", data)[0]) for cob, data in out] == [(0x081, 0x8210)]
    d.sync(0.002, 0.0, 0.0)
    assert d.target_torque == 200 and d.state is DriveState.OPERATION_ENABLED


def test_rpdo_deadline_stops_the_motor_and_fault_reset_clears_it() -> None:
    d = enabled_cst_drive()
    d.receive(0x201, struct.pack("<h", 500), 0.010)
    d.sync(0.011, 0.0, 0.0)
    assert d.motor_torque(0.0, 0.0, 1e-4) > 0.0
    assert d.poll(0.010 + 0.24) == []                           # within the 250 ms deadline
    out = d.poll(0.010 + 0.26)
    codes = [struct.unpack_from("<H", data)[0] for cob, data in out if cob == 0x081]
    assert codes == [0x8250]
    assert d.state is DriveState.FAULT and d.motor_torque(0.0, 0.0, 1e-4) == 0.0
    assert d.poll(0.5) == []                                    # one EMCY per loss
    out = controlword(d, 0x80, 0.6)
    assert d.state is DriveState.SWITCH_ON_DISABLED
    assert [struct.unpack_from("<H", data)[0] for cob, data in out if cob == 0x081] == [0x0000]


def test_injected_fault_and_nmt_states() -> None:
    d = enabled_cst_drive()
    out = d.inject_fault(0x2310, 0.1)
    assert struct.unpack_from("<HB", out[0][1]) == (0x2310, 0x03) and d.state is DriveState.FAULT
    assert struct.unpack_from("<H", sdo_read(d, 0x603F), 4)[0] == 0x2310
    d.receive(0x000, bytes([0x02, 0]), 0.2)                     # NMT stop (broadcast)
    assert d.nmt is NmtState.STOPPED and d.sync(0.3, 0.0, 0.0) == [] and d.receive(0x601, bytes(8), 0.3) == []
    d.receive(0x000, bytes([0x80, d.id]), 0.4)                  # pre-operational: SDO, no PDO
    assert d.nmt is NmtState.PRE_OPERATIONAL and d.sync(0.5, 0.0, 0.0) == []
    assert d.receive(0x000, bytes([0x82, d.id]), 0.6) == [(0x701, b"\x00")]   # reset communication: boot-up
    assert struct.unpack_from("<I", sdo_read(d, 0x1400, 1), 4)[0] == 0x201      # default COB-IDs again
    d.receive(0x000, bytes([0x01, d.id + 1]), 0.7)              # another node's start
    assert d.nmt is NmtState.PRE_OPERATIONAL


def test_csp_servo_follows_and_quick_stop_holds() -> None:
    spec = ARM.drives[0]
    servo = ARM.sim
    assert isinstance(servo, ArmSimSpec)
    d = SimDrive(spec, T, encoder=ARM.joint_encoders[0], servo=servo)
    configure(d, "target_position", ("position_actual", "additional_position"))
    sdo_write(d, 0x6060, 0, bytes([8]))
    d.receive(0x000, bytes([0x01, d.id]), 0.0)
    for cw in (0x06, 0x07, 0x0F):
        controlword(d, cw)
    counts = round(0.01 / (2 * math.pi) * spec.counts_per_rev)          # 10 mrad ahead
    d.receive(0x201, struct.pack("<i", counts), 0.0)
    (_, data), = d.sync(0.001, 0.0, 0.0, joint_theta=0.25)
    assert struct.unpack("<ii", data)[1] == ARM.joint_encoders[0].to_counts(0.25)     # the joint encoder
    error = counts * 2 * math.pi / spec.counts_per_rev
    assert d.motor_torque(0.0, 0.0, 1e-4) == pytest.approx(servo.kp * error)   # first set-point: no feed-forward
    d.receive(0x201, struct.pack("<i", 2 * counts), 0.0015)                     # moving on: velocity feed-forward
    d.sync(0.002, 0.0, 0.0)
    assert d.motor_torque(0.0, 0.0, 1e-4) == pytest.approx(
        min(spec.tau_max, servo.kp * 2 * error + servo.ki * error * 1e-4 + servo.kd * error / T), rel=1e-6)
    controlword(d, 0x02)                                        # quick stop: hold where the motor was
    assert d.state is DriveState.QUICK_STOP_ACTIVE
    assert d.motor_torque(0.0, 0.0, 1e-4) == pytest.approx(0.0, abs=1e-9)
    assert d.motor_torque(0.001, 0.0, 1e-4) < 0.0               # pushed off the hold point: pulls back


def test_a_held_torque_steps_the_rdja_plant_over_a_sync_at_once_as_its_substeps_would() -> None:
    """Both drives in CST, far from every limit: one exact ZOH step over the SYNC period gives what ten
    0.1 ms substeps give; near a power limit the plant goes back to its substeps."""
    import numpy as np

    from rdja_drivers.sim.plant import RdjaPlant
    from rdja_drivers.sim.simulated_hardware import SimulatedHardware

    held, substeps = (SimulatedHardware(RDJA, "held", T, lockstep=True) for _ in range(2))
    for sim in (held, substeps):
        for d, permille in zip(sim.drives, (40, -30), strict=True):
            d.state, d.mode, d.target_torque = DriveState.OPERATION_ENABLED, MODES["cst"], permille
    substeps.stepper.advance_held = lambda plant, dt: False   # type: ignore[method-assign]
    one_step = held.stepper.advance_held
    used = []

    def counted(plant: object, dt: float) -> bool:
        used.append(one_step(plant, dt))  # type: ignore[arg-type]
        return used[-1]
    held.stepper.advance_held = counted    # type: ignore[method-assign]
    for k in range(400):
        if k == 200:                       # a larger torque: the motors come near their power limit
            for sim in (held, substeps):
                sim.drives[1].target_torque = 900
        held.advance(T)
        substeps.advance(T)
        a, b = held.plant, substeps.plant
        assert isinstance(a, RdjaPlant) and isinstance(b, RdjaPlant)
        assert np.allclose(a.x, b.x, rtol=1e-9, atol=1e-12), k
        assert [d.torque for d in held.drives] == pytest.approx([d.torque for d in substeps.drives])
    assert any(used[:200]), "the held torque never took the one-step path"
    assert not all(used), "the one-step path never gave way to the substeps"


def test_a_simulation_behind_the_master_skips_to_the_present_and_answers_no_past_sync() -> None:
    """Wall clock: frames taken up 0.5 s after they were sent (the simulation's thread starved) are handled
    as if MAX_LAG late: the simulation's clock jumps there with the plant standing still (the 0.49 s is
    counted as skipped), and those SYNCs get no TPDOs (a drive answers within its cycle; answers from 0.5 s
    ago would give the loop that much delay). A SYNC taken up in time is answered."""
    import time

    from rdja_drivers.pdo import SYNC_COB_ID
    from rdja_drivers.sim.simulated_hardware import SimulatedHardware

    sim = SimulatedHardware(RDJA, "late", T)
    answers: list[list[tuple[int, bytes]]] = []
    sim.deliver = answers.append
    latched = []
    for d in sim.drives:
        def sync(t: float, *_: float, node: int = d.id) -> list[tuple[int, bytes]]:
            latched.append(t)
            return [(0x180 + node, b"\x00")]
        d.sync = sync                                        # type: ignore[method-assign,assignment]
    sent = time.time() - 0.5
    sim.restart_clock(sent)                                  # the plant at the time of the first frame
    for k in range(3):                                       # a backlog of three SYNC periods
        sim.frame(SYNC_COB_ID, b"", sent + k * T)
    assert answers == [] and sim.unanswered == 3 and sim.late_frames == 3
    assert len(latched) == 6                                 # the drives still took each SYNC up
    assert sim.now() == pytest.approx(time.time() - sim.MAX_LAG, abs=0.05)
    assert sim.plant.t < 0.01 and sim.skipped == pytest.approx(0.49, abs=0.05)   # not integrated
    sim.frame(SYNC_COB_ID, b"", time.time())
    assert len(answers) == 1 and sim.unanswered == 3


def test_wall_clock_a_wrench_stamped_ahead_acts_from_its_stamp_whenever_it_arrived() -> None:
    """Wall clock: 2 N m at the output stamped 10.5 ms ahead of the simulation's time arrives at once (a
    sweep sent ahead); the plant, brought up to the present by frames at uneven times (3.3 ms apart), moves
    exactly as eq. 40-41 under no torque until the stamp and 2 N m from it (the ZOH solution). A wrench
    stamped in the past acts from its arrival and replaces what was scheduled."""
    import numpy as np

    from rdja_description.rdja.dynamics import discretize, state_space
    from rdja_drivers.sim.plant import RdjaPlant
    from rdja_drivers.sim.simulated_hardware import SimulatedHardware

    sim = SimulatedHardware(RDJA, "scheduled", T)
    plant = sim.plant
    assert isinstance(plant, RdjaPlant)
    sim.clock.t0 = 1.8e9                                    # the plant's time as a wall-clock stamp, s
    start = sim.now()
    sim.set_external((0.0, 0.0, 0.0), (0.0, 0.0, 2.0), stamp=start + 0.0105)
    sim.serve_requests()
    assert plant.tau_E == 0.0                               # not yet: scheduled
    for k in range(1, 7):
        sim._advance_to(start + k * 0.0033)
    assert plant.tau_E == 2.0
    elapsed = plant.t                                       # (less than a substep carried over)
    assert elapsed == pytest.approx(6 * 0.0033, abs=1.1e-4)
    A, B = state_space(plant.model)
    x = np.zeros(4)
    for u, h in ((0.0, 0.0105), (2.0, elapsed - 0.0105)):
        Phi, Gamma = discretize(A, B, h)
        x = Phi @ x + Gamma @ np.array([0.0, 0.0, u])
    assert np.allclose(plant.x, x, rtol=1e-6, atol=1e-12), (plant.x, x)
    # stamped in the past: acts on arrival, the schedule dropped
    now = sim.now()
    sim.set_external((0.0, 0.0, 0.0), (0.0, 0.0, -1.0), stamp=now + 0.5)
    sim.set_external((0.0, 0.0, 0.0), (0.0, 0.0, 3.0), stamp=now - 0.1)
    sim.serve_requests()
    assert plant.tau_E == 3.0
    sim._advance_to(now + 0.6)
    assert plant.tau_E == 3.0
