"""The 1 kHz scalar forms of the steps against the (2,)-array formulation they replace.

The observer, the velocity filter, eq. 42 and the command limits run on plain floats per sample; the
references here are the array forms of the same equations (as the steps computed them before), fed the
same exact-plant stream. They agree to rounding (reassociation only), and the estimate and command objects
built without the frozen dataclasses' ``__init__`` are the same objects.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import numpy.typing as npt
import pytest

from rdja_control.rdja.command_limits import CommandLimits, limit_command
from rdja_control.rdja.controller_step import Command, ImpedanceStep
from rdja_control.rdja.estimator_step import ActuatorSample, JointEstimate, RdjaEstimatorStep
from rdja_control.rdja.impedance import ImpedanceGains, ImpedanceLaw
from rdja_control.rdja.observer import MomentumObserver, ObserverSample, VelocityFilter
from rdja_control.rdja.prediction import StatePredictor
from rdja_control.rdja.ramp import GainTargets
from rdja_control.step import Drop
from rdja_description.fast import frozen_instance
from rdja_description.params import load_rdja
from rdja_description.rdja.dynamics import discretize, state_space
from rdja_description.rdja.limits import limit_torque
from rdja_description.rdja.model import RdjaModel

MODEL = RdjaModel.from_params(load_rdja("nagai2011"))
H = 1e-3
ZERO = 0.003
Vec = npt.NDArray[np.float64]


def stream(n: int = 400) -> list[ActuatorSample]:
    """Exact ZOH plant under a PD servo and a sinusoid, steps of tau_E; the velocity a position difference."""
    Phi, Gamma = discretize(*state_space(MODEL), H / 5)
    x, u, q_prev = np.zeros(4), np.zeros(2), np.array((0.0, ZERO))
    out = []
    for k in range(1, n + 1):
        t = k * H
        for _ in range(5):
            x = Phi @ x + Gamma @ np.array((u[0], u[1], 1.5 if k > n // 2 else -0.8))
        q = np.array((x[0], x[1] + ZERO))
        out.append(ActuatorSample(t=1000.0 + t, stamp_ns=1_000_000_000_000 + k * 1_000_000, q_A=q,
                                  q_A_dot=(q - q_prev) / H, tau_Am=u.copy()))
        q_prev = q
        u = np.array((-20.0 * x[0] - 0.5 * x[2] + 0.6 * math.sin(20 * t),
                      -5.0 * x[1] - 1.0 * x[3] - 0.4 * math.cos(13 * t)))
    return out


def pair(x: Vec) -> tuple[float, float]:
    return float(x[0]), float(x[1])


def close(a: float, b: float, scale: float) -> bool:
    return abs(a - b) <= 1e-12 * max(scale, abs(a), abs(b))


def reference_estimates(samples: list[ActuatorSample], bandwidth: float = 2000.0,
                        cutoff: float = 250.0) -> list[tuple[float, float, float, float]]:
    """(tau_E, mismatch, v1, v2) per sample from the array formulation of the observer and the filter."""
    M_A, J, K_r = MODEL.M_A, MODEL.J, MODEL.K_r
    M_inv = np.linalg.inv(M_A)
    out = []
    p = tau_Ak = r = v = np.zeros(2)
    last_t = last_q = tau_E = 0.0
    for k, s in enumerate(samples):
        q_A2e = float(s.q_A[1]) - ZERO
        h = 0.0 if k == 0 else s.t - last_t
        q_mid = q_A2e if k == 0 else 0.5 * (q_A2e + last_q)
        a = M_inv @ (np.array((float(s.tau_Am[0]), float(s.tau_Am[1]) - K_r * q_mid)) + J * tau_E)
        delay = 0.5 * h
        v_now = s.q_A_dot + delay * a
        p_new, tau_Ak_new = M_A @ v_now, np.array((0.0, -K_r * q_A2e))
        if k == 0:
            r, v = J * tau_E, s.q_A_dot + delay * a
        else:
            d = (p_new - p) / h - s.tau_Am - 0.5 * (tau_Ak + tau_Ak_new)
            pole = math.exp(-bandwidth * h)
            r = pole * r + (1.0 - pole) * d
            predicted, measured = v + h * a, s.q_A_dot + delay * a
            v = predicted + (1.0 - math.exp(-2.0 * math.pi * cutoff * h)) * (measured - predicted)
        p, tau_Ak = p_new, tau_Ak_new
        tau_E = float(J @ r) / float(J @ J)
        mismatch = math.hypot(float(r[0]) - float(J[0]) * tau_E, float(r[1]) - float(J[1]) * tau_E)
        last_t, last_q = s.t, q_A2e
        out.append((tau_E, mismatch, float(v[0]), float(v[1])))
    return out


def test_the_estimator_step_is_the_array_formulation_to_rounding() -> None:
    samples = stream()
    step = RdjaEstimatorStep(MODEL, spring_zero=ZERO)
    for s, (tau_E, mismatch, v1, v2) in zip(samples, reference_estimates(samples), strict=True):
        e = step.step(s)
        assert isinstance(e, JointEstimate)
        assert close(e.tau_E, tau_E, 1.0) and close(step.mismatch, mismatch, 1.0)
        assert close(e.q1_dot, MODEL.J1 * v1, 1.0) and close(e.q_A2_dot, v2, 1.0)
        assert e.q1 == MODEL.J1 * float(s.q_A[0]) and e.q_A2e == float(s.q_A[1]) - ZERO


def test_the_scalar_and_the_frozen_forms_of_the_observer_and_filter_agree() -> None:
    samples = stream(100)
    obs, vf = MomentumObserver(MODEL, 500.0, held_effort=False), VelocityFilter(MODEL, 80.0)
    s0 = samples[0]
    z = np.zeros(2)
    (v1, v2), (u1, u2) = pair(np.asarray(s0.q_A_dot)), pair(np.asarray(s0.tau_Am))
    state = obs.start(ObserverSample(s0.t, 0.001, np.asarray(s0.q_A_dot), np.asarray(s0.tau_Am)), 0.25)
    track = obs.begin(s0.t, 0.001, v1, v2, u1, u2, 0.25)
    vstate, vtrack = vf.start(s0.t, np.asarray(s0.q_A_dot), z, 0.0), vf.begin(s0.t, v1, v2, 0.0, 0.0, 0.0)
    for s in samples[1:]:
        (v1, v2), (u1, u2) = pair(np.asarray(s.q_A_dot)), pair(np.asarray(s.tau_Am))
        a = vf.acceleration(0.002, np.asarray(s.tau_Am), state.tau_E)
        state = obs.step(state, ObserverSample(s.t, 0.002, np.asarray(s.q_A_dot), np.asarray(s.tau_Am)))
        obs.advance(track, s.t, 0.002, v1, v2, u1, u2)
        vstate = vf.step(vstate, s.t, np.asarray(s.q_A_dot), a, 5e-4)
        vf.advance(vtrack, s.t, v1, v2, *pair(a), 5e-4)
        snap = track.state()
        assert track.state() is snap                                   # one snapshot per sample
        assert snap.t == state.t and snap.tau_E == state.tau_E and snap.mismatch == state.mismatch
        for name in ("p", "tau_Am", "tau_Ak", "r"):
            np.testing.assert_array_equal(getattr(snap, name), getattr(state, name))
        np.testing.assert_array_equal(vtrack.state().v, vstate.v)


def test_a_failed_advance_leaves_the_track_as_it_was() -> None:
    obs = MomentumObserver(MODEL, 500.0)
    track = obs.begin(0.0, 0.0, 0.1, 0.2, 0.3, 0.4)
    before = dataclasses.replace(track)
    with pytest.raises(ValueError, match="NaN or infinite"):
        obs.advance(track, 1e-3, math.nan, 0.0, 0.0, 0.0, 0.0)
    with pytest.raises(ValueError, match="interval"):
        obs.advance(track, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    assert track == before


def test_values_whose_sum_overflows_are_still_finite() -> None:
    """The one-sum finiteness checks fall back to value by value: huge finite inputs are not malformed."""
    obs = MomentumObserver(MODEL, 500.0)
    track = obs.begin(0.0, 0.0, 1e308, 1e308, 0.0, 0.0)
    assert track.p1 == MODEL.M_A[0, 0] * 1e308 + MODEL.M_A[0, 1] * 1e308
    assert limit_torque(1e308, 1e308, tau_max=2.0, power_max=50.0, speed_max=40.0) == (0.0, ("speed",))
    assert CommandLimits(MODEL).apply(1e308, 1e308, 0.0, 0.0, 0.0)[2] == ("torque/power",)
    law = ImpedanceLaw(MODEL, ImpedanceGains.from_targets(MODEL, 50.0, 0.7, 0.7))
    with pytest.raises(ValueError, match="overflowed"):
        law.torques(1e308, 1e308, 0.0, 0.0, 0.0, 0.0, 0.0)
    out = RdjaEstimatorStep(MODEL).step(ActuatorSample(1.0, 1, np.zeros(2), np.array((1e308, 1e308)), np.zeros(2)))
    assert isinstance(out, JointEstimate) and out.q_A2_dot == 1e308
    bad = RdjaEstimatorStep(MODEL).step(ActuatorSample(1.0, 1, np.zeros(2), np.array((1e308, math.inf)),
                                                       np.zeros(2)))
    assert isinstance(bad, Drop) and bad.kind == "malformed"
    assert bad.reason == "q_A_dot must be finite, got [1e+308, inf]"


def test_the_command_limits_on_floats_are_those_on_arrays() -> None:
    rng = np.random.default_rng(11)
    limits = CommandLimits(MODEL)
    for _ in range(2000):
        u, v, d = rng.normal(0.0, 30.0, 2), rng.normal(0.0, 40.0, 2), float(rng.normal(0.0, 0.05))
        ref = limit_command(MODEL, u, v, d)
        tau1, tau2, hit = limits.apply(float(u[0]), float(u[1]), float(v[0]), float(v[1]), d)
        assert [tau1, tau2] == ref.tau_Am.tolist() and hit == ref.hit
        # per actuator, the one rule of eq. 44-47 on the motor side
        n = MODEL.N
        tau_m, _ = limit_torque(float(u[1]) / n[1], n[1] * float(v[1]), tau_max=float(MODEL.tau_m_max[1]),
                                power_max=float(MODEL.power_max[1]), speed_max=float(MODEL.speed_m_max[1]),
                                deflection=d, stroke=0.95 * MODEL.stroke)
        assert tau2 == tau_m * n[1]


def test_the_law_on_floats_is_the_law_on_arrays() -> None:
    law = ImpedanceLaw(MODEL, ImpedanceGains.from_targets(MODEL, 80.0, 0.7, 0.9))
    args = (0.01, 0.013, 0.2, 0.25, -0.4, 0.7, 0.02, 0.1)
    assert law.torque(*args).tolist() == list(law.torques(*args))


def test_estimates_and_commands_built_for_speed_are_the_frozen_dataclasses() -> None:
    s = stream(3)
    e = RdjaEstimatorStep(MODEL, spring_zero=ZERO).step(s[0])
    assert isinstance(e, JointEstimate)
    assert list(vars(e)) == [f.name for f in dataclasses.fields(JointEstimate)]
    again = JointEstimate(**vars(e))
    assert e == again and hash(e) == hash(again) and repr(e) == repr(again)
    with pytest.raises(dataclasses.FrozenInstanceError):
        e.q = 0.0  # type: ignore[misc]
    step = ImpedanceStep(MODEL, GainTargets(50.0, 0.7, 0.7), predictor=StatePredictor(MODEL, H, 1.5))
    cmd = step.step(e)
    assert isinstance(cmd, Command)
    assert list(vars(cmd)) == [f.name for f in dataclasses.fields(Command)]
    assert repr(cmd) == repr(Command(cmd.stamp_ns, cmd.tau_Am, cmd.hit)) and step.inflight is cmd.tau_Am
    built = frozen_instance(Command, {"stamp_ns": 1, "tau_Am": cmd.tau_Am, "hit": (), "stopped": ""})
    assert built == Command(1, cmd.tau_Am, ())
