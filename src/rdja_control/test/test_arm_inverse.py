"""The arm controller's inverse problem: motor set-points for an equilibrium and a co-contraction level."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rdja_control.arm.analysis import equilibrium_stiffness
from rdja_description.arm.inverse import equilibrium_setpoints, motor_angles_1m2b, motor_angles_4m
from rdja_description.arm.kinematics import UnreachableError, forward_kinematics
from rdja_description.arm.torque import (
    joint_stiffness_1m2b,
    joint_torque_1m2b,
    joint_torque_4m,
    spring_forces_1m2b,
    spring_forces_4m,
)
from rdja_description.params import ArmParams, load_arm


@pytest.fixture(scope="module")
def p() -> ArmParams:
    return load_arm()


TARGETS = [(1.6, 0.4), (0.3, 1.2), (-0.9, 0.6), (0.7, -0.7)]
F_CC = [5.0, 12.5, 40.0, 100.0]


@pytest.mark.parametrize("xy", TARGETS)
@pytest.mark.parametrize("f_cc", F_CC)
def test_setpoints_give_the_equilibrium_at_the_target_with_the_requested_co_contraction(
        p: ArmParams, xy: tuple[float, float], f_cc: float) -> None:
    theta, m = equilibrium_setpoints(p, xy, f_cc)
    assert m.shape == (3,)
    np.testing.assert_allclose(forward_kinematics(p, theta), xy, atol=1e-12)
    np.testing.assert_allclose(joint_torque_1m2b(p, theta, m), 0.0, atol=1e-12)
    np.testing.assert_allclose(spring_forces_1m2b(p, theta, m), [0.0, f_cc, f_cc], rtol=1e-12, atol=1e-12)
    # The equilibrium is stable: any small joint displacement meets a restoring torque.
    assert np.all(np.linalg.eigvalsh(joint_stiffness_1m2b(p, theta, m)) > 0.0)
    m4 = motor_angles_4m(p, theta, f_cc)
    np.testing.assert_allclose(joint_torque_4m(p, theta, m4), 0.0, atol=1e-12)
    np.testing.assert_allclose(spring_forces_4m(p, theta, m4), f_cc, rtol=1e-12)


def test_negative_elbow_setpoints(p: ArmParams) -> None:
    theta, m = equilibrium_setpoints(p, (1.2, 0.5), 20.0, elbow="negative")
    assert theta[1] < 0.0
    np.testing.assert_allclose(joint_torque_1m2b(p, theta, m), 0.0, atol=1e-12)


def test_stiffness_level_rises_with_co_contraction_while_the_equilibrium_stays(p: ArmParams) -> None:
    """[1m2b] section V: equilibrium position and end-effector stiffness are set independently."""
    theta = np.array([0.3, math.radians(100)])
    previous = None
    for f_cc in np.linspace(p.f_cc_min, p.f_cc_max, 6):
        m = motor_angles_1m2b(p, theta, f_cc)
        np.testing.assert_allclose(joint_torque_1m2b(p, theta, m), 0.0, atol=1e-12)  # same theta, every f_cc
        for structure in ("1m2b", "4m"):
            K = equilibrium_stiffness(p, theta, structure, f_cc)
            assert np.all(np.linalg.eigvalsh(K) > 0.0)
        K = equilibrium_stiffness(p, theta, "1m2b", f_cc)
        if previous is not None:
            # Stiffer in every direction (K grows by a positive semi-definite step) and in level.
            assert np.all(np.linalg.eigvalsh(K - previous) > -1e-9)
            assert np.trace(K) > np.trace(previous) * 1.05
            assert np.linalg.det(K) > np.linalg.det(previous)
        previous = K


def test_the_pair_motors_move_apart_with_co_contraction_and_together_with_theta(p: ArmParams) -> None:
    theta = np.array([0.2, 1.4])
    low, high = motor_angles_1m2b(p, theta, 5.0), motor_angles_1m2b(p, theta, 100.0)
    assert high[0] == pytest.approx(low[0])           # the SEA stays relaxed at the same theta1
    assert high[1] - low[1] == pytest.approx(high[2] - low[2])  # both springs of the pair stretch alike
    assert high[1] > low[1]


@pytest.mark.parametrize("f_cc", [4.99, 100.01, -5.0, math.nan, math.inf])
def test_co_contraction_outside_its_range_is_refused(p: ArmParams, f_cc: float) -> None:
    for call in (lambda: motor_angles_1m2b(p, [0.0, 1.0], f_cc), lambda: motor_angles_4m(p, [0.0, 1.0], f_cc),
                 lambda: equilibrium_setpoints(p, (1.0, 1.0), f_cc)):
        with pytest.raises(ValueError, match=r"f_cc") as info:
            call()
        if math.isfinite(f_cc):
            assert "[5, 100] N" in str(info.value)


def test_co_contraction_beyond_the_motor_limit_is_refused(p: ArmParams) -> None:
    from dataclasses import replace

    strong = replace(p, f_cc_max=150.0)  # 150 N on a 0.1 m pulley needs 15 N m from a 10 N m motor
    with pytest.raises(ValueError, match="motor limit"):
        motor_angles_1m2b(strong, [0.0, 1.0], 120.0)


def test_bad_poses_are_refused(p: ArmParams) -> None:
    with pytest.raises(ValueError, match="theta"):
        motor_angles_1m2b(p, [math.nan, 1.0], 10.0)
    with pytest.raises(ValueError, match="theta"):
        motor_angles_4m(p, [0.0, 1.0, 2.0], 10.0)
    with pytest.raises(UnreachableError):
        equilibrium_setpoints(p, (2.5, 0.0), 10.0)
    with pytest.raises(ValueError, match="xy"):
        equilibrium_setpoints(p, (math.nan, 0.0), 10.0)


def test_the_controllers_singularity_margin_refuses_theta2_below_1_deg() -> None:
    """The README's theta2 in [1, 179] deg: (1.99999, 0) m is theta2 = 0.36 deg (refused), (1.9999, 0) m
    1.15 deg (accepted) for L1 = L2 = 1 m; the refusal names the angle and the margin."""
    from rdja_control.arm.setpoint_step import SINGULARITY_MARGIN, ArmSetpointStep

    p = load_arm("salvucci2013")
    assert (p.L1, p.L2) == (1.0, 1.0)
    with pytest.raises(UnreachableError, match=r"0\.3624 deg.*margin 1 deg"):
        equilibrium_setpoints(p, (1.99999, 0.0), 5.0, margin=SINGULARITY_MARGIN)
    theta, _ = equilibrium_setpoints(p, (1.9999, 0.0), 5.0, margin=SINGULARITY_MARGIN)
    assert math.degrees(theta[1]) == pytest.approx(2 * math.degrees(math.acos(1.9999 / 2)), rel=1e-9)
    assert 1.0 < math.degrees(theta[1]) < 1.2
    with pytest.raises(UnreachableError, match="of 180 deg"):     # folded back: the other singularity
        equilibrium_setpoints(p, (0.01, 0.0), 5.0, margin=SINGULARITY_MARGIN)
    step = ArmSetpointStep(p, 5.0)                                 # the controller's step keeps its target
    kept = step.set_equilibrium((1.9999, 0.0))
    with pytest.raises(UnreachableError, match="margin 1 deg"):
        step.set_equilibrium((1.99999, 0.0))
    assert step.target is kept
