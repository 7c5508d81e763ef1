"""Homing mode 6 of the emulated drives (CiA 402) against the plant's motion: the incremental encoder's
unknown zero, homing on the current position (35/37), on the index pulse (33/34), the homing statusword
bits 10, 12, 13, an interrupted homing and a homing error."""

from __future__ import annotations

import math
import struct
from dataclasses import replace

import pytest

from rdja_drivers.hardware import load_hardware
from rdja_drivers.sdo import SDO_ABORT
from rdja_drivers.sim.drive import HoldGains, SimDrive
from rdja_drivers.sim.drive_host import FreeShaft
from rdja_drivers.sim.probe import DriveProbe
from rdja_drivers.sim.profile import DriveProfile
from rdja_drivers.sim.simulated_hardware import SimulatedHardware

RDJA = load_hardware("nagai2011")
T = 1e-3
CPR = RDJA.drives[0].counts_per_rev
TPDO1 = ("statusword", "position_actual", "torque_actual")
IN_PROGRESS, INTERRUPTED, ATTAINED, DONE, ERROR = 0x0000, 0x0400, 0x1000, 0x1400, 0x2000
BITS = 0x3400                                                   # statusword bits 13, 12, 10


class Joint:
    """Actuator 1 of the simulated RDJ-DA in lockstep, its drive configured for homing and enabled."""

    def __init__(self, profile: DriveProfile, method: int, home_offset: int = 1000) -> None:
        hw = replace(RDJA, profiles=(profile, DriveProfile()))
        self.sim = SimulatedHardware(hw, "homing", T, lockstep=True)
        self.tpdo: list[tuple[int, int]] = []
        self.sim.deliver = lambda frames: self.tpdo.extend(
            struct.unpack("<Hih", data)[:2] for cob, data in frames if cob == 0x181)
        self.drive = self.sim.drives[0]
        self.probe = DriveProbe(self.drive)
        self.probe.configure("target_torque", TPDO1, 6)            # homing mode
        self.probe.write_object("homing_method", method)
        self.probe.write_object("home_offset", home_offset)
        self.probe.enable()

    def run(self, syncs: int) -> None:
        for _ in range(syncs):
            self.sim.frame(0x080, b"", 0.0)
            self.sim.after_sync()

    @property
    def theta(self) -> float:
        return float(self.sim.plant.shaft_state()[0][0])

    @property
    def omega(self) -> float:
        return float(self.sim.plant.shaft_state()[1][0])

    def status(self) -> int:
        return self.tpdo[-1][0] & BITS


def test_an_incremental_encoder_powers_up_with_an_unknown_zero_an_absolute_one_does_not() -> None:
    counts = []
    for profile in (DriveProfile(), DriveProfile(encoder="incremental", encoder_offset=50_000, encoder_seed=7),
                    DriveProfile(encoder="incremental", encoder_offset=50_000, encoder_seed=8)):
        p = DriveProbe(SimDrive(RDJA.drives[0], T, profile=profile))
        counts.append(p.read_object("position_actual"))             # the shaft at 0 rad
    assert counts[0] == RDJA.drives[0].zero_offset
    assert counts[1] != counts[0] and counts[2] not in counts[:2] and all(abs(c) <= 50_000 for c in counts)


@pytest.mark.parametrize("method", [35, 37])
def test_homing_on_the_current_position_sets_the_home_offset_there_at_once(method: int) -> None:
    j = Joint(DriveProfile(encoder="incremental", encoder_seed=1), method, home_offset=-2500)
    j.run(5)
    assert j.status() == INTERRUPTED                              # enabled in homing mode, not started
    before = j.tpdo[-1][1]
    j.probe.controlword(0x1F)                                     # bit 4: homing operation start
    j.run(2)
    sw, counts = j.tpdo[-1]
    assert sw & BITS == DONE and counts == -2500 and before != -2500
    assert abs(j.theta) < 1e-6                                    # no motion
    j.probe.controlword(0x1F)                                     # bit 4 still set: no new start
    j.run(50)
    assert j.status() == DONE and j.tpdo[-1][1] == -2500


@pytest.mark.parametrize(("method", "index_pulse", "mark"), [
    (34, 1.0, 1.0),                               # positive: the mark at 1.0 rad
    (33, 2.0 * math.pi - 0.5, -0.5),              # negative: the mark one revolution down, at -0.5 rad
])
def test_homing_on_the_index_pulse_moves_to_the_mark_and_zeroes_the_encoder_there(
        method: int, index_pulse: float, mark: float) -> None:
    """The drive moves at 0x6099 sub 2 (4096 counts/s: 1.57 rad/s at the shaft) with 0x609A, the plant's
    motor turns, and the index mark's position reads the home offset; the motor stops beyond it and holds."""
    j = Joint(DriveProfile(encoder="incremental", encoder_seed=3, index_pulse=index_pulse), method, home_offset=1000)
    j.probe.controlword(0x1F)
    j.run(100)
    assert j.status() == IN_PROGRESS and math.copysign(1.0, j.omega) == math.copysign(1.0, mark)
    speed = 4096 * 2.0 * math.pi / CPR
    assert abs(j.omega) == pytest.approx(speed, rel=0.05)          # at the search speed after 0.1 s
    for _ in range(2000):
        j.run(1)
        if j.status() == DONE:
            break
    assert j.status() == DONE, hex(j.status())
    j.run(200)
    sw, counts = j.tpdo[-1]
    assert sw & BITS == DONE and abs(j.omega) < 0.05                # stopped, holding
    expected = 1000 + math.floor((j.theta - mark) / (2.0 * math.pi) * CPR)
    assert abs(counts - expected) <= 2, (counts, expected)          # 0x6064 = home offset at the mark
    assert 0.0 < (j.theta - mark) * math.copysign(1.0, mark) < 0.2  # stopped just past it


def test_an_interrupted_homing_and_a_homing_error_show_in_the_statusword() -> None:
    j = Joint(DriveProfile(index_pulse=3.0), 34)
    j.probe.controlword(0x1F)
    j.run(100)
    assert j.status() == IN_PROGRESS
    j.probe.controlword(0x0F)                                        # bit 4 cleared: interrupted
    j.run(300)
    assert j.status() == INTERRUPTED and abs(j.omega) < 0.05        # and held
    j = Joint(DriveProfile(), 0)                                     # no method assigned
    j.probe.controlword(0x1F)
    j.run(2)
    assert j.status() == ERROR | INTERRUPTED                         # homing error, velocity 0
    assert j.probe.abort(0x6098, 0, struct.pack("<b", 36)) == SDO_ABORT["range"]   # a method it does not have


def test_a_blocked_motor_is_a_homing_error() -> None:
    """A motor that cannot follow the search (here 1000 kg m^2 on the shaft) lags its reference by more than
    the following window: homing error, the reference stops where the motor is."""
    d = SimDrive(RDJA.drives[0], T, hold=HoldGains(kp=0.2, ki=0.0, kd=0.001), profile=DriveProfile(index_pulse=6.0))
    p = DriveProbe(d)
    p.configure("target_torque", TPDO1, 6)
    p.write_object("homing_method", 34)
    p.enable()
    p.controlword(0x1F)
    shaft = FreeShaft(1000.0, 0.0)
    for k in range(40_000):                                          # 4 s
        if k % 10 == 0:
            d.sync(k * 1e-4, shaft.theta, shaft.omega)
        shaft.step(d.motor_torque(shaft.theta, shaft.omega, 1e-4), 1e-4)
    assert d.statusword & BITS in (ERROR, ERROR | INTERRUPTED)
    assert d.device.homing.phase == "homing error" and shaft.theta < 1.0
