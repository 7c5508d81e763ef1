"""Homing and zeroing: drives with incremental encoders power up with a random offset (their zero unknown);
the master refuses to run them closed loop until it has homed them (CiA 402 homing mode, methods 35/37 the
current position, 33/34 the index pulse), after which every angle it decodes is the plant's true one within
a count. Lockstep."""

from __future__ import annotations

import math

import pytest
from rdja_master_rig import RDJA, Rig, rdja_with

from rdja_drivers.cia402 import DriveState
from rdja_drivers.drive_options import HomingSpec
from rdja_drivers.hardware import HardwareSpec
from rdja_drivers.master import MasterError
from rdja_drivers.sim.profile import DriveProfile

CPR = RDJA.drives[0].counts_per_rev
INDEX = 0.3                     # rad at the shaft: actuator 2's index mark this far from its power-up angle


def incremental(seed: int, index_pulse: float = 0.0) -> DriveProfile:
    return DriveProfile(encoder="incremental", encoder_offset=100_000, encoder_seed=seed, index_pulse=index_pulse)


def homed_hardware(method1: int, method2: int, timeout: float = 5.0) -> HardwareSpec:
    """Actuator 1 homes on its current position (the joint rests at 0 at power-up: home offset 0, its
    zero_offset); actuator 2 on its index pulse, 0.3 rad away at the shaft in the method's direction (the
    home offset: the counts of the mark's angle, zero_offset 0)."""
    mark = INDEX if method2 == 34 else -INDEX
    pulse = mark % (2.0 * math.pi)
    fast = {"speed_switch": 5.0, "speed_zero": 5.0, "acceleration": 100.0, "timeout": timeout}
    return rdja_with((incremental(3), incremental(4, pulse)),
                     actuator1={"homing": HomingSpec(method1, offset=0, **fast)},
                     actuator2={"homing": HomingSpec(method2, offset=math.floor(mark / (2.0 * math.pi) * CPR),
                                                     **fast)})


@pytest.mark.parametrize(("method1", "method2"), [(35, 34), (37, 33)])
def test_incremental_drives_are_refused_until_homed_then_every_angle_is_the_true_one(method1: int,
                                                                                  method2: int) -> None:
    """Before homing: enable is refused naming the drive and its method, and nothing is powered; the decoded
    angles are off by the encoders' random power-up offsets. After ``home``: every sample's actuator angle
    (and so the spring deflection q_A2 the estimator computes) is the plant's true one within a count, and
    the drives run closed loop."""
    hw = homed_hardware(method1, method2)
    with Rig(hw, controller=lambda s: (0.0, 0.0)) as r:
        r.m.configure()
        with pytest.raises(MasterError, match=rf"drive actuator1 \(node 1\) is not homed \(homing method {method1} "
                                              r"\(0x6098\).*drive actuator2 \(node 2\) is not homed.*~/init homes it"):
            r.m.enable()
        assert all(d.state is DriveState.SWITCH_ON_DISABLED for d in r.sim.drives)
        assert [d.homing for d in r.m.status().drives] == ["not homed", "not homed"]
        r.run(0.02)
        truth = {t: pos for t, pos, _, _ in list(r.truth.rows)}
        off = [abs(s.position[i] - truth[s.stamp][i]) for s in r.samples[-5:] if s.stamp in truth for i in (0, 1)]
        assert min(off) > 100 * RDJA.drives[0].rad_per_count            # unknown zero: far off
        done = r.m.home()
        assert done.startswith("homed actuator1 (method") and [d.homing for d in r.m.status().drives] == ["homed"] * 2
        assert not r.m.fault
        r.m.enable()
        n = len(r.samples)
        r.run(0.3)
        assert not r.m.fault, r.m.fault
        truth = {t: pos for t, pos, _, _ in list(r.truth.rows)}
        checked = 0
        for s in r.samples[n:]:
            pos = truth.get(s.stamp)
            if pos is None:
                continue
            for i, d in enumerate(RDJA.drives):
                assert abs(s.position[i] - pos[i]) <= d.rad_per_count, (i, s.position[i], pos[i])
            checked += 1
        assert checked > 200


def test_a_homing_that_does_not_complete_in_its_timeout_is_named() -> None:
    """The index search takes longer than the entry's timeout: the step fails naming the drive, the method,
    its statusword and the time waited; the drive is left off, not homed."""
    hw = homed_hardware(35, 34, timeout=0.01)
    with Rig(hw) as r:
        r.m.configure()
        with pytest.raises(MasterError, match=r"homing: drives did not reach homing attained \(statusword bits 12 and "
                                              r"10\) within 0\.01 s: drive actuator2 \(node 2\) is operation enabled, "
                                              r"statusword 0x[0-9A-F]{4} \(in progress\), homing method 34 \(0x6098\)"):
            r.m.home()
        assert [d.homing for d in r.m.status().drives] == ["not homed", "not homed"]
        r.wait(lambda: all(d.state is DriveState.SWITCH_ON_DISABLED for d in r.sim.drives), 5.0, "the drives off")
        assert all(d.mode == 10 for d in r.sim.drives)
