"""What the master lets through: torque, power, speed and stroke limits (eq. 44-47) and set-point speed."""

from __future__ import annotations

import pytest

from rdja_drivers.hardware import load_hardware
from rdja_drivers.limits import SETPOINT_RAMP_TIME, limit_setpoint, limit_torque

HW = load_hardware("nagai2011")
A1, A2 = HW.drives


def test_torque_limit_is_N_tau_max() -> None:
    assert A1.tau_A_max == pytest.approx(60 * 0.692)           # eq. 46
    assert limit_torque(A1, 100.0, 0.0, 0.0) == (pytest.approx(41.52), True)
    assert limit_torque(A1, -100.0, 0.0, 0.0) == (pytest.approx(-41.52), True)
    assert limit_torque(A1, 3.0, 0.0, 0.0) == (3.0, False)


def test_power_limit_caps_torque_at_speed() -> None:
    tau, cut = limit_torque(A1, 5.0, 20.0, 0.0)                  # 5 N m at 20 rad/s would be 100 W
    assert cut and tau == pytest.approx(50.0 / 20.0)            # eq. 47: tau q' <= 50 W while motoring
    assert limit_torque(A1, -5.0, -20.0, 0.0) == (pytest.approx(-2.5), True)   # motoring backwards alike
    # braking (tau q' < 0) is bounded by the torque limit only (rdja_description.rdja.limits)
    assert limit_torque(A1, -5.0, 20.0, 0.0) == (-5.0, False)
    assert limit_torque(A1, -100.0, 20.0, 0.0) == (pytest.approx(-41.52), True)


def test_a_non_finite_command_or_sample_sends_zero_torque() -> None:
    for args in ((float("nan"), 0.0, 0.0), (1.0, float("inf"), 0.0), (1.0, 0.0, float("nan"))):
        assert limit_torque(A2, *args) == (0.0, True)


def test_speed_limit_allows_braking_only() -> None:
    v = A1.speed_A_max                                           # 4050 / 60 = 67.5 rad/s (eq. 45)
    assert v == pytest.approx(67.5)
    assert limit_torque(A1, 0.5, v, 0.0) == (0.0, True)
    assert limit_torque(A1, -0.5, v, 0.0) == (-0.5, False)


def test_stroke_guard_of_the_springs() -> None:
    s = A2.stroke
    assert s is not None
    assert s == pytest.approx(0.0225 / (2 * 0.034))              # eq. 44
    assert limit_torque(A2, 1.0, 0.0, s + 1e-3) == (0.0, True)   # no push further out
    assert limit_torque(A2, -1.0, 0.0, s + 1e-3) == (-1.0, False)
    assert limit_torque(A2, 1.0, 0.0, s - 1e-3) == (1.0, False)
    assert A1.stroke is None


def test_setpoint_moves_at_most_at_the_speed_limit() -> None:
    arm = load_hardware("salvucci2013").drives[0]
    step = arm.speed_A_max * 1e-3
    assert limit_setpoint(arm, 1.0, 0.0, 1e-3)[::2] == (pytest.approx(step), True)
    assert limit_setpoint(arm, -1.0, 0.0, 1e-3)[::2] == (pytest.approx(-step), True)
    assert limit_setpoint(arm, 0.5 * step, 0.0, 1e-3)[::2] == (0.5 * step, False)
    assert limit_setpoint(arm, 1.0, 0.0, 1e-3, 0.95)[::2] == (pytest.approx(0.95 * step), True)


def test_setpoint_profile_ramps_its_speed_and_arrives_without_passing_the_target() -> None:
    """The master's profile (soft speed limit, speed ramped over SETPOINT_RAMP_TIME): a jump of 1 rad is
    followed at most at 95 % of the speed limit, with no speed step larger than the ramp allows, and ends
    on the target without passing it."""
    arm = load_hardware("salvucci2013").drives[0]
    T, v_soft = 1e-3, 0.95 * arm.speed_A_max
    x, v, speeds, arrival = 0.0, 0.0, [], -1
    for k in range(2000):
        x, v, cut = limit_setpoint(arm, 1.0, x, T, 0.95, v)
        speeds.append(v)
        assert x <= 1.0 + 1e-12
        if not cut and arrival < 0:
            arrival = k
    assert x == 1.0 and speeds[-1] == 0.0
    assert max(speeds) == pytest.approx(v_soft)
    steps = [abs(b - a) for a, b in zip([0.0, *speeds], speeds, strict=False)]
    dv = v_soft * T / SETPOINT_RAMP_TIME
    assert max(steps[:arrival]) <= dv + 1e-9          # ramped; the SYNC that lands on the target, and the
    assert max(steps[arrival:]) <= 2.0 * dv           # one after, change the speed by less than two ramp steps
