"""Delay compensation: the state predictor against an independent integration of eq. 40-41, and the sampled
closed loop with one cycle of transport delay, whose step overshoot must match zeta only with the predictor."""

from __future__ import annotations

import numpy as np
import pytest

from rdja_control.rdja.closed_loop import ideal_overshoot, simulate, step_response
from rdja_control.rdja.impedance import ImpedanceGains, ImpedanceLaw
from rdja_control.rdja.prediction import StatePredictor
from rdja_description.params import load_rdja
from rdja_description.rdja.dynamics import actuator_acceleration
from rdja_description.rdja.model import RdjaModel

PARAMS = load_rdja()
MODEL = RdjaModel.from_params(PARAMS)
PERIOD = 1e-3


def _rk4(model: RdjaModel, q_A: np.ndarray, v: np.ndarray, q_A2e: float, u: np.ndarray, tau_E: float,
         horizon: float, steps: int = 1500) -> tuple[np.ndarray, np.ndarray, float]:
    """Classical RK4 of eq. 40-41 through ``actuator_acceleration`` (not the ZOH matrices)."""
    offset = q_A[1] - q_A2e
    x = np.concatenate([q_A, v])
    h = horizon / steps

    def f(x: np.ndarray) -> np.ndarray:
        return np.concatenate([x[2:], actuator_acceleration(model, x[1] - offset, u, tau_E)])

    for _ in range(steps):
        k1 = f(x)
        k2 = f(x + 0.5 * h * k1)
        k3 = f(x + 0.5 * h * k2)
        k4 = f(x + h * k3)
        x = x + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
    return x[:2], x[2:], float(x[1] - offset)


@pytest.mark.parametrize("lead_cycles", [1.5, 4.0])
def test_prediction_is_the_motion_under_the_held_command(lead_cycles: float) -> None:
    pred = StatePredictor(MODEL, PERIOD, lead_cycles)
    q_A, v, q_A2e = np.array([0.2, -0.05]), np.array([1.5, -3.0]), -0.04
    u, tau_E = np.array([4.0, -1.2]), 2.5
    got = pred.predict(q_A, v, q_A2e, u, tau_E)
    want = _rk4(MODEL, q_A, v, q_A2e, u, tau_E, lead_cycles * PERIOD)
    np.testing.assert_allclose(got[0], want[0], rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(got[1], want[1], rtol=1e-9, atol=1e-10)
    assert got[2] == pytest.approx(want[2], rel=1e-10, abs=1e-12)
    assert got[0][1] - got[2] == pytest.approx(q_A[1] - q_A2e)  # the spring zero stays


def test_joint_coordinates_give_the_same_prediction() -> None:
    pred = StatePredictor(MODEL, PERIOD)
    J1, J2, K_r = MODEL.J1, MODEL.J2, MODEL.K_r
    q_A, v, q_A2e = np.array([0.2, -0.05]), np.array([1.5, -3.0]), -0.04
    u, tau_E = np.array([4.0, -1.2]), 2.5
    qa, va, q2e = pred.predict(q_A, v, q_A2e, u, tau_E)
    got = pred.predict_joint(J1 * q_A[0], J1 * q_A[0] + J2 * q_A[1], J1 * v[0], J1 * v[0] + J2 * v[1],
                             -K_r * q_A2e, u, tau_E)
    want = (J1 * qa[0], J1 * qa[0] + J2 * qa[1], J1 * va[0], J1 * va[0] + J2 * va[1], -K_r * q2e)
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-14)


def test_zero_lead_is_no_prediction() -> None:
    pred = StatePredictor(MODEL, PERIOD, 0.0)
    q_A, v = np.array([0.2, -0.05]), np.array([1.5, -3.0])
    got = pred.predict(q_A, v, -0.04, np.array([4.0, -1.2]), 2.5)
    np.testing.assert_array_equal(got[0], q_A)
    np.testing.assert_array_equal(got[1], v)


@pytest.mark.parametrize(("call", "match"), [
    (lambda p: p.predict([0.0, np.nan], [0.0, 0.0], 0.0, [0.0, 0.0], 0.0), "must be finite"),
    (lambda p: p.predict([0.0, 0.0], [0.0, 0.0], 0.0, [0.0, 0.0], np.inf), "must be finite"),
    (lambda p: p.predict([0.0], [0.0, 0.0], 0.0, [0.0, 0.0], 0.0), r"q_A must have shape \(2,\)"),
    (lambda p: p.predict_joint(0.0, 0.0, 0.0, 0.0, np.nan, [0.0, 0.0], 0.0), "tau_A2k=nan"),
    (lambda p: p.predict_joint(0.0, 0.0, 0.0, 0.0, 0.0, [0.0, 0.0, 1.0], 0.0), "tau_Am_inflight"),
])
def test_bad_prediction_input_is_refused(call, match: str) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(ValueError, match=match):
        call(StatePredictor(MODEL, PERIOD))


@pytest.mark.parametrize(("period", "lead"), [(0.0, 1.5), (-1e-3, 1.5), (np.nan, 1.5), (1e-3, -1.0)])
def test_bad_predictor_settings_are_refused(period: float, lead: float) -> None:
    with pytest.raises(ValueError):
        StatePredictor(MODEL, period, lead)


@pytest.mark.parametrize("Kd", [50.0, 200.0, 500.0])
def test_with_prediction_the_sampled_delayed_loop_overshoots_as_designed(Kd: float) -> None:
    gains = ImpedanceGains.from_targets(MODEL, Kd, 0.7, 0.7)
    step = step_response(MODEL, gains, tau_E=2.0, period=PERIOD, predict=True)
    ideal = ideal_overshoot(0.7)
    assert ideal == pytest.approx(0.046, abs=5e-4)
    assert abs(step.overshoot - ideal) < 0.01, f"overshoot {100 * step.overshoot:.2f} % at Kd = {Kd}"
    assert step.static_deflection == pytest.approx(2.0 / Kd, rel=1e-4)
    # the plant was stepped in sub-steps of at most 0.1 ms
    assert np.max(np.diff(step.response.t)) <= 1e-4 + 1e-12


def test_without_prediction_the_delay_spoils_the_damping_at_low_stiffness() -> None:
    gains = ImpedanceGains.from_targets(MODEL, 50.0, 0.7, 0.7)
    step = step_response(MODEL, gains, tau_E=2.0, period=PERIOD, predict=False)
    assert step.overshoot - ideal_overshoot(0.7) > 0.03  # 8.5 % against the designed 4.6 %
    assert step.static_deflection == pytest.approx(2.0 / 50.0, rel=1e-3)  # statics are not delayed


def test_without_delay_or_prediction_the_sampled_loop_is_close_to_ideal() -> None:
    """Sampling alone (no transport delay) costs little at 1 kHz: the delay is what prediction removes."""
    gains = ImpedanceGains.from_targets(MODEL, 200.0, 0.7, 0.7)
    step = step_response(MODEL, gains, predict=False, delay_cycles=0)
    assert abs(step.overshoot - ideal_overshoot(0.7)) < 0.01


def test_a_transient_beyond_the_motor_limits_is_clipped_and_the_loop_recovers() -> None:
    """A 60 N m step asks motor 2 for more than 0.692 N m at first; clipped, the joint still settles."""
    gains = ImpedanceGains.from_targets(MODEL, 200.0, 0.7, 0.7)
    step = step_response(MODEL, gains, tau_E=60.0, saturate=True)
    tau_m = step.response.tau_Am / MODEL.N
    assert step.response.clipped
    assert np.all(np.abs(tau_m) <= MODEL.tau_m_max + 1e-12)
    assert np.abs(tau_m[:, 1]).max() == pytest.approx(MODEL.tau_m_max[1])
    assert step.static_deflection == pytest.approx(60.0 / 200.0, rel=1e-4)


def test_a_load_beyond_what_motor_1_can_hold_is_met_with_its_limit_torque() -> None:
    """200 N m needs 200 J1 / N1 = 1.11 N m of motor 1 statically, above its 0.692 N m (eq. 46)."""
    gains = ImpedanceGains.from_targets(MODEL, 200.0, 0.7, 0.7)
    law = ImpedanceLaw(MODEL, gains)
    resp = simulate(MODEL, law, 200.0, 0.3, predictor=StatePredictor(MODEL, PERIOD), saturate=True)
    tau_m = resp.tau_Am / MODEL.N
    assert resp.clipped
    assert np.all(np.abs(tau_m) <= MODEL.tau_m_max + 1e-12)
    assert tau_m[-1, 0] == pytest.approx(-MODEL.tau_m_max[0])  # braking with all it has
    assert resp.q[-1] > 200.0 / 200.0


def test_bad_loop_settings_are_refused() -> None:
    gains = ImpedanceGains.from_targets(MODEL, 200.0, 0.7, 0.7)
    law = ImpedanceLaw(MODEL, gains)
    with pytest.raises(ValueError, match="duration"):
        simulate(MODEL, law, 1.0, 0.0)
    with pytest.raises(ValueError, match="delay_cycles"):
        simulate(MODEL, law, 1.0, 0.01, delay_cycles=-1)
    with pytest.raises(ValueError, match="transport delay"):
        simulate(MODEL, law, 1.0, 0.01, delay_cycles=0, predictor=StatePredictor(MODEL, PERIOD))
    with pytest.raises(ValueError, match="tau_E"):
        step_response(MODEL, gains, tau_E=float("nan"))
