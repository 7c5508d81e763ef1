"""The emulated drives' vendor profiles against CiA 301/402, frame by frame: the fault path through Fault
reaction active (with and without EMCY), the minimal dictionary's SDO aborts, the zero-torque quick stop,
a refused mode, CSP on a torque-mode drive."""

from __future__ import annotations

import struct

import numpy as np
import pytest

from rdja_drivers.cia402 import DriveState, decode_statusword
from rdja_drivers.eds import GENERIC_EDS, load_eds, resolve_eds
from rdja_drivers.hardware import load_hardware
from rdja_drivers.sdo import SDO_ABORT
from rdja_drivers.sim.drive import HoldGains, SimDrive
from rdja_drivers.sim.drive_host import FreeShaft
from rdja_drivers.sim.plant import RdjaPlant, make_plant
from rdja_drivers.sim.probe import DriveProbe
from rdja_drivers.sim.profile import MINIMAL_EDS, DriveProfile
from rdja_drivers.sim.simulated_hardware import rdja_hold_gains

RDJA = load_hardware("nagai2011")
T = 1e-3
EMCY = 0x81                                   # COB-ID of node 1's EMCY


def _holds() -> list[HoldGains]:
    plant = make_plant(RDJA)
    assert isinstance(plant, RdjaPlant)
    return rdja_hold_gains(plant)


HOLDS = _holds()


def cst_drive(profile: DriveProfile, node: int = 0) -> tuple[SimDrive, DriveProbe]:
    """An RDJ-DA drive with ``profile``, configured as the master does and in operation enabled (CST)."""
    d = SimDrive(RDJA.drives[node], T, hold=HOLDS[node], profile=profile)
    p = DriveProbe(d)
    full = profile.dictionary == "full"
    p.configure("target_torque", ("statusword", "position_actual", "torque_actual"), 10,
                deadline_ms=250 if full else None, tpdo2=("statusword",))
    p.enable()
    assert d.state is DriveState.OPERATION_ENABLED
    return d, p


def emcy_codes(frames: list[tuple[int, bytes]]) -> list[int]:
    return [struct.unpack_from("<H", data)[0] for cob, data in frames if cob == EMCY]


# ------------------------------------------------------------------------------------- fault path

@pytest.mark.parametrize("emcy", [True, False])
def test_a_fault_passes_through_fault_reaction_active_for_its_time(emcy: bool) -> None:
    """CiA 402 transitions 13 (fault -> Fault reaction active, statusword x0xx 1111) and 14 (the reaction
    done -> Fault, x0xx 1000); 0x603F holds the code either way; with ``emcy: false`` no EMCY ever."""
    d, p = cst_drive(DriveProfile(fault="reaction", fault_reaction_time=0.02, emcy=emcy))
    out = d.inject_fault(0x2310, 0.100)
    sw = d.statusword
    assert sw & 0x4F == 0x0F and decode_statusword(sw) is DriveState.FAULT_REACTION_ACTIVE
    events = [data for cob, data in out if cob == 0x281]            # TPDO2: the statusword's change
    assert [struct.unpack("<H", e)[0] & 0x4F for e in events] == [0x0F]
    assert emcy_codes(out) == ([0x2310] if emcy else [])
    assert p.read_object("error_code") == 0x2310 and p.read_object("error_register") == 0x03
    p.controlword(0x80, 0.105)                                       # no fault reset out of the reaction
    assert d.state is DriveState.FAULT_REACTION_ACTIVE
    assert d.poll(0.119) == [] and d.state is DriveState.FAULT_REACTION_ACTIVE
    out = d.poll(0.121)
    assert d.state is DriveState.FAULT and d.statusword & 0x4F == 0x08
    assert [struct.unpack("<H", data)[0] & 0x4F for cob, data in out if cob == 0x281] == [0x08]
    assert d.motor_torque(0.0, 10.0, 1e-4) == 0.0                    # Fault: no torque at all
    p.controlword(0x00, 0.2)
    out = p.controlword(0x80, 0.2)                                   # transition 15
    assert d.state is DriveState.SWITCH_ON_DISABLED and p.read_object("error_code") == 0
    assert emcy_codes(out) == ([0x0000] if emcy else [])
    assert not any(cob == EMCY for cob, _ in p.frames) or emcy


def test_the_fault_reaction_brakes_the_motor_the_direct_fault_lets_it_coast() -> None:
    """A shaft of the RDJ-DA's reflected inertia spinning at 100 rad/s: the 20 ms fault reaction brakes it
    (the drive's speed loop, -kd omega: a time constant J/kd of 2.8 ms) to a standstill; a drive that goes
    to Fault at once leaves it coasting (its own friction only)."""
    J = float(make_plant(RDJA).model.M_A[0, 0]) / RDJA.drives[0].gear_ratio ** 2   # type: ignore[union-attr]
    speeds = {}
    for path in ("reaction", "direct"):
        d, _ = cst_drive(DriveProfile(fault=path))
        shaft = FreeShaft(J, 1e-8)
        shaft.omega = 100.0
        d.inject_fault(0x2310, 0.0)
        for k in range(200):                         # 20 ms in 0.1 ms steps
            shaft.step(d.motor_torque(shaft.theta, shaft.omega, 1e-4), 1e-4)
            if k % 10 == 9:
                d.poll((k + 1) * 1e-4)
        speeds[path] = shaft.omega
        assert d.state is DriveState.FAULT            # (the reaction ended at 20 ms)
    assert speeds["reaction"] < 1.0 and speeds["direct"] > 99.0


def test_a_second_fault_during_the_reaction_does_not_restart_it() -> None:
    d, _ = cst_drive(DriveProfile(fault="reaction", fault_reaction_time=0.02))
    d.inject_fault(0x2310, 0.0)
    d.inject_fault(0x3210, 0.015)                    # over-voltage while reacting: the newest code, the same end
    d.poll(0.021)
    assert d.state is DriveState.FAULT and d.device.machine.error_code == 0x3210


# ----------------------------------------------------------------------------- minimal dictionary

@pytest.mark.parametrize(("index", "sub", "data", "minimal", "full"), [
    (0x1400, 3, struct.pack("<H", 0), SDO_ABORT["no_subindex"], SDO_ABORT["incompatible"]),  # (full: while valid)
    (0x1400, 5, struct.pack("<H", 250), SDO_ABORT["no_subindex"], None),
    (0x1801, 5, struct.pack("<H", 10), SDO_ABORT["no_subindex"], None),
    (0x1801, 3, struct.pack("<H", 10), SDO_ABORT["no_subindex"], None),          # (TPDO2 invalid at reset)
    (0x607D, 1, struct.pack("<i", -1000), SDO_ABORT["no_object"], None),
    (0x605A, 0, struct.pack("<h", 6), SDO_ABORT["read_only"], None),
    (0x1016, 2, struct.pack("<I", 0), SDO_ABORT["no_subindex"], None),
])
def test_the_minimal_dictionary_refuses_what_it_lacks(index: int, sub: int, data: bytes, minimal: int,
                                                      full: int | None) -> None:
    """CiA 301: an entry a drive does not have is refused with 0x06090011 (sub-index) or 0x06020000
    (object); a constant one with 0x06010002. The full dictionary has them (0x1400 sub 3 refused only while
    the PDO is valid)."""
    for profile, code in ((DriveProfile(dictionary="minimal"), minimal), (DriveProfile(), full)):
        p = DriveProbe(SimDrive(RDJA.drives[0], T, profile=profile))
        assert p.abort(index, sub, data) == code, (profile.dictionary, hex(index), sub)


def test_the_minimal_drive_answers_to_exactly_its_eds() -> None:
    """Every entry of the minimal EDS reads with its size; the generic EDS's other entries do not exist;
    its PDO communication records say they end at sub 2; 0x605A reads 6."""
    minimal, generic = load_eds(resolve_eds(MINIMAL_EDS)), load_eds(resolve_eds(GENERIC_EDS))

    def entries(od: object) -> set[tuple[int, int]]:
        out = set()
        for index in od:                                      # type: ignore[attr-defined]
            item = od[index]                                  # type: ignore[index]
            subs = item.subindices.values() if hasattr(item, "subindices") else [item]
            out |= {(int(index), int(v.subindex)) for v in subs}
        return out

    p = DriveProbe(SimDrive(RDJA.drives[0], T, profile=DriveProfile(dictionary="minimal")))
    for index, sub in sorted(entries(minimal)):
        if index == 0x60E4:
            continue                                          # (no joint encoder on this drive)
        assert p.abort(index, sub) is None, (hex(index), sub)
    missing = entries(generic) - entries(minimal)
    assert {(0x1400, 3), (0x1400, 5), (0x1803, 5), (0x607D, 1), (0x1016, 2)} <= missing
    for index, sub in sorted(missing):
        assert p.abort(index, sub) in (SDO_ABORT["no_subindex"], SDO_ABORT["no_object"]), (hex(index), sub)
    assert p.read(0x1400, 0) == b"\x02" and p.read(0x1803, 0) == b"\x02"
    assert p.read_object("quick_stop_option") == 6


def test_a_minimal_drive_maps_its_pdos_without_the_optional_sub_indices() -> None:
    """Mapped with sub 1 and 2 only, the minimal drive runs: no deadline monitoring (it has no sub 5), an
    event-driven TPDO sent only when the statusword changes (no event timer)."""
    d, p = cst_drive(DriveProfile(dictionary="minimal"))
    p.send(0x201, struct.pack("<h", 300), 0.0)
    (cob, _), = d.sync(0.001, 0.0, 0.0)
    assert cob == 0x181
    assert d.motor_torque(0.0, 0.0, 1e-4) == pytest.approx(0.3 * RDJA.drives[0].rated_torque)
    assert d.poll(10.0) == []                       # ten seconds without an RPDO: no deadline, no event timer
    assert d.state is DriveState.OPERATION_ENABLED
    out = p.controlword(0x02, 10.0)                 # quick stop: the statusword changes, TPDO2 goes out
    assert [cob for cob, _ in out] == [0x281]


# --------------------------------------------------------------------------------- quick stop

def _loaded_output(profile: DriveProfile, seconds: float) -> float:
    """The RDJ-DA output angle (rad) after ``seconds`` of quick stop under 1 N m at the output."""
    plant = make_plant(RDJA)
    assert isinstance(plant, RdjaPlant)
    drives = [cst_drive(profile, i)[0] for i in range(2)]
    for d in drives:
        d.sync(0.0, 0.0, 0.0)
        DriveProbe(d).controlword(0x02)
        assert d.state is DriveState.QUICK_STOP_ACTIVE
    plant.set_external(np.zeros(3), np.array([0.0, 0.0, 1.0]))
    h = plant.substep
    for _ in range(round(seconds / h)):
        theta, omega = plant.shaft_state()
        plant.step(h, [d.motor_torque(theta[i], omega[i], h) for i, d in enumerate(drives)])
    return float(plant.ground_truth()[0][2])


def test_a_zero_torque_quick_stop_lets_a_loaded_joint_go_the_hold_keeps_it() -> None:
    """Quick stop option 6 in CST: the ``hold`` drive keeps the output within a mrad under 1 N m; the
    ``zero_torque`` drive (ramped to standstill, then no torque) lets it run off (71 rad in 3 s at zero
    torque: here over 0.1 rad in 0.5 s)."""
    assert abs(_loaded_output(DriveProfile(quick_stop="hold"), 0.5)) < 1e-3
    assert abs(_loaded_output(DriveProfile(quick_stop="zero_torque"), 0.5)) > 0.1


def test_the_zero_torque_quick_stop_brakes_to_standstill_first() -> None:
    d, p = cst_drive(DriveProfile(quick_stop="zero_torque"))
    p.controlword(0x02)
    kd = HOLDS[0].kd
    assert d.motor_torque(0.0, 50.0, 1e-4) == pytest.approx(-kd * 50.0)          # the ramp: braking
    assert d.motor_torque(0.0, 0.5, 1e-4) == 0.0                                 # standstill: zero torque
    assert d.motor_torque(0.3, 5.0, 1e-4) == 0.0                                 # and for good: no hold
    p.controlword(0x0F)
    p.controlword(0x02)                                                          # a new quick stop ramps again
    assert d.motor_torque(0.0, 50.0, 1e-4) < 0.0


# ------------------------------------------------------------------------------------- modes

def test_a_refused_mode_is_acknowledged_but_0x6061_stays_in_the_old_one() -> None:
    """CiA 402: 0x6061 shows the mode in effect; a drive may acknowledge 0x6060 and not switch."""
    for profile, display in ((DriveProfile(), 8), (DriveProfile(refused_modes=(8,)), 10)):
        p = DriveProbe(SimDrive(RDJA.drives[0], T, profile=profile))
        p.write_object("modes_of_operation", 10)
        p.write_object("modes_of_operation", 8)
        assert p.read_object("modes_of_operation") == 8
        assert p.read_object("modes_of_operation_display") == display
    assert DriveProbe(SimDrive(RDJA.drives[0], T)).abort(0x6060, 0, bytes([3])) == SDO_ABORT["range"]


def test_csp_on_a_torque_mode_drive_holds_a_loaded_joint_at_the_measured_position() -> None:
    """The hold a master can build on any drive: a zero-torque quick stop lets the loaded output go; 10 ms
    later CSP (0x6060 = 8) at the measured position (0x607A = 0x6064) with the drive's own position loop
    (the hold gains) catches it and keeps it under 1 N m within a few mrad, in operation enabled."""
    plant = make_plant(RDJA)
    assert isinstance(plant, RdjaPlant)
    profile = DriveProfile(quick_stop="zero_torque")
    drives = [cst_drive(profile, i) for i in range(2)]
    for _, p in drives:
        p.controlword(0x02)
    plant.set_external(np.zeros(3), np.array([0.0, 0.0, 1.0]))
    h = plant.substep
    held = peak = 0.0
    for k in range(10_000):                         # 1 s in 0.1 ms steps, a SYNC every 1 ms
        t = k * h
        if k % 10 == 0:
            theta, omega = plant.shaft_state()
            for i, (d, _) in enumerate(drives):
                d.sync(t, theta[i], omega[i])
        if k == 100:                                # 10 ms of zero torque: the master's hold
            held = float(plant.ground_truth()[0][2])
            for _, p in drives:
                p.write_object("target_position", p.read_object("position_actual"))
                p.write_object("modes_of_operation", 8)
                p.controlword(0x0F, t)
        if k > 100:
            peak = max(peak, abs(float(plant.ground_truth()[0][2]) - held))
        theta, omega = plant.shaft_state()
        plant.step(h, [d.motor_torque(theta[i], omega[i], h) for i, (d, _) in enumerate(drives)])
    assert abs(held) > 1e-4                         # the zero-torque stop let it move
    assert all(d.state is DriveState.OPERATION_ENABLED and d.mode == 8 for d, _ in drives)
    final = abs(float(plant.ground_truth()[0][2]) - held)
    print(f"CSP hold: peak {1e3 * peak:.2f} mrad, after 1 s {1e3 * final:.3f} mrad, released {1e3 * held:.2f} mrad")
    assert peak < 1e-3 and final < 1e-4
