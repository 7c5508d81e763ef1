"""The impedance law of eq. 28 / eq. 42 against the plant of eq. 40-41, its gains and the motor limits."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rdja_control.rdja.impedance import (
    ImpedanceGains,
    ImpedanceLaw,
    actuator_torque,
    design_K2,
    motor_torque,
    saturate_motor_torque,
)
from rdja_description.params import load_rdja
from rdja_description.rdja.dynamics import actuator_acceleration
from rdja_description.rdja.model import RdjaModel

PARAMS = load_rdja()
MODEL = RdjaModel.from_params(PARAMS)
BARE = RdjaModel.from_params(PARAMS.with_design(springs=None))


def _joint(model: RdjaModel, q_A: np.ndarray, q_A_dot: np.ndarray, q_A2e: float) -> tuple[float, ...]:
    """(q1, q, q1_dot, q_dot, tau_A2k) of an actuator state (eq. 17-20, 39)."""
    J1, J2 = model.J1, model.J2
    return (J1 * q_A[0], J1 * q_A[0] + J2 * q_A[1], J1 * q_A_dot[0], J1 * q_A_dot[0] + J2 * q_A_dot[1],
            -model.K_r * q_A2e)


def _target_acceleration(g: ImpedanceGains, q1: float, q: float, q1_dot: float, q_dot: float, tau_E: float,
                         q_d: float, q_d_dot: float) -> np.ndarray:
    """[q1'', q''] of the target dynamics M~d x'' + D~d x' + K~d x_e = [tau_E, tau_E] (eq. 23-27)."""
    return np.array([(tau_E - g.D1d * (q1_dot - q_d_dot) - g.K1d * (q1 - q_d)) / g.M1d,
                     (tau_E - g.D_d * (q_dot - q_d_dot) - g.Kd * (q - q_d)) / g.M_d])


@pytest.mark.parametrize("model", [MODEL, BARE], ids=["springs", "no-springs"])
@pytest.mark.parametrize("custom_inertia", [False, True])
def test_the_plant_under_the_law_follows_the_target_impedances(model: RdjaModel, custom_inertia: bool) -> None:
    """eq. 42 into eq. 40-41 gives J~ q_A'' = M~d⁻¹ (...): the closed loop is the desired impedance (eq. 23)."""
    kw = {"M_d": 2.0 * model.M, "M1d": 0.5 * model.M1} if custom_inertia else {}
    g = ImpedanceGains.from_targets(model, 120.0, 0.7, 0.5, **kw)
    law = ImpedanceLaw(model, g, springs=True)
    rng = np.random.default_rng(7)
    for _ in range(20):
        q_A, q_A_dot = rng.normal(size=2) * 0.2, rng.normal(size=2) * 3.0
        q_A2e = float(q_A[1] - 0.01)  # the spring zero need not be at q_A2 = 0
        tau_E, q_d, q_d_dot = (float(x) for x in rng.normal(size=3))
        q1, q, q1_dot, q_dot, tau_A2k = _joint(model, q_A, q_A_dot, q_A2e)
        tau_Am = law.torque(q1, q, q1_dot, q_dot, tau_A2k, tau_E, q_d, q_d_dot)
        acc = model.J_tilde @ actuator_acceleration(model, q_A2e, tau_Am, tau_E)
        want = _target_acceleration(g, q1, q, q1_dot, q_dot, tau_E, q_d, q_d_dot)
        np.testing.assert_allclose(acc, want, rtol=1e-9, atol=1e-9 * np.abs(want).max())


def test_eq28_differs_from_eq42_by_the_spring_torque_only() -> None:
    g = ImpedanceGains.from_targets(MODEL, 50.0, 0.7, 0.7)
    with_springs, without = ImpedanceLaw(MODEL, g, springs=True), ImpedanceLaw(MODEL, g, springs=False)
    args = (0.01, 0.03, -0.2, 0.4, -7.5, 3.0, 0.02, 0.1)
    np.testing.assert_allclose(without.torque(*args) - with_springs.torque(*args), [0.0, -7.5], atol=1e-12)


def test_at_static_equilibrium_the_spring_carries_actuator_2_and_motor_2_is_idle() -> None:
    """q = q_d + tau/Kd, q1 = q_d + tau/K1d: tau_Am = [-J1 tau, 0] since K2 = K_r/J2² (eq. 48-50)."""
    for Kd in (50.0, 200.0, 500.0):
        g = ImpedanceGains.from_targets(MODEL, Kd, 0.7, 0.7)
        law = ImpedanceLaw(MODEL, g)
        tau, q_d = 20.0, 0.3
        q1, q = q_d + tau / g.K1d, q_d + tau / Kd
        q_A2 = (q - q1) / MODEL.J2
        tau_Am = law.torque(q1, q, 0.0, 0.0, -MODEL.K_r * q_A2, tau, q_d)
        np.testing.assert_allclose(tau_Am, [-MODEL.J1 * tau, 0.0], atol=1e-9)
        assert q - q1 == pytest.approx(tau / MODEL.K2, rel=1e-9)  # the spring's share of the deflection


def test_gains_from_targets_follow_eq_29_30_and_50() -> None:
    g = ImpedanceGains.from_targets(MODEL, 50.0, 0.7, 0.6)
    assert g.M_d == MODEL.M and g.M1d == MODEL.M1_tilde
    assert 1.0 / g.K1d == pytest.approx(1.0 / 50.0 - 1.0 / MODEL.K2, rel=1e-12)
    assert g.K1d == pytest.approx(52.6, rel=2e-3)  # the paper's K1d_min
    assert g.D_d == pytest.approx(2 * 0.7 * math.sqrt(50.0 * MODEL.M), rel=1e-12)
    assert g.D1d == pytest.approx(2 * 0.6 * math.sqrt(g.K1d * MODEL.M1_tilde), rel=1e-12)
    assert g.wn == pytest.approx(math.sqrt(50.0 / MODEL.M))


def test_without_springs_K1d_defaults_to_the_design_K2_and_may_be_chosen() -> None:
    assert design_K2(BARE) == 2.0 * PARAMS.Kd_max
    assert design_K2(MODEL) == MODEL.K2
    g = ImpedanceGains.from_targets(BARE, 50.0, 0.7, 0.7)
    assert 1.0 / g.K1d == pytest.approx(1.0 / 50.0 - 1.0 / 1000.0, rel=1e-12)
    assert ImpedanceGains.from_targets(BARE, 50.0, 0.7, 0.7, K1d=80.0).K1d == 80.0
    with pytest.raises(ValueError, match="fixed by Kd and the springs"):
        ImpedanceGains.from_targets(MODEL, 50.0, 0.7, 0.7, K1d=80.0)


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"Kd": float("nan")}, "Kd must be finite"),
    ({"Kd": 0.0}, "Kd must be > 0"),
    ({"Kd": -5.0}, "Kd must be > 0"),
    ({"Kd": 998.8}, "must stay below K2"),
    ({"Kd": float("inf")}, "Kd must be finite"),
    ({"zeta": 0.0}, "zeta must be > 0"),
    ({"zeta1": -0.7}, "zeta1 must be > 0"),
    ({"zeta1": float("nan")}, "zeta1 must be finite"),
    ({"M_d": -1e-3}, "M_d must be > 0"),
    ({"M1d": 0.0}, "M1d must be > 0"),
])
def test_bad_targets_are_refused_with_a_reason(kwargs: dict[str, float], match: str) -> None:
    args = {"Kd": 50.0, "zeta": 0.7, "zeta1": 0.7} | kwargs
    with pytest.raises(ValueError, match=match):
        ImpedanceGains.from_targets(MODEL, **args)


def test_gains_built_by_hand_are_validated() -> None:
    with pytest.raises(ValueError, match="D_d must be > 0"):
        ImpedanceGains(Kd=50.0, zeta=0.7, zeta1=0.7, K1d=52.6, M_d=0.012, M1d=0.05, D_d=0.0, D1d=1.0)
    g = ImpedanceGains(Kd=1200.0, zeta=0.7, zeta1=0.7, K1d=52.6, M_d=0.012, M1d=0.05, D_d=1.0, D1d=1.0)
    with pytest.raises(ValueError, match="below the springs' K2"):
        ImpedanceLaw(MODEL, g)


ARG_NAMES = ("q1", "q", "q1_dot", "q_dot", "tau_A2k", "tau_E", "q_d", "q_d_dot")


@pytest.mark.parametrize("springs", [True, False])
@pytest.mark.parametrize("index", range(len(ARG_NAMES)))
@pytest.mark.parametrize("bad", [float("nan"), float("inf")])
def test_non_finite_states_are_refused_naming_the_input(springs: bool, index: int, bad: float) -> None:
    law = ImpedanceLaw(MODEL, ImpedanceGains.from_targets(MODEL, 50.0, 0.7, 0.7), springs=springs)
    args = [0.01, 0.02, 0.0, 0.1, -1.0, 2.0, 0.0, 0.0]
    args[index] = bad
    with pytest.raises(ValueError, match=f"{ARG_NAMES[index]}={bad}"):
        law.torque(*args)


def test_set_gains_recomputes_the_law() -> None:
    g1 = ImpedanceGains.from_targets(MODEL, 50.0, 0.7, 0.7)
    g2 = ImpedanceGains.from_targets(MODEL, 400.0, 0.5, 0.9)
    law = ImpedanceLaw(MODEL, g1)
    args = (0.01, 0.03, -0.2, 0.4, -7.5, 3.0, 0.02, 0.1)
    before = law.torque(*args)
    law.set_gains(g2)
    assert law.gains is g2
    np.testing.assert_array_equal(law.torque(*args), ImpedanceLaw(MODEL, g2).torque(*args))
    assert not np.allclose(before, law.torque(*args))
    M_tilde_d_inv = np.diag([1.0 / g2.M1d, 1.0 / g2.M_d])
    np.testing.assert_allclose(law.gain_matrix, MODEL.M_A @ np.linalg.inv(MODEL.J_tilde) @ M_tilde_d_inv)


def test_motor_torque_is_the_actuator_torque_over_the_reduction() -> None:
    tau_m = motor_torque(MODEL, [6.0, -2.4])
    np.testing.assert_allclose(tau_m, [0.1, -0.1])
    np.testing.assert_allclose(actuator_torque(MODEL, tau_m), [6.0, -2.4])


def test_saturation_clips_to_the_torque_and_power_limits() -> None:
    out, clipped = saturate_motor_torque(MODEL, [0.5, -0.3])
    np.testing.assert_array_equal(out, [0.5, -0.3])
    assert clipped is False
    out, clipped = saturate_motor_torque(MODEL, [2.0, -1.0])
    np.testing.assert_allclose(out, [0.692, -0.692])
    assert clipped is True
    # at 1000 rad/s the 50 W limit allows 0.05 N m of motoring torque (eq. 47); at rest only the torque limit
    out, clipped = saturate_motor_torque(MODEL, [0.5, -0.5], speed_m=[1000.0, 0.0])
    np.testing.assert_allclose(out, [0.05, -0.5])
    assert clipped is True
    out, _ = saturate_motor_torque(MODEL, [-0.5, 0.5], speed_m=[-1000.0, -2000.0])
    np.testing.assert_allclose(out, [-0.05, 0.5])  # motoring backwards is capped, braking is not
    rng = np.random.default_rng(3)
    for _ in range(200):
        tau, speed = rng.normal(size=2), rng.normal(size=2) * 500.0
        out, _ = saturate_motor_torque(MODEL, tau, speed)
        assert np.all(np.abs(out) <= MODEL.tau_m_max)
        assert np.all(out * speed <= MODEL.power_max + 1e-9)
        assert np.all(np.sign(out) * np.sign(tau) >= 0.0)  # clipping never reverses a torque


@pytest.mark.parametrize(("tau_m", "speed_m", "match"), [
    ([float("nan"), 0.0], None, "tau_m must be finite"),
    ([0.1, 0.2, 0.3], None, "shape"),
    ([0.1, 0.2], [float("inf"), 0.0], "speed_m"),
])
def test_saturation_refuses_bad_input(tau_m: list[float], speed_m: list[float] | None, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        saturate_motor_torque(MODEL, tau_m, speed_m)
