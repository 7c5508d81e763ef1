"""The per-sample step objects (rdja_control.step): their outputs, and the drops with their reasons."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rdja_control.arm.estimator_step import ArmEstimate, ArmEstimatorStep, ArmReading
from rdja_control.arm.setpoint_step import ArmSetpointStep, MotorSample, Setpoints
from rdja_control.rdja.controller_step import Command, ImpedanceStep, Reference
from rdja_control.rdja.estimator_step import ActuatorSample, JointEstimate, RdjaEstimatorStep
from rdja_control.rdja.impedance import ImpedanceGains, ImpedanceLaw
from rdja_control.rdja.ramp import GainTargets
from rdja_control.step import Drop
from rdja_description.arm.inverse import motor_angles_1m2b
from rdja_description.arm.kinematics import end_effector_force
from rdja_description.arm.torque import joint_torque_1m2b
from rdja_description.params import load_arm, load_rdja
from rdja_description.rdja.model import RdjaModel

MODEL = RdjaModel.from_params(load_rdja("nagai2011"))
ARM = load_arm("salvucci2013")


def actuator(k: int, q_A: tuple[float, float], v: tuple[float, float] = (0.0, 0.0),
             tau: tuple[float, float] = (0.0, 0.0)) -> ActuatorSample:
    return ActuatorSample(t=k * 1e-3, stamp_ns=k * 1_000_000, q_A=np.array(q_A), q_A_dot=np.array(v),
                          tau_Am=np.array(tau))


def estimate(k: int, q1: float = 0.01, q2: float = 0.002, tau_E: float = 0.0) -> JointEstimate:
    return JointEstimate(stamp_ns=k * 1_000_000, q=q1 + q2, q1=q1, q2=q2, q_A2e=q2 / MODEL.J2, q_dot=0.0,
                         q1_dot=0.0, q2_dot=0.0, q_A2_dot=0.0, tau_E=tau_E, tau_1=0.0, tau_2=0.0,
                         tau_A2k=-MODEL.K_r * q2 / MODEL.J2)


# ------------------------------------------------------------------------------------------ estimator


def test_the_estimate_of_a_sample_at_rest_is_the_kinematics_and_the_spring() -> None:
    step = RdjaEstimatorStep(MODEL, spring_zero=0.001)
    out = step.step(actuator(1, (0.2, 0.011)))
    assert isinstance(out, JointEstimate)
    assert out.q1 == MODEL.J1 * 0.2 and out.q2 == MODEL.J2 * 0.011 and out.q == out.q1 + out.q2   # eq. 17-18
    assert out.q_A2e == pytest.approx(0.010)
    assert out.tau_A2k == pytest.approx(-MODEL.K_r * 0.010)                                      # eq. 39
    assert out.stamp_ns == 1_000_000


@pytest.mark.parametrize(("sample", "kind", "match"), [
    (actuator(1, (math.nan, 0.0)), "malformed", "q_A must be finite"),
    (ActuatorSample(1e-3, 1, np.zeros(3), np.zeros(2), np.zeros(2)), "malformed", "2 values"),
    (actuator(1, (0.0, 0.0), tau=(0.0, math.inf)), "malformed", "tau_Am"),
    (actuator(5, (0.0, 0.0)), "stale", "not later"),
])
def test_a_bad_or_stale_sample_is_dropped_and_changes_nothing(sample: ActuatorSample, kind: str, match: str) -> None:
    step = RdjaEstimatorStep(MODEL)
    assert isinstance(step.step(actuator(5, (0.1, 0.0))), JointEstimate)
    before = (step.last_t, step.obs_state, step.vel_state, len(step.window))
    out = step.step(sample)
    assert isinstance(out, Drop) and out.kind == kind and match in out.reason
    assert (step.last_t, step.obs_state, step.vel_state, len(step.window)) == before


def test_a_missing_sensor_reading_is_a_stale_drop_of_the_sensor() -> None:
    step = RdjaEstimatorStep(MODEL, use_sensor=True, sensor_timeout=0.01)
    out = step.step(actuator(1, (0.0, 0.0)))
    assert isinstance(out, Drop) and out.kind == "stale" and out.source == "sensor"
    step.sensor_reading(2e-3, 1.25)
    out = step.step(actuator(2, (0.0, 0.0)))
    assert isinstance(out, JointEstimate) and out.tau_E == 1.25


def test_a_gap_restarts_the_observer() -> None:
    step = RdjaEstimatorStep(MODEL, max_gap=0.05)
    step.step(actuator(1, (0.0, 0.0)))
    step.step(actuator(200, (0.0, 0.0)))
    assert step.restarts == 1


# ------------------------------------------------------------------------------------------ controller


def test_the_first_command_is_eq_42_holding_the_start_up_angle() -> None:
    gains = ImpedanceGains.from_targets(MODEL, 200.0, 0.7, 0.7)
    step = ImpedanceStep(MODEL, GainTargets(200.0, 0.7, 0.7))
    e = estimate(1, tau_E=0.5)
    cmd = step.step(e)
    assert isinstance(cmd, Command) and cmd.hit == ()
    assert step.reference == Reference(e.q, 0.0, f"holding the start-up output angle {e.q:.6g} rad")
    want = ImpedanceLaw(MODEL, gains).torque(e.q1, e.q, 0.0, 0.0, e.tau_A2k, 0.5, e.q, 0.0)
    np.testing.assert_array_equal(cmd.tau_Am, want)
    step.set_reference(Reference(0.05))
    assert step.reference == Reference(0.05)


def test_the_controller_drops_stale_and_inconsistent_samples() -> None:
    step = ImpedanceStep(MODEL, GainTargets(200.0, 0.7, 0.7))
    assert isinstance(step.step(estimate(3)), Command)
    stale = step.step(estimate(3))
    assert isinstance(stale, Drop) and stale.kind == "stale"
    bad = estimate(4)
    bad = JointEstimate(**{**bad.__dict__, "q": bad.q + 1e-3})
    out = step.step(bad)
    assert isinstance(out, Drop) and out.kind == "malformed" and "eq. 18" in out.reason
    assert step.last_ns == 3_000_000 and step.steps == 1


def test_an_absurd_command_is_limited() -> None:
    step = ImpedanceStep(MODEL, GainTargets(200.0, 0.7, 0.7))
    cmd = step.step(estimate(1, tau_E=500.0))
    assert isinstance(cmd, Command) and "torque/power" in cmd.hit
    assert np.all(np.abs(cmd.tau_Am) <= MODEL.tau_A_max * (1 + 1e-12))
    unlimited = ImpedanceStep(MODEL, GainTargets(200.0, 0.7, 0.7), limits=False).step(estimate(1, tau_E=500.0))
    assert isinstance(unlimited, Command) and np.abs(unlimited.tau_Am).max() > MODEL.tau_A_max.max()


# ------------------------------------------------------------------------------------------ arm


def test_the_arm_estimate_pairs_motor_and_joint_readings() -> None:
    step = ArmEstimatorStep(ARM, pair_tolerance=2e-4)
    theta = np.array([0.1, 1.4])
    m = motor_angles_1m2b(ARM, theta, 20.0) + np.array([0.05, 0.0, 0.0])
    assert step.step(ArmReading(1e-3, 1_000_000, m, motors=True)) is None   # waits for its partner
    out = step.step(ArmReading(1.1e-3, 1_100_000, theta, motors=False))
    assert isinstance(out, ArmEstimate) and out.stamp_ns == 1_100_000
    np.testing.assert_array_equal(out.T, joint_torque_1m2b(ARM, theta, m))
    np.testing.assert_allclose(out.F, end_effector_force(ARM, theta, out.T))
    stale = step.step(ArmReading(1e-3, 1_000_000, m, motors=True))
    assert isinstance(stale, Drop) and stale.kind == "stale"
    bad = step.step(ArmReading(2e-3, 2_000_000, np.zeros(2), motors=True))
    assert isinstance(bad, Drop) and bad.kind == "malformed"


def test_the_arm_setpoints_start_at_the_measured_motors_and_move_at_the_rate_limit() -> None:
    step = ArmSetpointStep(ARM, 20.0, max_speed=2.0, max_interval=0.01)
    measured = np.array([0.0, 0.1, -0.1])
    assert step.step(MotorSample(0.0, 0, measured)) is None           # no target yet
    step.hold_pose((0.2, 1.3))
    goal = step.target_motors()
    assert goal is not None
    first = step.step(MotorSample(1e-3, 1_000_000, measured))
    assert isinstance(first, Setpoints)
    assert np.max(np.abs(first.position - measured)) == pytest.approx(2.0 * 1e-3)
    later = step.step(MotorSample(1.0, 1_000_000_000, measured))       # a long gap moves max_interval's worth
    assert isinstance(later, Setpoints)
    assert np.max(np.abs(later.position - first.position)) == pytest.approx(2.0 * 0.01)
    assert isinstance(step.step(MotorSample(0.5, 1, measured)), Drop)
    with pytest.raises(ValueError):
        step.set_co_contraction(-1.0)
    assert step.f_cc == 20.0
