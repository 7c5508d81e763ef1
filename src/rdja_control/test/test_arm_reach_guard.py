"""The arm controller's step with its reach guard: moves that could swing a joint past its URDF limits are
refused with the reason and change nothing; a stop's hold and the move back after it (ROS-free)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rdja_control.arm.reach_guard import ReachGuard, UnsafeMoveError
from rdja_control.arm.setpoint_step import ArmSetpointStep, MotorSample, Setpoints
from rdja_description.arm.inverse import equilibrium_1m2b, motor_angles_1m2b
from rdja_description.arm.kinematics import inverse_kinematics
from rdja_description.arm.overshoot import OvershootModel
from rdja_description.arm.urdf import ArmModel
from rdja_description.joint_limits import position_limits
from rdja_description.params import load_arm

P = load_arm("salvucci2013")
MODEL = OvershootModel(P, ArmModel(P.urdf))
LOWER, UPPER = position_limits(P.urdf, ("joint1", "joint2"))
START = np.array([0.0, math.pi / 2])


def guarded(upper2: float = UPPER[1], f_cc: float = 5.0) -> ArmSetpointStep:
    """A step at rest at START (5 N), measured there, with joint 2's upper limit ``upper2`` rad."""
    guard = ReachGuard(MODEL, ("joint1", "joint2"), LOWER, (UPPER[0], upper2))
    step = ArmSetpointStep(P, f_cc, guard=guard)
    guard.measure(START, (0.0, 0.0))
    step.hold_pose(START)
    out = step.step(MotorSample(0.0, 0, motor_angles_1m2b(P, START, 5.0)))
    assert isinstance(out, Setpoints)
    return step


def test_equilibria_whose_swing_leaves_the_range_are_refused_and_change_nothing() -> None:
    """(0.3, 0) m, 17 deg from the fold, from (0, 90 deg) at 2 rad/s and 5 N: joint 2 may swing to 4.39 rad
    (eq. 4: margin 1.55 rad), refused naming the joint, the angle, the limit and the margin; (0.8, 0.3) m
    reaches 3.13 rad at most and is taken, its reach kept for the diagnostics."""
    step = guarded()
    kept, setpoint = step.target, step.setpoint
    for xy in ((0.3, 0.0), (0.1, 0.0), (0.02, 0.0), (0.6, 0.0)):
        with pytest.raises(UnsafeMoveError, match=r"joint2 may swing (up|down) to .* its limit .*overshoot margin"):
            step.set_equilibrium(xy)
        assert step.target is kept and step.setpoint is setpoint and step.reach is None
    with pytest.raises(UnsafeMoveError, match=r"joint2 may swing up to 4\.390 rad.*3\.1416 rad.*margin 1\.550"):
        step.set_equilibrium((0.3, 0.0))
    target = step.set_equilibrium((0.8, 0.3))
    assert step.target is target and step.reach is not None
    assert step.reach.high[1] == pytest.approx(3.130, abs=1e-3) and step.reach.high[1] < UPPER[1]
    step.set_equilibrium((1.0, 1.0))                # back towards the start: fine


def test_a_slower_rate_limit_lets_a_far_move_fit_and_a_faster_one_is_refused() -> None:
    """The swing of a long move grows with the rate limit (2 |c| / omega): (0.6, 0) m fits at 0.5 rad/s;
    raising max_speed to 2 rad/s during that move is refused with the reason, as is a co-contraction whose
    softer springs let the move swing further than a limit allows."""
    step = guarded()
    step.max_speed = 0.5
    step.set_equilibrium((0.6, 0.0))
    assert step.reach is not None and step.reach.high[1] < UPPER[1]
    with pytest.raises(UnsafeMoveError, match="joint2 may swing up"):
        step.check_speed(2.0)
    step.check_speed(0.4)
    stiff = guarded(upper2=3.10, f_cc=100.0)
    stiff.set_equilibrium((0.8, 0.3))               # at 100 N joint 2 reaches 3.076 rad at most
    with pytest.raises(UnsafeMoveError, match=r"joint2 may swing up to 3\.130 rad, above its limit 3\.1 rad"):
        stiff.check_co_contraction(5.0)
    stiff.check_co_contraction(50.0)
    assert stiff.f_cc == 100.0


def test_the_measured_swing_counts_and_a_joint_outside_its_range_may_only_come_back() -> None:
    """A joint swinging already adds its free amplitude (eq. 2); one beyond its limit (on its end stop) is
    checked against its other limit only: moved back in it may swing on its stop's side, not past the other."""
    step = guarded()
    assert step.guard is not None
    step.guard.measure(START, (0.0, 3.0))            # swinging at 3 rad/s
    with pytest.raises(UnsafeMoveError):
        step.set_equilibrium((0.8, 0.3))
    out = guarded()
    guard = out.guard
    assert guard is not None
    beyond = np.array([0.0, -0.06])
    m_beyond = motor_angles_1m2b(P, (0.0, 0.15), 50.0)        # the link hold's set-points at the soft limit
    guard.measure(beyond, (0.0, 0.0))
    m_in = motor_angles_1m2b(P, (0.0, 0.4), 5.0)
    m_out = motor_angles_1m2b(P, (0.0, -0.3), 5.0)
    assert guard.fitting_speed(m_beyond, m_in, 2.0) == 2.0
    guard.check(m_beyond, m_out, 2.0)                          # (its stop's side)
    m_fold = motor_angles_1m2b(P, (0.0, 3.0), 5.0)
    with pytest.raises(UnsafeMoveError, match="joint2 may swing up"):
        guard.check(m_beyond, m_fold, 2.0)
    guard.measure((0.0, 0.5), (0.0, 0.0))                      # inside again: both limits count
    with pytest.raises(UnsafeMoveError, match="joint2 may swing down"):
        guard.check(m_beyond, m_out, 2.0)
    assert guard.clamped((4.0, -0.06)) == (UPPER[0], 0.0)


def test_while_the_driver_holds_the_setpoints_follow_the_motors_and_the_move_back_is_slowed_to_fit() -> None:
    """A stop (the driver's hold): the set-points are the measured motor angles, so the command that ends
    the hold is where the motors are; when it ends, the move back to the target starts there, at the
    fastest rate limit whose reach fits (eq. 4, bisected), and at max_speed again once it has arrived."""
    step = guarded()
    step.set_equilibrium((1.0, 1.0))
    assert step.guard is not None
    held = motor_angles_1m2b(P, (0.3, 0.2), 50.0)               # where the link hold left the motors
    step.driver_holds("fault stop: limit: joint2 ...")
    assert step.held
    for k in range(1, 4):
        out = step.step(MotorSample(k * 1e-3, k * 1_000_000, held))
        assert isinstance(out, Setpoints) and out.position.tolist() == held.tolist()
    step.guard.measure(equilibrium_1m2b(P, held)[0], (0.0, 0.0))
    text = step.driver_holds("")
    assert not step.held and step.slowed is not None and 0.0 < step.slowed < 2.0, text
    assert "slowed from 2" in text and step.reach is not None
    assert not step.guard.why(step.reach)                      # the slowed move fits ...
    end = motor_angles_1m2b(P, inverse_kinematics(P, (1.0, 1.0)), 5.0)
    assert step.guard.why(step.guard.reach(held, end, 2.0))    # ... where the full rate would not
    last = held
    t = 4e-3
    while step.slowed is not None and t < 60.0:
        speed = step.speed
        out = step.step(MotorSample(t, round(t * 1e9), last))
        assert isinstance(out, Setpoints)
        assert np.max(np.abs(out.position - last)) <= speed * 1e-3 * (1 + 1e-9) + 1e-12
        last = out.position
        t += 1e-3
    assert last.tolist() == end.tolist() and step.speed == 2.0
