"""Sanity bounds of the estimates (rdja_control.rdja.plausibility) from nagai2011's motors, gearing and springs,
and the momentum observer's residual on consistent and inconsistent samples."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rdja_control.rdja.estimator_step import ActuatorSample, RdjaEstimatorStep
from rdja_control.rdja.observer import MomentumObserver, ObserverSample
from rdja_control.rdja.plausibility import EstimateBounds, holding_torque
from rdja_control.step import Drop
from rdja_description.params import load_rdja
from rdja_description.rdja.model import RdjaModel

MODEL = RdjaModel.from_params(load_rdja("nagai2011"))


def test_holding_torque_is_motor_1_through_its_gearing() -> None:
    # tau_A1,max = N1 tau_m,max = 60 x 0.692 = 41.52 N m, J1 = 1 - alpha = 1/3: 124.56 N m at the output.
    # Motor 2 and the springs: (24 x 0.692 + K_r stroke) / J2 = (16.608 + 444 x 0.3309) / (2/3) = 245 N m.
    np.testing.assert_allclose([MODEL.J1, MODEL.J2], [1.0 / 3.0, 2.0 / 3.0])
    assert holding_torque(MODEL) == pytest.approx(41.52 * 3.0)
    spring_side = (24 * 0.692 + MODEL.K_r * MODEL.stroke) / MODEL.J2
    assert spring_side == pytest.approx(245.2, abs=0.1) and spring_side > holding_torque(MODEL)


def test_bounds_flag_the_runaway_figure_and_pass_the_papers_loads() -> None:
    b = EstimateBounds.from_model(MODEL)                 # margins 2 and 1
    assert b.tau_E_max == pytest.approx(2.0 * 124.56) and b.mismatch_max == pytest.approx(16.608)
    assert b.reason(50.0) is None and b.reason(-50.0, 1.0) is None   # eq. 43's largest amplitude, 50 N m
    why = b.reason(-22760.0)                              # reported in a runaway
    assert why is not None and "-22760 N m" in why and "249.1 N m" in why
    assert b.reason(math.nan) is not None
    why = b.reason(0.0, 20.0)
    assert why is not None and "mismatch 20 N m" in why and "16.61 N m" in why
    with pytest.raises(ValueError):
        EstimateBounds.from_model(MODEL, tau_E_margin=0.0)


def test_observer_mismatch_is_small_for_a_consistent_state_and_large_for_an_inconsistent_one() -> None:
    obs = MomentumObserver(MODEL, 2000.0)
    J = MODEL.J
    b = EstimateBounds.from_model(MODEL)

    def settle(tau_Am: np.ndarray, q_A2e: float) -> tuple[float, float]:
        s = obs.start(ObserverSample(t=0.0, q_A2e=q_A2e, q_A_dot=np.zeros(2), tau_Am=tau_Am))
        for k in range(1, 50):
            s = obs.step(s, ObserverSample(t=k * 1e-3, q_A2e=q_A2e, q_A_dot=np.zeros(2), tau_Am=tau_Am))
        return s.tau_E, s.mismatch

    # At rest under 100 N m: the motors and the spring balance J^T tau_E exactly (eq. 40-41 statics).
    q_A2e = 0.1
    tau_Am = -(np.array([0.0, -MODEL.K_r * q_A2e]) + J * 100.0)
    tau_E, mismatch = settle(tau_Am, q_A2e)
    assert tau_E == pytest.approx(100.0, rel=1e-6) and mismatch < 1e-6 and b.reason(tau_E, mismatch) is None
    # Reported torques orthogonal to J^T, with nothing moving: no output torque explains them.
    tau_Am = 20.0 * np.array([J[1], -J[0]]) / float(np.linalg.norm(J))
    tau_E, mismatch = settle(tau_Am, 0.0)
    assert abs(tau_E) < 1e-6 and mismatch == pytest.approx(20.0, rel=1e-3)
    assert b.reason(tau_E, mismatch) is not None



def test_a_sampling_jitter_at_speed_is_no_impossible_state() -> None:
    """Actuator 1 coasting at 26 rad/s (no torque, spring relaxed: a state of eq. 40-41 at constant speed, as
    after a 1.5 rad reference step), an interval of 0.37 ms after one of 0.97 ms, and the position of that
    sample taken 40 us after its stamp; the velocity is the position difference over the stamps' interval
    (what the master computes): 2.8 rad/s off for one interval, and the observer's residual orthogonal to
    J^T reaches 18 N m for that sample (beyond 16.6 N m) before the next interval's opposite error cancels
    it. The sustained mismatch stays below 4 N m: no sample is dropped."""
    stamps = [k * 1e-3 for k in range(39)] + [0.03897] + [0.03934 + k * 1e-3 for k in range(40)]
    step = RdjaEstimatorStep(MODEL)
    bound = EstimateBounds.from_model(MODEL).mismatch_max
    peak, sustained, q_prev = 0.0, 0.0, 0.0
    for k, t in enumerate(stamps):
        q = 26.0 * (t + (40e-6 if k == 40 else 0.0))
        dq = 26.0 if k == 0 else (q - q_prev) / (t - stamps[k - 1])
        q_prev = q
        e = step.step(ActuatorSample(t=t, stamp_ns=round(t * 1e9), q_A=(q, 0.0), q_A_dot=(dq, 0.0), tau_Am=(0.0, 0.0)))
        assert not isinstance(e, Drop), e
        peak = max(peak, step.mismatch)
        sustained = max(sustained, abs(step.sustained.value))
    assert peak > bound                                        # what the per-sample bound dropped
    assert sustained < 0.25 * bound


def test_a_persistent_mismatch_is_still_an_impossible_state() -> None:
    """At rest, the drives report 20 N m orthogonal to J^T (no output torque explains it: a torque not applied
    as reported): the sustained mismatch passes 16.6 N m within 12 ms and every sample after is dropped."""
    J = MODEL.J
    tau = 20.0 * np.array([J[1], -J[0]]) / float(np.linalg.norm(J))
    step = RdjaEstimatorStep(MODEL)
    first = None
    for k in range(60):
        t = k * 1e-3
        e = step.step(ActuatorSample(t=t, stamp_ns=round(t * 1e9), q_A=(0.0, 0.0), q_A_dot=(0.0, 0.0),
                                     tau_Am=(float(tau[0]), float(tau[1]))))
        if isinstance(e, Drop):
            assert e.kind == "implausible" and "observer mismatch" in e.reason and "16.61 N m" in e.reason
            first = t if first is None else first
        else:
            assert first is None, f"the sample at {t} s was published after the first impossible one ({first} s)"
    assert first is not None and first <= 0.012
