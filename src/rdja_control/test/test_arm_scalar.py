"""The scalar (per-sample) 1m2b model equals the matrix formulation, and the steps built on it keep their checks.

The reference is the model as the paper writes it, with numpy's linear algebra: dl = r_m m + D theta
(eq. 13-15), f from the spring laws (eq. 16-18), T = −Dᵀ f (eq. 19) and F = J⁻ᵀ T solved by
``np.linalg.solve`` (eq. 29), at many random poses with theta2 within [1, 179] deg on both elbow branches.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import numpy.typing as npt
import pytest

from rdja_control.arm.estimator_step import ArmEstimate, ArmEstimatorStep, ArmReading
from rdja_control.arm.setpoint_step import ArmSetpointStep, MotorSample, Setpoints, rate_limited
from rdja_control.step import Drop
from rdja_description.arm.constants import ArmConstants
from rdja_description.arm.inputs import floats, vector
from rdja_description.arm.inverse import motor_angles_1m2b
from rdja_description.arm.kinematics import (
    end_effector_force,
    end_effector_force_scalar,
    forward_kinematics,
    jacobian,
    jacobian_scalar,
)
from rdja_description.arm.springs import quadratic_force, sea_force
from rdja_description.arm.torque import (
    elongations_1m2b,
    joint_torque_1m2b,
    joint_torque_1m2b_scalar,
    spring_forces_1m2b,
    spring_jacobian_1m2b,
)
from rdja_description.fast import all_finite
from rdja_description.params import ArmParams, load_arm

Vec = npt.NDArray[np.float64]
P = load_arm("salvucci2013")
N_POSES = 500


def poses(seed: int = 7) -> list[tuple[Vec, Vec]]:
    """(theta, m): random joint angles (theta2 in ±[1, 179] deg) and motor angles that load the springs."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(N_POSES):
        t2 = math.radians(rng.uniform(1.0, 179.0)) * rng.choice([-1.0, 1.0])
        theta = np.array([rng.uniform(-math.pi, math.pi), t2])
        m = motor_angles_1m2b(P, theta, rng.uniform(P.f_cc_min, P.f_cc_max)) + rng.normal(0.0, 0.05, 3)
        out.append((theta, m))
    return out


def reference(p: ArmParams, theta: Vec, m: Vec) -> tuple[Vec, Vec, Vec, Vec]:
    """(dl, f, T, F) in the matrix formulation."""
    D = spring_jacobian_1m2b(p)
    dl = p.r_m * m + D @ theta
    f = np.array([float(sea_force(p, dl[0])), *quadratic_force(p, dl[1:])])
    T = -D.T @ f
    J = np.array([[-p.L1 * math.sin(theta[0]) - p.L2 * math.sin(theta.sum()), -p.L2 * math.sin(theta.sum())],
                  [p.L1 * math.cos(theta[0]) + p.L2 * math.cos(theta.sum()), p.L2 * math.cos(theta.sum())]])
    return dl, f, T, np.linalg.solve(J.T, T)


def close(a: Vec, b: Vec, scale: float) -> None:
    """a == b to rounding: relative 1e-12 of the terms' size ``scale`` (a difference of two terms may be small)."""
    np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-13 * scale)


@pytest.mark.parametrize("constants", [False, True], ids=["params", "constants"])
def test_the_scalar_model_equals_the_matrix_formulation_at_random_poses(constants: bool) -> None:
    c = ArmConstants.of(P) if constants else P
    for theta, m in poses():
        dl, f, T, F = reference(P, theta, m)
        t1, t2 = theta.tolist()
        a, phi, eps = m.tolist()
        close(elongations_1m2b(P, theta, m), dl, float(np.abs(P.r_m * m).max()))
        close(spring_forces_1m2b(P, theta, m), f, float(np.abs(f).max()))
        T_scalar = np.array(joint_torque_1m2b_scalar(c, t1, t2, a, phi, eps))
        np.testing.assert_array_equal(T_scalar, joint_torque_1m2b(P, theta, m))   # one model, bit for bit
        close(T_scalar, T, P.r12 * float(np.abs(f).max()))
        # F: Cramer's rule against LU; the error grows with the conditioning 1 / sin(theta2) of J
        F_scalar = np.array(end_effector_force_scalar(c, t1, t2, *T_scalar))
        np.testing.assert_array_equal(F_scalar, end_effector_force(P, theta, T_scalar))
        np.testing.assert_allclose(F_scalar, np.linalg.solve(jacobian(P, theta).T, T_scalar), rtol=1e-10,
                                   atol=1e-12 * float(np.abs(F).max()))
        np.testing.assert_array_equal(np.array(jacobian_scalar(c, t1, t2)), jacobian(P, theta).ravel())
        np.testing.assert_allclose(jacobian(P, theta).T @ F_scalar, T_scalar, rtol=1e-9,   # T = Jᵀ F
                                   atol=1e-12 * float(np.abs(T).max()))


def test_the_force_mapping_refuses_the_singularities_and_non_finite_torques() -> None:
    for t2 in (0.0, math.pi, -math.pi, 1e-13):
        with pytest.raises(ValueError, match="singular"):
            end_effector_force(P, (0.3, t2), (1.0, 2.0))
        with pytest.raises(ValueError, match="singular"):
            end_effector_force_scalar(P, 0.3, t2, 1.0, 2.0)
    assert end_effector_force(P, (0.3, math.radians(1.0)), (1.0, 2.0)).shape == (2,)
    with pytest.raises(ValueError, match="torque: must be finite"):
        end_effector_force_scalar(P, 0.3, 1.0, math.inf, 2.0)
    with pytest.raises(ValueError, match="torque: expected 2 values"):
        end_effector_force(P, (0.3, 1.0), (1.0, 2.0, 3.0))


def test_the_checked_inputs_name_the_argument_as_before() -> None:
    assert floats(np.array([1.0, 2.0]), 2, "theta") == [1.0, 2.0]
    assert vector((1, 2), 2, "theta").dtype == np.float64
    x = np.array([1.0, 2.0, 3.0])
    assert vector(x, 3, "m") is x                                       # no copy of a float array
    with pytest.raises(ValueError, match=r"theta: must be finite, got \[1.0, nan\]"):
        vector([1.0, math.nan], 2, "theta")
    with pytest.raises(ValueError, match=r"theta: expected 2 values, got shape \(3,\)"):
        floats([1.0, 2.0, 3.0], 2, "theta")
    with pytest.raises(ValueError, match="theta: expected 2 numbers"):
        floats(["a", "b"], 2, "theta")
    with pytest.raises(ValueError, match="motor angles"):
        joint_torque_1m2b(P, (0.1, 1.0), (0.0, math.inf, 0.0))
    with pytest.raises(ValueError, match="theta"):
        forward_kinematics(P, (math.nan, 1.0))
    assert all_finite([1e308, 1e308]) and not all_finite([1.0, -math.inf]) and not all_finite([math.nan])
    assert all_finite([])
    with pytest.raises(ValueError, match="elongation: must be finite"):    # overflowed, not a bad input
        spring_forces_1m2b(dataclasses.replace(P, r_m=2.0), (0.0, 1.0), (0.0, 1e308, -1e308))


def test_the_estimator_step_equals_the_public_functions_and_drops_as_before() -> None:
    step = ArmEstimatorStep(P)
    for i, (theta, m) in enumerate(poses(11)[:100]):
        ns = (i + 1) * 1_000_000
        assert step.step(ArmReading(ns * 1e-9, ns, theta, motors=False)) is None
        out = step.step(ArmReading((ns + 100_000) * 1e-9, ns + 100_000, m, motors=True))
        assert isinstance(out, ArmEstimate) and out.stamp_ns == ns + 100_000
        assert out.theta is theta and out.m is m
        T = joint_torque_1m2b(P, theta, m)
        np.testing.assert_array_equal(out.T, T)
        np.testing.assert_array_equal(out.F, end_effector_force(P, theta, T))
        with pytest.raises(dataclasses.FrozenInstanceError):
            out.stamp_ns = 0                                            # type: ignore[misc]
    t = 1.0
    for bad_theta, bad_m in (((0.3, 0.0), (0.0, 0.0, 0.0)), ((0.3, math.pi), (0.0, 0.0, 0.0)),
                             ((0.3, 1.0), (0.0, 1e200, 0.0))):          # singular twice, then f = k2 dl² overflowed
        t += 1.0
        assert step.step(ArmReading(t, int(t * 1e9), np.array(bad_m), motors=True)) is None
        drop = step.step(ArmReading(t, int(t * 1e9), np.array(bad_theta), motors=False))
        assert isinstance(drop, Drop) and drop.kind == "malformed" and drop.source == "joints", drop
        assert "no end-effector force" in drop.reason
    nan = step.step(ArmReading(t + 1.0, 0, np.array([0.0, math.nan, 0.0]), motors=True))
    assert isinstance(nan, Drop) and nan.kind == "malformed" and "non-finite" in nan.reason
    bad_t = step.step(ArmReading(math.inf, 0, np.zeros(2), motors=False))
    assert isinstance(bad_t, Drop) and bad_t.kind == "malformed"
    shape = step.step(ArmReading(t + 1.0, 0, np.zeros(3), motors=False))
    assert isinstance(shape, Drop) and "expected 2 positions" in shape.reason


def test_assigning_the_estimators_parameters_gathers_their_constants() -> None:
    step = ArmEstimatorStep(P)
    stiff = dataclasses.replace(P, k3=2.0 * P.k3)
    step.p = stiff
    theta, m = np.array([0.1, 1.2]), np.array([0.05, 0.0, 0.0]) + motor_angles_1m2b(P, (0.1, 1.2), 20.0)
    step.step(ArmReading(1.0, 1, m, motors=True))
    out = step.step(ArmReading(1.0, 1, theta, motors=False))
    assert isinstance(out, ArmEstimate)
    np.testing.assert_array_equal(out.T, joint_torque_1m2b(stiff, theta, m))


def numpy_rate_limited(current: Vec, target: Vec, max_step: float) -> Vec:
    """The rate limit as numpy formulates it (the reference)."""
    delta = target - current
    largest = float(np.max(np.abs(delta))) if delta.size else 0.0
    if largest <= max_step:
        return target.copy()
    with np.errstate(invalid="ignore"):                                 # inf * 0 is NaN, as in Python
        return current + delta * (max_step / largest)


def test_the_rate_limit_equals_its_numpy_formulation() -> None:
    rng = np.random.default_rng(3)
    for _ in range(500):
        n = int(rng.integers(0, 5))
        a, b = rng.normal(0.0, 1.0, n), rng.normal(0.0, 1.0, n)
        step = float(rng.choice([0.0, 1e-3, 0.5, 10.0]))
        np.testing.assert_array_equal(rate_limited(a, b, step), numpy_rate_limited(a, b, step))
    a = np.zeros(3)
    for b in (np.array([math.nan, 1.0, 1.0]), np.array([1.0, math.nan, 0.0]), np.array([math.inf, 0.0, 1.0])):
        np.testing.assert_array_equal(rate_limited(a, b, 0.1), numpy_rate_limited(a, b, 0.1))


def test_the_setpoint_step_follows_the_rate_limit_and_keeps_its_checks() -> None:
    step = ArmSetpointStep(P, 20.0, max_speed=2.0, max_interval=0.01)
    measured = np.array([0.0, 0.1, -0.1])
    assert step.step(MotorSample(0.0, 0, measured)) is None
    step.hold_pose((0.2, 1.3))
    goal = step.target_motors()
    assert goal is not None
    current, last_t = measured, 0.0
    for i in range(1, 400):
        t = i * 1e-3
        out = step.step(MotorSample(t, i, measured))
        assert isinstance(out, Setpoints) and out.stamp_ns == i
        current = numpy_rate_limited(current, goal, 2.0 * min(t - last_t, 0.01))
        last_t = t
        np.testing.assert_array_equal(out.position, current)
        assert out.position is step.setpoint
        with pytest.raises(dataclasses.FrozenInstanceError):
            out.stamp_ns = 0                                            # type: ignore[misc]
    step.target = dataclasses.replace(step.target, theta=np.array([0.3, 1.0])) if step.target else None
    np.testing.assert_array_equal(step.target_motors(), motor_angles_1m2b(P, (0.3, 1.0), 20.0))   # cache refreshed
    for bad in (np.array([0.0, math.nan, 0.0]), np.zeros(2)):
        drop = step.step(MotorSample(1.0, 1, bad))
        assert isinstance(drop, Drop) and drop.kind == "malformed"
    drop = step.step(MotorSample(math.nan, 1, measured))
    assert isinstance(drop, Drop) and drop.kind == "malformed"
    stale = step.step(MotorSample(0.1, 1, measured))
    assert isinstance(stale, Drop) and stale.kind == "stale"
