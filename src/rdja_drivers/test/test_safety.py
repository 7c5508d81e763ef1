"""The driver's safety logic, ROS-free: the timing watchdog, the URDF limits and the stop reactions."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rdja_description.joint_limits import read_joint_limits
from rdja_description.params import urdf_path
from rdja_drivers.cia402 import DriveState
from rdja_drivers.hardware import load_hardware
from rdja_drivers.safety.joint_limits import LimitMonitor, limits_of
from rdja_drivers.safety.stop import stamp_reason, stop_target
from rdja_drivers.safety.supervisor import LATENCY_BOUND, SafetyConfig, Supervisor
from rdja_drivers.safety.watchdog import TimingWatchdog, WatchdogConfig

RDJA_HW = load_hardware("nagai2011")
ARM_HW = load_hardware("salvucci2013")


# ------------------------------------------------------------------------------------------ watchdog

def test_late_but_steady_never_stops() -> None:
    """Wall clock with separate processes: a new command every SYNC, most answering the sample before the
    newest, some a few SYNCs older (a loaded host); now and then two in one SYNC and none in the next."""
    w = TimingWatchdog()
    for k in range(20_000):
        assert w.observe(1 + k % 5, new=k % 50 != 0) == ""
    assert w.late == 19_600 and w.missing == 400
    assert w.warning(w.take_longest()) == ""


def test_twenty_missing_syncs_stop_and_say_so() -> None:
    w = TimingWatchdog()
    for _ in range(100):                                # the loop established: armed
        w.observe(1)
    assert w.armed
    breach = ""
    for age in range(2, 2 + 20):                        # nothing new: the command grows older every SYNC
        breach = w.observe(age, new=False)
        if breach:
            break
    assert w.consecutive == 20 and "20 consecutive SYNCs" in breach and "limit 20" in breach
    assert w.observe(30, new=False) == ""               # reported once


def test_commands_too_old_count_as_missing() -> None:
    w = TimingWatchdog(WatchdogConfig(max_age=10))
    for _ in range(100):
        w.observe(1)
    breach = ""
    for _ in range(25):
        breach = w.observe(11) or breach                # new every SYNC but 11 SYNCs behind
    assert "consecutive SYNCs without a fresh command" in breach


def test_a_burst_warns_before_it_stops() -> None:
    w = TimingWatchdog()
    for _ in range(200):
        w.observe(0)
    for age in range(1, 1 + 10):                        # a 10-SYNC stall: a burst, no stop
        assert w.observe(age, new=False) == ""
    for _ in range(10):
        w.observe(0)
    assert "burst: 10 consecutive" in w.warning(w.take_longest())
    assert w.warning(w.take_longest()) == ""            # the next period saw no burst


def test_a_start_up_stall_before_the_loop_is_established_only_warns() -> None:
    w = TimingWatchdog()
    for age in range(40):                               # the first commands trickle in through cold processes
        assert w.observe(age, new=age % 8 == 0) == ""
    assert not w.armed and "burst" in w.warning(w.take_longest())


def test_a_poor_fresh_share_over_the_window_stops() -> None:
    w = TimingWatchdog(WatchdogConfig(window=100, grace_cycles=100))
    breach = ""
    for k in range(300):                                # a command every 2.5 SYNCs: never 20 missing in a row
        breach = w.observe(1, new=k % 5 < 2) or breach
    assert w.consecutive < 20
    assert "of the last 100 SYNCs had a fresh command" in breach


def test_a_stall_of_the_drivers_cycle_counts_its_skipped_syncs_as_missing() -> None:
    """The cycle thread woke 25 periods late: 24 SYNCs never went out, the drives ran open loop as long as
    for 24 missing commands. The on-time command after the stall does not hide it: a stop."""
    w = TimingWatchdog()
    for _ in range(200):
        w.observe(0)
    breach = w.observe(0, skipped=24)
    assert "24 consecutive SYNCs" in breach and "the last 24 never sent" in breach
    assert w.missing == 24 and w.observed == 224 and w.consecutive == 24   # (the stop: not applied)


def test_a_stall_of_stop_cycles_is_a_breach_armed_or_not_and_a_shorter_one_is_left_to_the_next_command() -> None:
    """The SYNC after a stall of the driver's cycle: 300 SYNCs (0.3 s) never sent are a breach at once,
    before the loop is armed too, named in SYNCs and seconds; 19 are left to :meth:`observe`."""
    w = TimingWatchdog()
    for _ in range(10):
        w.observe(0)
    assert not w.armed
    assert w.stall(19, 0.001) == "" and w.missing == 0 and w.consecutive == 0     # not counted here
    breach = w.stall(300, 0.001)
    assert breach == w.breach and "300 consecutive SYNCs" in breach and "the last 300 never sent" in breach
    assert "stalled 300 SYNCs, 0.300 s" in breach and w.missing == 300 and w.longest == 300
    assert w.stall(2000, 0.001) == breach                   # latched once: the first breach stays


def test_short_stalls_of_the_cycle_warn_and_a_host_that_skips_half_its_syncs_stops() -> None:
    w = TimingWatchdog(WatchdogConfig(window=100, grace_cycles=100))
    for _ in range(200):
        w.observe(0)
    assert w.observe(0, skipped=8) == ""                # an 8-period stall: a burst, counted, no stop
    assert w.consecutive == 0 and w.bursts == 1
    assert "burst: 8 consecutive" in w.warning(w.take_longest())
    breach = ""
    for _ in range(100):                                # every SYNC sent after another one skipped
        breach = w.observe(0, skipped=1) or breach
    assert "of the last 100 SYNCs had a fresh command" in breach


def test_watchdog_thresholds_are_checked() -> None:
    with pytest.raises(ValueError, match="warn_cycles"):
        TimingWatchdog(WatchdogConfig(warn_cycles=30, stop_cycles=20))
    with pytest.raises(ValueError, match="min_fresh"):
        TimingWatchdog(WatchdogConfig(min_fresh=0.95, warn_fresh=0.9))


# ---------------------------------------------------------------------------------------- URDF limits

def test_urdf_limits_are_read() -> None:
    lim = read_joint_limits(urdf_path("rdja_bench.urdf"))
    assert lim["output"].upper == pytest.approx(3.1416) and lim["output"].velocity == 40.0
    assert lim["actuator1"].effort == pytest.approx(41.52)
    assert lim["actuator2"].upper == pytest.approx(0.33088)
    arm = read_joint_limits(urdf_path("arm_2link.urdf"))
    assert arm["joint2"].lower == 0.0 and arm["joint2"].upper == pytest.approx(3.1416)


def test_position_beyond_its_urdf_limit_is_named() -> None:
    m = LimitMonitor(limits_of(RDJA_HW), brake_time=0.0)
    assert m.check([0.0, 0.0], [0.0, 0.0], [0.0, 0.0]) == ""
    why = m.check([6.3, 0.0], [0.0, 0.0], [0.0, 0.0])
    assert "actuator1 position +6.3000 rad" in why and "<= 6.2832 rad" in why and "rdja_bench.urdf" in why
    # the output q = J q_A (eq. 3; J = (1/3, 2/3)) on its own: +-pi
    out = LimitMonitor([limits_of(RDJA_HW)[2]], brake_time=0.0)
    J1, J2 = out.channels[0].coeffs
    assert pytest.approx(1 / 3) == J1 and pytest.approx(2 / 3) == J2
    why = out.check([3.15 / J1, 0.0], [0.0, 0.0], [0.0, 0.0])
    assert "output position +3.1500 rad" in why and "<= 3.1416 rad" in why


def test_speed_and_effort_limits_stop() -> None:
    m = LimitMonitor(limits_of(RDJA_HW))
    why = m.check([0.0, 0.0], [70.0, 0.0], [0.0, 0.0])
    assert "actuator1 velocity +70 rad/s beyond its limit 67.5 rad/s" in why
    # braking at 41.5 N m on M_A1 = 6.3e-3 kg m^2 (eq. 46): 0.1 rad from 36 rad/s
    assert m.channels[0].stopping_distance(36.0) == pytest.approx(6.32e-3 * 36.0**2 / (2 * 41.52), rel=0.01)
    why = m.check([6.0, 0.0], [30.0, 0.0], [0.0, 0.0])               # 6 + 30 x 0.01 + 3 x 0.068 > 2 pi: stop now
    assert "actuator1 position +6.0000 rad at +30 rad/s must stay <= 6.2832 rad" in why
    why = LimitMonitor(limits_of(ARM_HW)).check([0.0] * 3, [0.0, 0.0, 21.0], [0.0] * 3, [0.0, 1.57], [0.0, 0.0])
    assert "extensor velocity +21 rad/s beyond its limit 20 rad/s" in why
    why = m.check([0.0, 0.0], [0.0, 0.0], [0.0, 17.0])
    assert "actuator2 effort +17 N m beyond its limit 16.608 N m" in why


def test_moving_towards_a_limit_stops_before_it_is_passed() -> None:
    m = LimitMonitor(limits_of(RDJA_HW), brake_time=0.01)
    # actuator 2 at 0.30 rad moving out at 5 rad/s: 0.35 rad within 10 ms, beyond the 0.331 rad stroke
    why = m.check([0.0, 0.30], [0.0, 5.0], [0.0, 0.0])
    assert "actuator2 position +0.3000 rad" in why
    assert m.check([0.0, 0.30], [0.0, -5.0], [0.0, 0.0]) == ""


def test_soft_limits_cut_only_torque_that_pushes_further_out() -> None:
    m = LimitMonitor(limits_of(RDJA_HW), margin=0.05)
    soft = m.soft[1][1]                                 # actuator 2: 5 % of the range inside the stroke
    assert soft is not None and soft == pytest.approx(0.33088 - 0.05 * 2 * 0.33088)
    tau = [1.0, 2.0]
    assert m.cut_torques(tau, [0.0, soft + 1e-3], [0.0, 0.0]) and tau == [1.0, 0.0]
    tau = [1.0, -2.0]
    assert not m.cut_torques(tau, [0.0, soft + 1e-3], [0.0, 0.0]) and tau == [1.0, -2.0]
    # the output at its soft limit: both actuators' outward shares are cut
    J1 = m.channels[2].coeffs[0]
    hi = m.soft[2][1]
    assert hi is not None
    q_A1 = hi / J1 + 1e-3
    tau = [1.0, 1.0]
    m2 = LimitMonitor([m.channels[2]], margin=0.05)
    assert m2.cut_torques(tau, [q_A1, 0.0], [0.0, 0.0]) and tau == [0.0, 0.0]


def test_arm_joints_from_the_urdf_and_motors_from_the_hardware_file() -> None:
    m = LimitMonitor(limits_of(ARM_HW), brake_time=0.0)
    names = [c.limit.name for c in m.channels]
    assert names == ["mono", "flexor", "extensor", "joint1", "joint2"]
    zero3 = [0.0, 0.0, 0.0]
    assert m.check(zero3, zero3, zero3, [0.0, 1.57], [0.0, 0.0]) == ""
    why = m.check(zero3, zero3, zero3, [0.0, -0.01], [0.0, 0.0])
    assert "joint2 position -0.0100 rad" in why and ">= 0 rad" in why
    why = m.check(zero3, [0.0, 25.0, 0.0], zero3, [0.0, 1.57], [0.0, 0.0])
    assert "flexor velocity" in why


# ------------------------------------------------------------------------------------- stop reactions

def test_stop_reactions_and_stamps() -> None:
    assert stop_target("hold") is DriveState.QUICK_STOP_ACTIVE
    assert stop_target("limp") is DriveState.SWITCH_ON_DISABLED
    with pytest.raises(ValueError, match="hold, limp"):
        stop_target("brake")
    now = 1.8e9
    assert stamp_reason(now - 0.01, now, 1.0, 0.5, wall_clock=True) == ""
    assert "before 2001" in stamp_reason(0.0, now, 1.0, 0.5, wall_clock=True)
    assert "ahead" in stamp_reason(2.0**31 + 1e9, now, 1.0, 0.5, wall_clock=True)
    assert "older" in stamp_reason(now - 5.0, now, 1.0, 0.5, wall_clock=True)
    assert "not finite" in stamp_reason(math.nan, now, 1.0, 0.5, wall_clock=True)
    assert stamp_reason(0.004, 0.005, 1.0, 0.5, wall_clock=False) == ""     # lockstep time starts at 0


def test_a_torque_mode_drive_in_quick_stop_holds_a_loaded_joint() -> None:
    """Category 2 needs no host: the simulated drives' quick-stop hold keeps the RDJ-DA output where it
    was under 5 N m at the output (at zero torque it would run away: 71 rad in 3 s at 1 N m)."""
    from rdja_drivers.sim.drive import SimDrive
    from rdja_drivers.sim.plant import RdjaPlant, make_plant
    from rdja_drivers.sim.simulated_hardware import rdja_hold_gains

    plant = make_plant(RDJA_HW)
    assert isinstance(plant, RdjaPlant)
    holds = rdja_hold_gains(plant)
    drives = [SimDrive(d, 1e-3, hold=g) for d, g in zip(RDJA_HW.drives, holds, strict=True)]
    for d in drives:
        d.mode = 10
        d.state = DriveState.QUICK_STOP_ACTIVE
        d.theta = 0.0
    plant.set_external(np.zeros(3), np.array([0.0, 0.0, 5.0]))
    h = 1e-4
    peak = 0.0
    for _ in range(20_000):                             # 2 s
        theta, omega = plant.shaft_state()
        plant.step(h, [d.motor_torque(theta[i], omega[i], h) for i, d in enumerate(drives)])
        peak = max(peak, abs(float(plant.ground_truth()[0][2])))
    print(f"output held within {1e3 * peak:.2f} mrad under 5 N m")
    assert peak < 0.02
    assert abs(float(plant.ground_truth()[0][2])) < 0.002      # the integrator takes the offset out


def test_a_joint_found_beyond_a_limit_after_recovery_may_come_back() -> None:
    m = LimitMonitor(limits_of(RDJA_HW), brake_time=0.0)
    assert "actuator1 position" in m.check([7.0, 0.0], [0.0, 0.0], [0.0, 0.0])
    m.rearm()
    assert m.check([7.0, 0.0], [0.0, 0.0], [0.0, 0.0]) == ""        # excused: it was out when re-armed
    tau = [1.0, 0.0]
    assert m.cut_torques(tau, [7.0, 0.0], [0.0, 0.0]) and tau == [0.0, 0.0]   # but not pushed further
    assert m.check([6.0, 0.0], [0.0, 0.0], [0.0, 0.0]) == ""        # back inside ...
    assert "actuator1 position" in m.check([6.5, 0.0], [0.0, 0.0], [0.0, 0.0])   # ... and out again: stop


def test_the_limit_check_predicts_over_the_measured_latency() -> None:
    """A sample checked late (a stalled driver thread checks the newest sample only) is already that old
    when its stop reaches the drives: the check predicts over the measured latency too, so a joint moving
    at 24 rad/s stops where a check on time would have let it run on past the limit."""
    sup = Supervisor(SafetyConfig(), LimitMonitor(limits_of(RDJA_HW), brake_time=0.01), period=1e-3)
    # on time (checked 2 SYNCs after the one before, + 1 for the stop): 5.80 + 24 x 0.013 + 3 x 0.044 < 2 pi
    assert sup.on_sample(1_000_000_000, [5.80, 0.0], [24.0, 0.0], [0.0, 0.0], now=1.001) == ""
    assert sup.on_sample(1_001_000_000, [5.80, 0.0], [24.0, 0.0], [0.0, 0.0], now=1.002) == ""
    assert sup.latency == pytest.approx(0.003)
    # the driver stalled 20 ms: the next sample is checked 20 ms after the one before
    assert sup.on_sample(1_002_000_000, [5.00, 0.0], [24.0, 0.0], [0.0, 0.0], now=1.021) == ""
    assert sup.latency == pytest.approx(0.021)
    # the same 5.80 rad at 24 rad/s now stops: 5.80 + 24 x 0.031 + 0.13 > 2 pi
    why = sup.on_sample(1_003_000_000, [5.80, 0.0], [24.0, 0.0], [0.0, 0.0], now=1.022)
    assert "actuator1 position +5.8000 rad" in why
    # the latency is bounded
    sup.on_sample(1_004_000_000, [0.0, 0.0], [0.0, 0.0], [0.0, 0.0], now=1.3)
    assert sup.latency == pytest.approx(LATENCY_BOUND)


def test_a_spring_held_actuator_is_extrapolated_over_a_quarter_period_of_its_spring_at_most() -> None:
    """Actuator 2 ringing on its springs (K_r = 444 N m/rad, M_A2 = 5.4e-3 kg m^2: 45 Hz, a quarter period
    5.5 ms) at 10 rad/s and 30 mrad: free motion over 40 ms would pass the 0.331 rad stroke, the spring
    turns it round first; one running at the stroke still stops."""
    m = LimitMonitor(limits_of(RDJA_HW), brake_time=0.01)
    ch = m.channels[1]
    assert ch.stiffness == pytest.approx(443.904)
    assert ch.quarter_period() == pytest.approx(0.5 * math.pi * math.sqrt(ch.inertia / ch.stiffness))
    assert 0.005 < ch.quarter_period() < 0.006
    assert m.check([0.0, 0.03], [0.0, 10.0], [0.0, 0.0], latency=0.03) == ""
    assert "actuator2 position" in m.check([0.0, 0.30], [0.0, 5.0], [0.0, 0.0], latency=0.03)
    assert m.channels[0].quarter_period() == math.inf


def test_the_start_up_hold_is_reported_only_while_it_holds() -> None:
    """A hold of the first enable waits for the first command; a fault stop in it (which ends the hold) or
    the command that releases it leaves no start-up hold in the snapshot the diagnostics show."""
    for end in ("fault stop", "release"):
        sup = Supervisor(SafetyConfig(), None, period=1e-3)
        sup.restart(True, 0.0, startup=True)
        s = sup.snapshot()
        assert s.holding and s.startup
        assert not sup.watchdog.armed                     # the start-up grace
        if end == "fault stop":
            sup.holding = False                           # what the master's fault stop does
        else:
            assert sup.releases_hold(None, 1.0)           # an open-loop command after the enable
        s = sup.snapshot()
        assert not s.holding and not s.startup, end


def _recovered_supervisor() -> tuple[Supervisor, int]:
    """A supervisor holding after a recovery, 20 samples published since: (it, the newest stamp ns)."""
    sup = Supervisor(SafetyConfig(), None, period=1e-3)
    sup.restart(True, 0.0)
    for k in range(1, 21):
        sup.on_sample(k * 1_000_000, (0.0, 0.0), (0.0, 0.0), (0.0, 0.0))
    return sup, 20 * 1_000_000


def test_a_take_over_needs_a_young_command_and_is_lost_when_the_controller_falls_behind() -> None:
    """After a recovery the hold ends only with a command at most take_over_max_age (5) SYNCs old; in the
    200 SYNCs that follow, one more than 5 old loses the take-over (the driver holds again), where the
    steady state tolerates up to max_age (10)."""
    sup, newest = _recovered_supervisor()
    assert not sup.releases_hold(newest - 8_000_000, 0.0)      # 8 SYNCs old: not a take-over
    assert sup.holding
    assert sup.releases_hold(newest - 2_000_000, 0.0)          # 2 old: released, the take-over begins
    assert sup.watchdog.take_over_left == 200
    ns = newest
    for _ in range(50):                                        # following, 2 SYNCs late
        ns += 1_000_000
        sup.on_sample(ns, (0.0, 0.0), (0.0, 0.0), (0.0, 0.0))
        assert sup.on_command(ns - 2_000_000, True) == "" and not sup.watchdog.take_over_lost
    ns += 1_000_000
    sup.on_sample(ns, (0.0, 0.0), (0.0, 0.0), (0.0, 0.0))
    assert sup.on_command(ns - 8_000_000, True) == ""          # 8 behind: not a breach ...
    assert "take-over lost: a command answering a sample 8 SYNCs old" in sup.watchdog.take_over_lost


def test_only_an_old_answer_loses_a_take_over_and_after_it_the_steady_rules_apply() -> None:
    sup, newest = _recovered_supervisor()
    assert sup.releases_hold(newest, 0.0)
    w = sup.watchdog
    assert w.observe(0, skipped=6) == "" and not w.take_over_lost     # a stall of the driver: not judged here
    for age in range(1, 12):                                   # nor a burst of missing ones (up to the stop)
        assert w.observe(age, new=False) == "" and not w.take_over_lost
    sup, newest = _recovered_supervisor()
    assert sup.releases_hold(newest, 0.0)
    w = sup.watchdog
    for _ in range(200):
        w.observe(1)
    assert w.take_over_left == 0
    assert w.observe(9) == "" and not w.take_over_lost         # steady state: up to max_age


def test_once_a_controller_answered_the_samples_an_open_loop_command_releases_no_hold() -> None:
    """An outside stream that answers no sample: before any controller it may release a hold (an open-loop
    user's), after a controller answered the samples it may not, whatever it commands; the controller's
    own answer still does."""
    sup, newest = _recovered_supervisor()
    assert sup.releases_hold(None, arrival=1.0) and not sup.holding       # open loop, no controller yet
    sup, newest = _recovered_supervisor()
    sup.holding = False
    assert sup.on_command(newest, True) == "" and sup.closed_loop          # a controller answered SYNC 20
    sup.restart(True, 0.02)                                                # a stop and ~/recover
    for k in range(21, 31):
        sup.on_sample(k * 1_000_000, (0.0, 0.0), (0.0, 0.0), (0.0, 0.0))
    assert not sup.releases_hold(None, arrival=5.0) and sup.holding       # the outside stream: still held
    assert not sup.releases_hold(1_798_000_000_000_000_000, arrival=5.0) and sup.holding
    assert sup.releases_hold(30 * 1_000_000, arrival=5.0) and not sup.holding   # the controller's answer


def test_take_over_thresholds_are_checked() -> None:
    with pytest.raises(ValueError, match="take_over_max_age"):
        TimingWatchdog(WatchdogConfig(max_age=4, take_over_max_age=5))
    with pytest.raises(ValueError, match="take_over_cycles"):
        TimingWatchdog(WatchdogConfig(take_over_cycles=-1))
