"""Springs, joint torque, joint stiffness and motor loads of the 1m2b and 4m arms ([1m2b] eq. 1-27)."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import replace
from typing import Literal

import numpy as np
import numpy.typing as npt
import pytest

from rdja_description.arm.inverse import motor_angles_1m2b, motor_angles_4m
from rdja_description.arm.springs import (
    quadratic_elongation,
    quadratic_force,
    quadratic_least_force,
    quadratic_stiffness,
    sea_force,
)
from rdja_description.arm.torque import (
    elongations_1m2b,
    elongations_4m,
    joint_stiffness_1m2b,
    joint_stiffness_4m,
    joint_torque_1m2b,
    joint_torque_4m,
    motor_loads_1m2b,
    motor_loads_4m,
    spring_forces_1m2b,
    spring_forces_4m,
)
from rdja_description.params import ArmParams, load_arm

Vec = npt.NDArray[np.float64]

Arrangement = Literal["pair", "resultant"]
Level = Literal["min", "max"]


@pytest.fixture(scope="module")
def p() -> ArmParams:
    return load_arm()


def _energy_quadratic(p: ArmParams, dl: Vec) -> float:
    """Spring energy ∫f d(dl) of the quadratic springs, J."""
    return float(np.sum(p.k2 * dl**3 / 3 + p.k1 * dl**2 / 2 + p.k0 * dl))


def _energy_1m2b(p: ArmParams, theta: Vec, m: Vec) -> float:
    dl = elongations_1m2b(p, theta, m)
    return 0.5 * p.k3_net * dl[0] ** 2 + _energy_quadratic(p, dl[1:])


def _energy_4m(p: ArmParams, theta: Vec, m: Vec) -> float:
    return _energy_quadratic(p, elongations_4m(p, theta, m))


def _grad(f: Callable[[Vec], float], x: Vec, h: float) -> Vec:
    g = np.zeros_like(x)
    for i in range(len(x)):
        d = np.zeros_like(x)
        d[i] = h
        g[i] = (f(x + d) - f(x - d)) / (2 * h)
    return g


def _jac(f: Callable[[Vec], Vec], x: Vec, h: float) -> Vec:
    cols = []
    for i in range(len(x)):
        d = np.zeros_like(x)
        d[i] = h
        cols.append((f(x + d) - f(x - d)) / (2 * h))
    return np.stack(cols, axis=1)


# ------------------------------------------------------------------------------------------- springs


def test_quadratic_spring_of_table_1(p: ArmParams) -> None:
    # f = 1e5 dl^2 - 200 dl + 2: least force 1.9 N at dl = 1 mm; 5 N at dl = (200 + sqrt(1.24e6)) / 2e5.
    assert quadratic_least_force(p) == pytest.approx(1.9)
    dl5 = (200 + math.sqrt(1.24e6)) / 2e5
    assert float(quadratic_elongation(p, 5.0)) == pytest.approx(dl5, rel=1e-12)
    assert float(quadratic_force(p, dl5)) == pytest.approx(5.0, rel=1e-12)
    assert float(quadratic_stiffness(p, dl5)) == pytest.approx(2e5 * dl5 - 200, rel=1e-12)
    forces = np.array([1.9, 5.0, 37.0, 100.0])
    np.testing.assert_allclose(quadratic_force(p, quadratic_elongation(p, forces)), forces, rtol=1e-12)
    assert np.all(quadratic_stiffness(p, quadratic_elongation(p, forces)) >= 0.0)  # the rising branch


def test_quadratic_rate_is_the_derivative_of_the_force(p: ArmParams) -> None:
    dl = np.array([0.002, 0.01, 0.03])
    h = 1e-7
    num = (quadratic_force(p, dl + h) - quadratic_force(p, dl - h)) / (2 * h)
    np.testing.assert_allclose(quadratic_stiffness(p, dl), num, rtol=1e-7)


def test_spring_inputs_below_the_least_force_or_non_finite_raise(p: ArmParams) -> None:
    with pytest.raises(ValueError, match="least force"):
        quadratic_elongation(p, 1.0)
    with pytest.raises(ValueError, match="finite"):
        quadratic_elongation(p, math.nan)
    with pytest.raises(ValueError, match="finite"):
        quadratic_force(p, [0.01, math.inf])


def test_sea_force_follows_the_arrangement(p: ArmParams) -> None:
    assert p.sea_arrangement == "pair"
    assert float(sea_force(p, 0.01)) == pytest.approx(2 * 500.0 * 0.01)
    assert float(sea_force(replace(p, sea_arrangement="resultant"), -0.01)) == pytest.approx(-500.0 * 0.01)


# ------------------------------------------------------------------------- torque and stiffness


@pytest.mark.parametrize("arrangement", ["pair", "resultant"])
@pytest.mark.parametrize("theta", [(0.0, math.radians(30)), (0.4, math.radians(150)), (-0.6, 1.2)])
def test_joint_stiffness_is_minus_the_torque_gradient(p: ArmParams, arrangement: Arrangement,
                                                      theta: tuple[float, float]) -> None:
    q = replace(p, sea_arrangement=arrangement)
    th = np.array(theta)
    # Motors off the equilibrium: the SEA loaded, the pair unbalanced, every spring on its rising branch.
    m3 = motor_angles_1m2b(q, th, 30.0) + np.array([0.05, 0.02, -0.01])
    m4 = motor_angles_4m(q, th, 30.0) + np.array([0.02, -0.01, 0.03, 0.01])
    h = 1e-6
    num3 = -_jac(lambda t: joint_torque_1m2b(q, t, m3), th, h)
    num4 = -_jac(lambda t: joint_torque_4m(q, t, m4), th, h)
    K3 = joint_stiffness_1m2b(q, th, m3)
    K4 = joint_stiffness_4m(q, th, m4)
    np.testing.assert_allclose(K3, num3, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(K4, num4, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(K3, K3.T)
    assert K4[0, 1] == 0.0 and K4[1, 0] == 0.0  # eq. 10: no coupling without bi-articular springs


@pytest.mark.parametrize("arrangement", ["pair", "resultant"])
def test_torque_and_motor_loads_derive_from_the_spring_energy(p: ArmParams, arrangement: Arrangement) -> None:
    """T = −∂U/∂theta (the torque on the joints) and load = +∂U/∂m (what each motor must hold)."""
    q = replace(p, sea_arrangement=arrangement)
    th = np.array([0.3, 1.1])
    m3 = motor_angles_1m2b(q, th, 20.0) + np.array([0.1, 0.03, -0.02])
    m4 = motor_angles_4m(q, th, 20.0) + np.array([0.03, -0.02, 0.01, 0.04])
    h = 1e-6
    np.testing.assert_allclose(joint_torque_1m2b(q, th, m3), -_grad(lambda t: _energy_1m2b(q, t, m3), th, h),
                               rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(motor_loads_1m2b(q, th, m3), _grad(lambda m: _energy_1m2b(q, th, m), m3, h),
                               rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(joint_torque_4m(q, th, m4), -_grad(lambda t: _energy_4m(q, t, m4), th, h),
                               rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(motor_loads_4m(q, th, m4), _grad(lambda m: _energy_4m(q, th, m), m4, h),
                               rtol=1e-6, atol=1e-9)


def test_elongations_and_torque_follow_the_papers_equations(p: ArmParams) -> None:
    th = np.array([0.2, 0.9])
    a1, ph, ep = 0.3, 0.25, 0.1
    r, rm = 0.1, 0.1
    np.testing.assert_allclose(elongations_1m2b(p, th, [a1, ph, ep]),
                               [a1 * rm - r * th[0], ph * rm - r * th[0] - r * th[1], ep * rm + r * th[0] + r * th[1]])
    f = spring_forces_1m2b(p, th, [a1, ph, ep])
    T = joint_torque_1m2b(p, th, [a1, ph, ep])
    np.testing.assert_allclose(T, [r * f[0] + r * (f[1] - f[2]), r * (f[1] - f[2])], rtol=1e-12)  # eq. 19
    # Eq. 21 is exact: f_phi - f_eps factorises since dl_phi + dl_eps does not depend on theta.
    k2, k1 = p.k2, p.k1
    T2 = r * (k2 * rm * (ph + ep) + k1) * (rm * (ph - ep) - 2 * (r * th[1] + r * th[0]))
    assert T[1] == pytest.approx(T2, rel=1e-12)
    # Eq. 20 reads k3 as the resultant spring: it matches that arrangement, not the pair's (2 k3).
    k3 = p.k3
    T1_eq20 = ((-2 * k2 * (ph + ep) * r * r * rm - 2 * k1 * r * r) * th[1]
               + (-2 * k2 * (ph + ep) * r * r * rm - 2 * k1 * r * r - k3 * r * r) * th[0]
               + k2 * (ph**2 - ep**2) * r * rm**2 + (k1 * (ph - ep) * r + k3 * a1 * r) * rm)
    assert joint_torque_1m2b(replace(p, sea_arrangement="resultant"), th, [a1, ph, ep])[0] == pytest.approx(
        T1_eq20, rel=1e-12)
    assert T[0] != pytest.approx(T1_eq20, rel=1e-3)
    # Eq. 9 with the second row's r1 read as r2 (equal radii here, so the 4m arm checks the form).
    m4 = np.array([0.3, 0.2, 0.25, 0.15])
    T4 = joint_torque_4m(p, th, m4)
    for i, (phi, eps) in enumerate(((m4[0], m4[1]), (m4[2], m4[3]))):
        assert T4[i] == pytest.approx(r * (k2 * rm * (phi + eps) + k1) * (rm * (phi - eps) - 2 * r * th[i]),
                                      rel=1e-12)
    np.testing.assert_allclose(spring_forces_4m(p, th, m4), quadratic_force(p, elongations_4m(p, th, m4)))


def test_corrected_stiffness_entries_and_the_slip_of_eq_23_to_25(p: ArmParams) -> None:
    """Kj entries are 2 r^2 (k2 (dl_phi + dl_eps) + k1); with the printed factor r_m they go negative."""
    th = np.array([0.0, math.radians(90)])
    m = motor_angles_1m2b(p, th, p.f_cc_min)
    dl = elongations_1m2b(p, th, m)
    s = dl[1] + dl[2]
    r = 0.1
    pair = 2 * r * r * (p.k2 * s + p.k1)
    Kj = joint_stiffness_1m2b(p, th, m)
    np.testing.assert_allclose(Kj, [[pair + p.k3_net * r * r, pair], [pair, pair]], rtol=1e-12)
    assert np.all(np.linalg.eigvalsh(Kj) > 0.0)
    printed = 2 * r * r * (p.k2 * p.r_m * s + p.k1)  # eq. 25 as printed
    assert printed < 0.0 < pair
    m4 = motor_angles_4m(p, th, p.f_cc_min)
    np.testing.assert_allclose(joint_stiffness_4m(p, th, m4), np.diag([pair, pair]), rtol=1e-12)  # eq. 10


def test_motor_loads_stay_inside_the_motor_limit_over_the_co_contraction_range(p: ArmParams) -> None:
    th = np.array([0.1, 1.0])
    for f_cc in (p.f_cc_min, 50.0, p.f_cc_max):
        loads = motor_loads_1m2b(p, th, motor_angles_1m2b(p, th, f_cc))
        np.testing.assert_allclose(loads, [0.0, p.r_m * f_cc, p.r_m * f_cc], atol=1e-12)
        assert np.all(np.abs(loads) <= p.tau_motor_max + 1e-12)
        np.testing.assert_allclose(motor_loads_4m(p, th, motor_angles_4m(p, th, f_cc)), p.r_m * f_cc)


@pytest.mark.parametrize("fn", [elongations_1m2b, spring_forces_1m2b, joint_torque_1m2b, joint_stiffness_1m2b,
                                motor_loads_1m2b])
def test_1m2b_functions_refuse_bad_input(p: ArmParams, fn: Callable[..., Vec]) -> None:
    with pytest.raises(ValueError, match="theta"):
        fn(p, [math.nan, 0.0], [0.0, 0.07, 0.07])
    with pytest.raises(ValueError, match="motor angles"):
        fn(p, [0.0, 1.0], [0.0, 0.07])
    with pytest.raises(ValueError, match="motor angles"):
        fn(p, [0.0, 1.0], [0.0, math.inf, 0.07])


@pytest.mark.parametrize("fn", [elongations_4m, spring_forces_4m, joint_torque_4m, joint_stiffness_4m,
                                motor_loads_4m])
def test_4m_functions_refuse_bad_input(p: ArmParams, fn: Callable[..., Vec]) -> None:
    with pytest.raises(ValueError, match="theta"):
        fn(p, [0.0, math.nan], [0.07] * 4)
    with pytest.raises(ValueError, match="motor angles"):
        fn(p, [0.0, 1.0], [0.07] * 3)
