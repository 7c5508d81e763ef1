"""Kinematics and statics of the two-link arm ([1m2b] eq. 29): forward, inverse, Jacobian, errors."""

from __future__ import annotations

import math
from typing import Literal

import numpy as np
import pytest

from rdja_description.arm.kinematics import (
    UnreachableError,
    end_effector_force,
    forward_kinematics,
    inverse_kinematics,
    jacobian,
)
from rdja_description.arm.urdf import ArmModel
from rdja_description.params import ArmParams, load_arm, urdf_path

Elbow = Literal["positive", "negative"]


@pytest.fixture(scope="module")
def p() -> ArmParams:
    return load_arm()


TARGETS = [(1.5, 0.3), (0.2, 1.1), (-0.8, 0.9), (0.05, -0.4), (1.99, 0.0), (-1.0, -1.2)]


@pytest.mark.parametrize("xy", TARGETS)
@pytest.mark.parametrize("elbow", ["positive", "negative"])
def test_inverse_then_forward_returns_the_target(p: ArmParams, xy: tuple[float, float], elbow: Elbow) -> None:
    theta = inverse_kinematics(p, xy, elbow=elbow)
    np.testing.assert_allclose(forward_kinematics(p, theta), xy, atol=1e-12)
    assert (0.0 < theta[1] < math.pi) if elbow == "positive" else (-math.pi < theta[1] < 0.0)
    assert -math.pi <= theta[0] <= math.pi


def test_forward_kinematics_of_known_poses(p: ArmParams) -> None:
    np.testing.assert_allclose(forward_kinematics(p, [0.0, 0.0]), [2.0, 0.0], atol=1e-15)
    np.testing.assert_allclose(forward_kinematics(p, [0.0, math.pi / 2]), [1.0, 1.0], atol=1e-15)
    np.testing.assert_allclose(forward_kinematics(p, [math.pi / 2, -math.pi / 2]), [1.0, 1.0], atol=1e-15)


@pytest.mark.parametrize("theta", [(0.0, math.radians(30)), (0.3, 2.6), (-1.2, -0.7), (2.5, 1.0)])
def test_jacobian_is_the_derivative_of_forward_kinematics(p: ArmParams, theta: tuple[float, float]) -> None:
    h = 1e-6
    num = np.zeros((2, 2))
    for j in range(2):
        d = np.zeros(2)
        d[j] = h
        num[:, j] = (forward_kinematics(p, np.add(theta, d)) - forward_kinematics(p, np.subtract(theta, d))) / (2 * h)
    np.testing.assert_allclose(jacobian(p, theta), num, atol=1e-9)


def test_closed_form_jacobian_and_kinematics_equal_pinocchio_on_the_urdf(p: ArmParams) -> None:
    model = ArmModel(urdf_path("arm_2link.urdf"))
    for theta in [(0.0, 0.0), (0.0, math.radians(30)), (0.0, math.radians(150)), (0.7, -1.1), (-2.4, 2.9)]:
        np.testing.assert_allclose(jacobian(p, theta), model.jacobian(np.array(theta)), atol=1e-12)
        np.testing.assert_allclose(forward_kinematics(p, theta), model.end_effector(np.array(theta)), atol=1e-12)


def test_end_effector_force_balances_the_joint_torque_by_virtual_work(p: ArmParams) -> None:
    theta = np.array([0.2, 1.3])
    T = np.array([3.0, -1.5])
    F = end_effector_force(p, theta, T)
    np.testing.assert_allclose(jacobian(p, theta).T @ F, T, atol=1e-12)
    with pytest.raises(ValueError, match="singular"):
        end_effector_force(p, [0.4, 0.0], T)


@pytest.mark.parametrize("xy", [(2.5, 0.0), (0.0, 0.0), (1.5, 1.5), (2.0, 0.0)])
def test_targets_outside_the_annulus_are_unreachable(p: ArmParams, xy: tuple[float, float]) -> None:
    with pytest.raises(UnreachableError, match="annulus"):
        inverse_kinematics(p, xy)


def test_targets_near_a_singularity_are_refused_with_a_configurable_margin(p: ArmParams) -> None:
    # r = 2 cos(theta2 / 2): theta2 = 0.5 mrad lies inside the default 1 mrad margin.
    near_stretched = (2.0 * math.cos(0.25e-3), 0.0)
    with pytest.raises(UnreachableError, match="singularity margin"):
        inverse_kinematics(p, near_stretched)
    theta = inverse_kinematics(p, near_stretched, margin=1e-4)
    assert theta[1] == pytest.approx(0.5e-3, rel=1e-6)
    near_folded = (2.0 * math.cos(0.5 * (math.pi - 0.01)), 0.0)  # theta2 = 180 deg - 0.57 deg
    with pytest.raises(UnreachableError, match="180"):
        inverse_kinematics(p, near_folded, margin=0.02)
    assert isinstance(UnreachableError("x"), ValueError)


@pytest.mark.parametrize("bad", [(math.nan, 0.0), (0.0, math.inf), (1.0,), (1.0, 2.0, 3.0), "ab"])
def test_bad_angles_and_targets_raise_clear_errors(p: ArmParams, bad: object) -> None:
    with pytest.raises(ValueError, match="theta"):
        forward_kinematics(p, bad)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="theta"):
        jacobian(p, bad)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="xy"):
        inverse_kinematics(p, bad)  # type: ignore[arg-type]


def test_bad_elbow_and_margin_are_refused(p: ArmParams) -> None:
    with pytest.raises(ValueError, match="elbow"):
        inverse_kinematics(p, (1.0, 1.0), elbow="up")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="margin"):
        inverse_kinematics(p, (1.0, 1.0), margin=-0.1)
