"""The ROS-free helpers of the control nodes: gain ramp, command limits, set-point rate limit."""

from __future__ import annotations

import numpy as np
import pytest

from rdja_control.arm.setpoint_step import rate_limited
from rdja_control.rdja.command_limits import limit_command
from rdja_control.rdja.ramp import SMOOTHSTEP_MAX_SLOPE, GainRamp, GainTargets, smoothstep
from rdja_description.params import load_rdja
from rdja_description.rdja.model import RdjaModel


@pytest.fixture(scope="module")
def model() -> RdjaModel:
    return RdjaModel.from_params(load_rdja("nagai2011"))


def test_smoothstep_ends_flat_and_slope_bounded() -> None:
    u = np.linspace(0.0, 1.0, 100001)
    s = np.array([smoothstep(x) for x in u])
    assert s[0] == 0.0 and s[-1] == 1.0
    slope = np.diff(s) / np.diff(u)
    assert slope.max() == pytest.approx(SMOOTHSTEP_MAX_SLOPE, rel=1e-6)
    assert slope[0] < 1e-4 and slope[-1] < 1e-4
    assert smoothstep(-1.0) == 0.0 and smoothstep(2.0) == 1.0


def test_ramp_is_anchored_at_the_first_sample_and_ends_on_target() -> None:
    a, b = GainTargets(50.0, 0.7, 0.7), GainTargets(500.0, 0.5, 0.9)
    ramp = GainRamp(a, b, duration=0.2)
    assert ramp.value(123.0) == a               # not anchored yet: still the start
    ramp = ramp.anchored(10.0)
    assert ramp.anchored(11.0).t0 == 10.0       # anchoring twice keeps the first
    assert ramp.value(10.0) == a
    mid = ramp.value(10.1)
    assert mid.Kd == pytest.approx(275.0) and mid.zeta == pytest.approx(0.6)
    assert ramp.value(10.2) == b and ramp.done(10.2) and not ramp.done(10.19)
    # Per 1 ms sample the stiffness moves at most 1.5 h / T of the whole change.
    steps = np.diff([ramp.value(10.0 + k * 1e-3).Kd for k in range(201)])
    assert np.max(np.abs(steps)) <= SMOOTHSTEP_MAX_SLOPE * 1e-3 / 0.2 * 450.0 * (1 + 1e-9)
    with pytest.raises(ValueError):
        GainRamp(a, b, duration=0.0)


def test_torque_and_power_limits(model: RdjaModel) -> None:
    tau_A_max = model.N * model.tau_m_max   # 41.5 and 16.6 N m (eq. 46)
    cmd = limit_command(model, (100.0, -100.0), (0.0, 0.0), 0.0)
    np.testing.assert_allclose(cmd.tau_Am, (tau_A_max[0], -tau_A_max[1]))
    assert cmd.hit == ("torque/power",)
    # At 5 rad/s on actuator 1 the 50 W limit allows 10 N m (eq. 47).
    cmd = limit_command(model, (30.0, 1.0), (5.0, 0.0), 0.0)
    assert cmd.tau_Am[0] == pytest.approx(50.0 / 5.0)
    assert cmd.tau_Am[1] == 1.0
    inside = limit_command(model, (1.0, -1.0), (0.1, 0.1), 0.01)
    np.testing.assert_array_equal(inside.tau_Am, (1.0, -1.0))
    assert inside.hit == ()


def test_speed_and_stroke_guards(model: RdjaModel) -> None:
    fast = model.speed_A_max[0] * 1.01
    cmd = limit_command(model, (0.1, 0.0), (fast, 0.0), 0.0)
    assert cmd.tau_Am[0] == 0.0 and "speed" in cmd.hit          # no torque that speeds it up
    cmd = limit_command(model, (-0.1, 0.0), (fast, 0.0), 0.0)
    assert cmd.tau_Am[0] == pytest.approx(-0.1)                 # braking is allowed
    edge = 0.96 * model.stroke
    cmd = limit_command(model, (0.0, 2.0), (0.0, 0.0), edge)
    assert cmd.tau_Am[1] == 0.0 and "stroke" in cmd.hit          # no push beyond the stroke
    cmd = limit_command(model, (0.0, -2.0), (0.0, 0.0), edge)
    assert cmd.tau_Am[1] == -2.0                                 # pulling back is allowed
    with pytest.raises(ValueError):
        limit_command(model, (float("nan"), 0.0), (0.0, 0.0), 0.0)
    with pytest.raises(ValueError):
        limit_command(model, (0.0, 0.0, 0.0), (0.0, 0.0), 0.0)


def test_rate_limit_moves_all_motors_together() -> None:
    a = np.array([0.0, 0.0, 0.0])
    b = np.array([1.0, -0.5, 0.25])
    step = rate_limited(a, b, 0.1)
    np.testing.assert_allclose(step, b * 0.1)                    # on the line a -> b
    assert np.max(np.abs(step - a)) == pytest.approx(0.1)
    np.testing.assert_array_equal(rate_limited(b - 0.01, b, 0.1), b)
