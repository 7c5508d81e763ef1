"""Maximum end-effector force of both structures ([1m2b] Fig. 2-3, Appendix A), checked against an LP."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from scipy.optimize import linprog

from rdja_control.arm.force import actuator_torque_limits, fsmin, max_force_along, max_force_polygon, torque_map
from rdja_description.arm.inputs import Structure
from rdja_description.arm.kinematics import jacobian
from rdja_description.params import ArmParams, load_arm


@pytest.fixture(scope="module")
def p() -> ArmParams:
    return load_arm()


def test_joint_actuator_torque_limits_of_table_1(p: ArmParams) -> None:
    """Each pair at 5 N co-contraction: 0.1 m x (10 N m / 0.1 m - 5 N) = 9.5 N m; the SEA 10 N m."""
    np.testing.assert_allclose(actuator_torque_limits(p, "1m2b"), [10.0, 9.5], rtol=1e-12)
    np.testing.assert_allclose(actuator_torque_limits(p, "4m"), [9.5, 9.5], rtol=1e-12)
    np.testing.assert_allclose(actuator_torque_limits(p, "4m", 50.0), [5.0, 5.0], rtol=1e-12)
    np.testing.assert_allclose(actuator_torque_limits(p, "1m2b", 100.0), [10.0, 0.0], atol=1e-12)


def test_torque_limits_are_derived_from_the_parameters(p: ArmParams) -> None:
    q = replace(p, r_m=0.05, r1=0.08, r2=0.12, tau_motor_max=4.0)  # motor cable force 80 N
    np.testing.assert_allclose(actuator_torque_limits(q, "1m2b", 10.0), [0.08 * 80.0, 0.12 * 70.0], rtol=1e-12)
    np.testing.assert_allclose(actuator_torque_limits(q, "4m", 10.0), [0.08 * 70.0, 0.12 * 70.0], rtol=1e-12)


@pytest.mark.parametrize("theta1", [0.0, 0.7, -2.0])
def test_fsmin_of_1m2b_is_9_5_newton_at_every_non_singular_pose(p: ArmParams, theta1: float) -> None:
    """Appendix A: |FSmin| = min(tau_alpha_max, tau_beta_max) / L for L1 = L2 = L, whatever theta2."""
    for deg in range(1, 180):
        magnitude, vector = fsmin(p, [theta1, math.radians(deg)], "1m2b")
        assert magnitude == pytest.approx(9.5, rel=1e-9), deg
        assert float(np.linalg.norm(vector)) == pytest.approx(magnitude, rel=1e-12)


def test_fsmin_of_4m_follows_its_closed_form_and_is_never_larger(p: ArmParams) -> None:
    """4m: the rows of Jᵀ have lengths 2 L cos(theta2 / 2) and L, so |FSmin| = 9.5 min(1, 1 / (2 cos(theta2 / 2)))."""
    for deg in range(1, 180):
        t2 = math.radians(deg)
        f4, _ = fsmin(p, [0.0, t2], "4m")
        assert f4 == pytest.approx(9.5 * min(1.0, 1.0 / (2.0 * math.cos(t2 / 2))), rel=1e-9), deg
        assert f4 <= fsmin(p, [0.0, t2], "1m2b")[0] * (1 + 1e-12)
    assert fsmin(p, [0.0, math.radians(30)], "4m")[0] < 5.0  # the stretched 4m arm is weak sideways


def _lp_max_force(p: ArmParams, theta: np.ndarray, direction: float, structure: Structure) -> float:
    """max t s.t. Jᵀ (t d) = S tau, |tau_i| <= tau_i_max — an independent linear program."""
    d = np.array([math.cos(direction), math.sin(direction)])
    S = torque_map(p, structure)
    lim = actuator_torque_limits(p, structure)
    A_eq = np.hstack([(jacobian(p, theta).T @ d)[:, None], -S])
    res = linprog(c=[-1.0, 0.0, 0.0], A_eq=A_eq, b_eq=np.zeros(2),
                  bounds=[(0, None), (-lim[0], lim[0]), (-lim[1], lim[1])], method="highs")
    assert res.status == 0
    return float(res.x[0])


@pytest.mark.parametrize("pose_deg", [(0.0, 30.0), (0.0, 150.0), (40.0, 95.0)])
@pytest.mark.parametrize("structure", ["1m2b", "4m"])
def test_max_force_along_matches_a_linear_program(p: ArmParams, pose_deg: tuple[float, float],
                                                  structure: Structure) -> None:
    theta = np.radians(pose_deg)
    directions = np.linspace(0.0, 2 * math.pi, 13)[:-1] + 0.1
    exact = max_force_along(p, theta, directions, structure)
    lp = [_lp_max_force(p, theta, float(a), structure) for a in directions]
    np.testing.assert_allclose(exact, lp, rtol=1e-7)


@pytest.mark.parametrize("structure", ["1m2b", "4m"])
def test_polygon_fsmin_and_directional_force_agree(p: ArmParams, structure: Structure) -> None:
    theta = np.radians([10.0, 150.0])
    v = max_force_polygon(p, theta, structure)
    assert v.shape == (4, 2)
    angles = np.arctan2(v[:, 1], v[:, 0])
    assert np.all(np.diff(angles) > 0)  # counter-clockwise
    # The vertices saturate both joint actuators: Jᵀ v = S (±tau_max, ±tau_max).
    tau = np.linalg.solve(torque_map(p, structure), jacobian(p, theta).T @ v.T)
    lim = actuator_torque_limits(p, structure)
    np.testing.assert_allclose(np.abs(tau), np.stack([lim] * 4, axis=1), rtol=1e-12)
    np.testing.assert_allclose(max_force_along(p, theta, angles, structure),
                               np.linalg.norm(v, axis=1), rtol=1e-12)
    # |FSmin| is the least of |F|(theta_f) over a fine sweep of directions, reached along FSmin.
    sweep = np.linspace(0.0, 2 * math.pi, 20001)
    brute = max_force_along(p, theta, sweep, structure)
    magnitude, vec = fsmin(p, theta, structure)
    assert brute.min() == pytest.approx(magnitude, rel=1e-6)
    along = max_force_along(p, theta, [math.atan2(vec[1], vec[0])], structure)
    assert float(along[0]) == pytest.approx(magnitude, rel=1e-12)


def test_appendix_a_force_magnitude_at_the_polygon_corners(p: ArmParams) -> None:
    """Eq. 33: |F| = sqrt(tau_a^2 - 2 cos(theta2) tau_a tau_b + tau_b^2) / (L |sin theta2|)."""
    t2 = math.radians(70)
    v = max_force_polygon(p, [0.0, t2], "1m2b")
    expected = sorted(math.sqrt(ta**2 - 2 * math.cos(t2) * ta * tb + tb**2) / abs(math.sin(t2))
                      for ta in (10.0, -10.0) for tb in (9.5, -9.5))
    np.testing.assert_allclose(sorted(np.linalg.norm(v, axis=1)), expected, rtol=1e-12)


def test_force_analysis_refuses_bad_input(p: ArmParams) -> None:
    with pytest.raises(ValueError, match="singular"):
        fsmin(p, [0.0, 0.0], "1m2b")
    with pytest.raises(ValueError, match="singular"):
        max_force_polygon(p, [0.3, math.pi], "4m")
    with pytest.raises(ValueError, match="structure"):
        fsmin(p, [0.0, 1.0], "2m")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=r"\[5, 100\]"):
        actuator_torque_limits(p, "4m", 150.0)
    with pytest.raises(ValueError, match="theta"):
        max_force_along(p, [math.nan, 1.0], [0.0], "1m2b")
    with pytest.raises(ValueError, match="directions"):
        max_force_along(p, [0.0, 1.0], [math.inf], "1m2b")


def test_at_full_co_contraction_the_pair_has_no_torque_left(p: ArmParams) -> None:
    """At f_cc = tau_motor_max / r_m (100 N) the pair's motors are at their limit: only the SEA pushes."""
    theta = [0.0, 1.0]
    magnitude, _ = fsmin(p, theta, "1m2b", 100.0)
    assert magnitude == 0.0
    v = max_force_polygon(p, theta, "1m2b", 100.0)
    tip = v[np.argmax(np.linalg.norm(v, axis=1))]
    # The SEA alone: T = (tau_alpha, 0), so F = J⁻ᵀ (10, 0) N m.
    np.testing.assert_allclose(np.abs(tip), np.abs(np.linalg.solve(jacobian(p, theta).T, [10.0, 0.0])), rtol=1e-12)
    along = max_force_along(p, theta, [math.atan2(tip[1], tip[0]), 0.3], "1m2b", 100.0)
    assert along[0] == pytest.approx(float(np.linalg.norm(tip)), rel=1e-9)
    assert along[1] == 0.0
