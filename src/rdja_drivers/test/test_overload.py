"""Overload: a load the drives cannot balance (a drive at its torque limit while its actuator runs the other way,
no slower), reported once with the torque; and the quantities beyond their hard limits a recovery refuses at."""

from __future__ import annotations

import numpy as np
import pytest

from rdja_drivers.cia402 import DriveState
from rdja_drivers.hardware import load_hardware
from rdja_drivers.safety.joint_limits import LimitMonitor, limits_of
from rdja_drivers.safety.overload import OVERLOAD_QUICK, OVERLOAD_TIME, OverloadMonitor
from rdja_drivers.safety.supervisor import SafetyConfig, Supervisor

RDJA_HW = load_hardware("nagai2011")
TAU_A1 = RDJA_HW.drives[0].tau_A_max          # 41.52 N m: N1 x 0.692 N m


def feed(m: OverloadMonitor, speeds: list[float], tau: float = -TAU_A1) -> list[tuple[int, str]]:
    """Samples 1 ms apart with actuator 1's torque ``tau`` and speeds ``speeds``: the reports (index, text)."""
    out = []
    for k, v in enumerate(speeds):
        text = m.observe(1.0 + 1e-3 * k, [v, 0.0], [tau, 0.0])
        if text:
            out.append((k, text))
    return out


def test_a_drive_at_its_limit_while_its_actuator_runs_away_is_an_overload_named_once() -> None:
    """Slowly (a load just beyond the drive): after 20 ms at the limit, no slower; violently (the speed up by
    half within 5 ms): after 5 ms. Named once per episode, with the torque, the limit and the output torque."""
    m = OverloadMonitor(limits_of(RDJA_HW))
    slow = [10.0 + 0.1 * k for k in range(60)]           # accelerating against -41.52 N m, 100 rad/s^2
    reports = feed(m, slow)
    assert len(reports) == 1                             # once per episode
    k, text = reports[0]
    assert k == round(OVERLOAD_TIME / 1e-3)              # after 20 ms
    assert text.startswith("overload: actuator1 holds -41.52 N m, its torque limit 41.52 N m")
    assert "+12 rad/s" in text and "more than 124.6 N m, its limit / J" in text   # |tau_A1| / J1 = 41.52 x 3
    assert m.report == text
    m.reset()
    assert m.report == ""
    fast = feed(m, [0.5 + 2.0 * k for k in range(60)])   # 2000 rad/s^2: 500 N m at the output
    assert [k for k, _ in fast] == [round(OVERLOAD_QUICK / 1e-3)]
    m.reset()
    assert feed(m, [12.0 + 1.0 * k for k in range(5)] + [16.0 - k for k in range(16)]) == []   # 100 N m, held


def test_braking_an_ordinary_motion_at_the_limit_is_no_overload() -> None:
    """A stop at the torque limit slows the actuator down (within its braking distance): never reported, nor a
    torque at its limit that drives the motion (accelerating), nor one just below the limit, nor standstill."""
    m = OverloadMonitor(limits_of(RDJA_HW))
    assert feed(m, [60.0 - 0.9 * k for k in range(60)]) == []          # decelerating
    assert feed(m, [1.0 + k for k in range(60)], tau=+TAU_A1) == []     # torque with the motion
    assert feed(m, [1.0 + k for k in range(60)], tau=-0.97 * TAU_A1) == []
    assert feed(m, [0.05] * 60) == []                                   # not moving (encoder noise)
    assert m.report == ""


def test_the_simulated_hold_under_150_n_m_is_found_overloaded_within_a_few_tens_of_ms() -> None:
    """Both drives in their quick-stop hold (40 Hz) and 150 N m at the output, beyond the 124.6 N m actuator 1
    holds: actuator 1 saturates and runs away; the overload is reported with its torque, while 100 N m (within
    what the drives hold) never is."""
    from rdja_drivers.sim.drive import SimDrive
    from rdja_drivers.sim.plant import RdjaPlant, make_plant
    from rdja_drivers.sim.simulated_hardware import rdja_hold_gains

    for load, overloaded in ((150.0, True), (500.0, True), (100.0, False)):
        plant = make_plant(RDJA_HW)
        assert isinstance(plant, RdjaPlant)
        drives = [SimDrive(d, 1e-3, hold=g) for d, g in zip(RDJA_HW.drives, rdja_hold_gains(plant), strict=True)]
        for d in drives:
            d.mode, d.state, d.theta = 10, DriveState.QUICK_STOP_ACTIVE, 0.0
        plant.set_external(np.zeros(3), np.array([0.0, 0.0, load]))
        m = OverloadMonitor(limits_of(RDJA_HW))
        found = None
        for k in range(500):                                             # 0.5 s of 1 ms samples
            for _ in range(10):
                theta, omega = plant.shaft_state()
                plant.step(1e-4, [d.motor_torque(theta[i], omega[i], 1e-4) for i, d in enumerate(drives)])
            effort = [float(d.torque) * n for d, n in zip(drives, plant.N, strict=True)]
            if m.observe(k * 1e-3, plant.v.tolist(), effort) and found is None:
                found = k * 1e-3
        if overloaded:
            assert found is not None and found < 0.1, found
            assert "actuator1 holds -41.52 N m" in m.report
        else:
            assert found is None and m.report == ""


def test_the_supervisor_stops_on_an_overload_and_raises_it_once_under_a_stop() -> None:
    sup = Supervisor(SafetyConfig(), LimitMonitor(limits_of(RDJA_HW)), period=1e-3)
    whys = [sup.on_sample(1_000_000_000 + k * 1_000_000, [0.1, 0.0], [-(1.0 + k), 0.0], [TAU_A1, 0.0])
            for k in range(40)]
    stops = [w for w in whys if w]
    assert len(stops) == 1 and stops[0].startswith("overload: actuator1 holds +41.52 N m")
    assert sup.take_alarm() == stops[0] and sup.take_alarm() == ""
    assert sup.snapshot().overload == stops[0]
    sup.restart(hold=True, now=2.0)                      # a recovery: a new episode
    assert sup.snapshot().overload == ""


def test_beyond_limits_names_the_quantities_out_of_their_range() -> None:
    sup = Supervisor(SafetyConfig(), LimitMonitor(limits_of(RDJA_HW)), period=1e-3)
    assert sup.beyond_limits() == ""                     # no sample yet
    sup.on_sample(1_000_000_000, [1.0, 0.1], [0.0, 0.0], [0.0, 0.0])
    assert sup.beyond_limits() == ""
    q_A1 = 3.19 / (1.0 / 3.0)                            # the output on its end stop: q_A1 = 9.57 rad
    sup.on_sample(1_001_000_000, [q_A1, 0.0], [0.0, 0.0], [0.0, 0.0])
    beyond = sup.beyond_limits()
    assert "actuator1 at +9.5700 rad is beyond its limit +6.2832 rad (rdja_bench.urdf)" in beyond
    assert "output at +3.1900 rad is beyond its limit +3.1416 rad" in beyond
    off = Supervisor(SafetyConfig(limits=False), LimitMonitor(limits_of(RDJA_HW)), period=1e-3)
    off.on_sample(1_000_000_000, [q_A1, 0.0], [0.0, 0.0], [0.0, 0.0])
    assert "output at +3.1900" in off.beyond_limits()    # limits unenforced: still refused there
    assert pytest.approx(3.19) == (1.0 / 3.0) * q_A1
