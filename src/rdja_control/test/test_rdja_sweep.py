"""The eq. 43 sweep: its frequencies, the requirements of eq. 44-47 for the paper's design, and the quantities
checked against the closed-loop state-space model and against sampled sinusoids."""

from __future__ import annotations

import numpy as np
import pytest

from rdja_control.rdja.closed_loop import continuous_closed_loop
from rdja_control.rdja.impedance import ImpedanceGains, ImpedanceLaw
from rdja_control.rdja.sweep import PEAK_KEYS, run_sweep, sweep_excitation
from rdja_description.params import load_rdja
from rdja_description.rdja.model import RdjaModel

PARAMS = load_rdja()
MODEL = RdjaModel.from_params(PARAMS)
BARE = RdjaModel.from_params(PARAMS.with_design(springs=None))


def _sweep(model: RdjaModel, Kd: float = 50.0):  # type: ignore[no-untyped-def]
    return run_sweep(model, ImpedanceGains.from_targets(model, Kd, 0.7, 0.7))


def test_eq43_frequencies_and_amplitudes() -> None:
    w, a = sweep_excitation(PARAMS.sweep)
    assert w.size == 53
    assert w[0] == pytest.approx(2 ** (-13 / 4)) and w[0] == pytest.approx(0.105, abs=1e-3)
    assert w[-1] == pytest.approx(2 ** (39 / 4)) and w[-1] == pytest.approx(861, abs=1)
    assert w[13] == 1.0  # i = 14
    np.testing.assert_array_equal(a[:14], 50.0)
    np.testing.assert_allclose(a[14:], 50.0 / w[14:])  # 50 W of "power" above 1 rad/s (epsilon = -1)


def test_the_papers_design_is_feasible_with_springs_at_Kd_min() -> None:
    """The lead's check of Fig. 7: motor 2 needs 0.593 N m of its 0.692; motor 1 0.278 N m at 171 rad/s."""
    s = _sweep(MODEL)
    assert s.feasible and s.violations == ()
    assert s.peaks.tau_m2 == pytest.approx(0.593, rel=2e-3)
    assert s.peaks.tau_m1 == pytest.approx(0.278, rel=2e-3)
    assert s.peaks.speed_m1 == pytest.approx(171.0, rel=2e-3)
    assert s.peaks.q_a2 == pytest.approx(0.081, rel=5e-3)
    assert s.peaks.q_a2 < MODEL.stroke == pytest.approx(0.331, rel=1e-3)
    assert s.peaks.tau_m2 < MODEL.tau_m_max[1]


def test_without_springs_motor_2_exceeds_its_torque_limit() -> None:
    """Fig. 8: without springs motor 2 must hold J2 tau_E / N2 = 1.389 N m statically."""
    s = _sweep(BARE)
    assert not s.feasible
    assert s.peaks.tau_m2 == pytest.approx(MODEL.J2 * 50.0 / MODEL.N[1], rel=1e-3)
    assert s.peaks.tau_m2 == pytest.approx(1.389, rel=1e-3)
    assert len(s.violations) == 1 and s.violations[0].startswith("tau_m2")
    assert s.peaks.tau_m1 == pytest.approx(0.278, rel=2e-3)  # motor 1 is unchanged


def test_with_springs_motor_2_static_torque_vanishes() -> None:
    """The springs carry actuator 2's static load: motor 2's torque falls as w -> 0, motor 1 holds J1 tau_E."""
    gains = ImpedanceGains.from_targets(MODEL, 50.0, 0.7, 0.7)
    s = run_sweep(MODEL, gains, w=[1e-4, 1e-3], tau_E=50.0)
    assert s.tau_m[1, 0] < 1e-4
    assert s.tau_m[1, 1] / s.tau_m[1, 0] == pytest.approx(10.0, rel=1e-3)  # proportional to w
    assert s.tau_m[0, 0] == pytest.approx(MODEL.J1 * 50.0 / MODEL.N[0], rel=1e-6)
    bare = run_sweep(BARE, ImpedanceGains.from_targets(BARE, 50.0, 0.7, 0.7), w=[1e-4], tau_E=50.0)
    assert bare.tau_m[1, 0] == pytest.approx(MODEL.J2 * 50.0 / MODEL.N[1], rel=1e-6)


@pytest.mark.parametrize("springs", [True, False])
def test_the_actuator_torques_are_those_the_law_commands(springs: bool) -> None:
    """tau_Am of the sweep (from M_A q_A'' - Jᵀ tau_E - tau_Ak) equals the law's command in closed loop."""
    model = MODEL if springs else BARE
    gains = ImpedanceGains.from_targets(model, 50.0, 0.7, 0.7)
    s = run_sweep(model, gains)
    A_cl, B_cl, K_x, k_E = continuous_closed_loop(model, ImpedanceLaw(model, gains))
    for i, (wi, ai) in enumerate(zip(s.w, s.tau_E, strict=True)):
        X = np.linalg.solve(1j * wi * np.eye(4) - A_cl, B_cl) * ai
        np.testing.assert_allclose(s.tau_Am[:, i], K_x @ X + k_E * ai, rtol=1e-7, atol=1e-12)
        np.testing.assert_allclose(s.q_A[:, i], X[:2], rtol=1e-7, atol=1e-15)


def test_peak_power_is_the_peak_of_the_instantaneous_product() -> None:
    s = _sweep(MODEL)
    t = np.linspace(0.0, 1.0, 20001)
    for i in (0, 13, 25, 40, 52):
        phase = np.exp(1j * 2 * np.pi * t)  # one period of w_i t
        for k in range(2):
            p = (s.tau_Am[k, i] * phase).imag * (s.q_A_dot[k, i] * phase).imag
            assert s.power[k, i] == pytest.approx(np.abs(p).max(), rel=1e-6)


def test_speeds_and_torques_are_on_the_motor_side() -> None:
    s = _sweep(MODEL)
    np.testing.assert_allclose(s.speed_m, np.abs(s.q_A_dot) * MODEL.N[:, None])
    np.testing.assert_allclose(s.tau_m, np.abs(s.tau_A - s.tau_Ak) / MODEL.N[:, None])
    np.testing.assert_allclose(s.tau_Ak[1], -MODEL.K_r * s.q_A[1])
    np.testing.assert_allclose(s.q_A_ddot, -(s.w**2) * s.q_A)
    assert set(s.peaks.as_dict()) == set(PEAK_KEYS)


def test_bad_sweep_input_is_refused() -> None:
    gains = ImpedanceGains.from_targets(MODEL, 50.0, 0.7, 0.7)
    with pytest.raises(ValueError, match="frequencies"):
        run_sweep(MODEL, gains, w=[0.0, 1.0])
    with pytest.raises(ValueError, match="amplitudes"):
        run_sweep(MODEL, gains, w=[1.0], tau_E=float("nan"))
