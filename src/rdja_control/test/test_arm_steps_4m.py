"""The arm steps for either structure: the 4m estimator and set-points, the equilibrium load (held, refused,
scheduled), and the damping through the equilibrium."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rdja_control.arm.estimator_step import ArmEstimate, ArmEstimatorStep, ArmReading
from rdja_control.arm.setpoint_step import ArmSetpointStep, MotorSample, Setpoints
from rdja_control.step import Drop
from rdja_description.arm.inverse import LoadError, holding_torque, loaded_motor_angles, motor_angles_4m
from rdja_description.arm.kinematics import end_effector_force, forward_kinematics
from rdja_description.arm.torque import joint_torque_4m, spring_jacobian_4m
from rdja_description.params import load_arm

P4 = load_arm("salvucci2013_4m")
P1 = load_arm("salvucci2013")
THETA = np.array([0.2, math.radians(80.0)])


def sample(k: int, motors: np.ndarray) -> MotorSample:
    return MotorSample(t=k * 2e-3, stamp_ns=k * 2_000_000, motors=np.asarray(motors, dtype=float))


def test_the_4m_estimate_is_the_force_of_its_four_springs() -> None:
    step = ArmEstimatorStep(P4, structure="4m")
    m = motor_angles_4m(P4, THETA, 10.0) + np.array([0.02, 0.0, -0.01, 0.005])
    assert step.step(ArmReading(1e-3, 1_000_000, m, True)) is None          # waits for the joints
    out = step.step(ArmReading(1e-3, 1_000_000, THETA, False))
    assert isinstance(out, ArmEstimate)
    T = joint_torque_4m(P4, THETA, m)
    np.testing.assert_allclose(out.T, T, rtol=1e-12)
    np.testing.assert_allclose(out.F, end_effector_force(P4, THETA, T), rtol=1e-12)
    bad = step.step(ArmReading(2e-3, 2_000_000, m[:3], True))
    assert isinstance(bad, Drop) and bad.kind == "malformed" and "4 positions" in bad.reason
    with pytest.raises(ValueError, match="describes a 4m arm"):
        ArmEstimatorStep(P4)                                                 # (the 1m2b's, by default)


def test_the_4m_setpoints_reach_the_equilibrium_of_both_pairs() -> None:
    step = ArmSetpointStep(P4, 5.0, structure="4m")
    start = motor_angles_4m(P4, (0.0, math.pi / 2), 5.0)
    step.hold_pose((0.0, math.pi / 2))
    xy = forward_kinematics(P4, THETA)
    step.set_equilibrium(xy)
    out = None
    for k in range(2000):
        out = step.step(sample(k, start))
    assert isinstance(out, Setpoints) and step.target is not None
    np.testing.assert_allclose(out.position, motor_angles_4m(P4, step.target.theta, 5.0), rtol=1e-12)
    np.testing.assert_allclose(step.target.theta, THETA, atol=1e-12)
    assert isinstance(step.step(sample(3000, start[:3])), Drop)


def test_the_equilibrium_load_is_held_and_a_load_beyond_the_motors_refused() -> None:
    step = ArmSetpointStep(P4, 5.0, structure="4m")
    target = step.set_equilibrium(forward_kinematics(P4, THETA))
    F = np.array([0.0, 6.0])                         # tau1 = x_tip F_y = 5.7 N m of the pair's 9.5
    step.set_load(F)
    expected = loaded_motor_angles(P4, "4m", target.theta, 5.0, holding_torque(P4, target.theta, F))
    np.testing.assert_array_equal(step.target_motors(), expected)
    with pytest.raises(LoadError, match="above its limit"):
        step.set_load((200.0, 0.0))
    assert step.load == (0.0, 6.0)                                           # the last valid load kept
    # A target or a co-contraction the load in force cannot be held with is refused, the old ones kept.
    with pytest.raises(LoadError):
        step.set_co_contraction(95.0)
    with pytest.raises(LoadError):
        step.set_equilibrium(forward_kinematics(P4, (0.0, math.radians(40.0))))  # x_tip 1.77 m: 10.6 N m
    assert step.f_cc == 5.0 and step.target is target
    step.set_co_contraction(20.0)


def test_a_stamped_load_waits_for_its_sample_and_an_unstamped_one_acts_at_once() -> None:
    step = ArmSetpointStep(P1, 5.0)
    step.set_equilibrium(forward_kinematics(P1, THETA))
    m = step.target_motors()
    assert m is not None
    step.step(sample(1, m))
    assert step.set_load((1.0, 0.0), stamp_ns=5 * 2_000_000) and step.load == (0.0, 0.0)
    assert step.set_load((2.0, 0.0), stamp_ns=9 * 2_000_000)
    step.step(sample(4, m))
    assert step.load == (0.0, 0.0)
    step.step(sample(5, m))
    assert step.load == (1.0, 0.0)                                           # from its stamp exactly
    step.step(sample(9, m))
    assert step.load == (2.0, 0.0)
    assert step.set_load((3.0, 0.0), stamp_ns=20 * 2_000_000)
    assert not step.set_load((0.5, 0.0))                                     # at once: the schedule dropped
    step.step(sample(25, m))
    assert step.load == (0.5, 0.0)
    with pytest.raises(ValueError, match="finite"):
        step.set_load((math.nan, 0.0))


def test_the_damping_moves_the_equilibrium_against_the_joint_speed() -> None:
    """theta_eq = theta_target - tau_d theta': the motors move by D tau_d theta' / r_m; at rest nothing."""
    tau = 0.2
    step = ArmSetpointStep(P4, 5.0, structure="4m", damping_time=tau, max_speed=100.0)
    step.set_equilibrium(forward_kinematics(P4, THETA))
    m = step.target_motors()
    assert m is not None
    v = np.array([0.3, -0.5])                                                # rad/s
    step.step(sample(0, m))                                                  # (the set-points start here)
    for k in range(200):                                                     # 0.4 s of a steady motion
        step.observe_joints(k * 2e-3, THETA + v * k * 2e-3)
    out = step.step(sample(200, m))
    assert isinstance(out, Setpoints)
    np.testing.assert_allclose(out.position, m + spring_jacobian_4m(P4) @ (tau * v) / P4.r_m, rtol=1e-6)
    for k in range(200, 400):                                                # and still again
        step.observe_joints(k * 2e-3, THETA + v * 0.398)
    out = step.step(sample(400, m))
    assert isinstance(out, Setpoints)
    np.testing.assert_allclose(out.position, m, atol=1e-9)
    off = ArmSetpointStep(P4, 5.0, structure="4m")                           # damping off: the joints ignored
    off.set_equilibrium(forward_kinematics(P4, THETA))
    off.observe_joints(0.0, THETA)
    off.observe_joints(2e-3, THETA + 0.01)
    out = off.step(sample(1, m))
    assert isinstance(out, Setpoints)
    np.testing.assert_array_equal(out.position, m)
