"""The external-torque observer and velocity filter against the exact sampled plant of eq. 40-41."""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
import numpy.typing as npt
import pytest

from rdja_control.rdja.observer import (
    MomentumObserver,
    ObserverSample,
    ObserverState,
    VelocityFilter,
    static_spring_zero,
)
from rdja_description.params import load_rdja
from rdja_description.rdja.dynamics import actuator_acceleration, discretize, state_space
from rdja_description.rdja.model import RdjaModel

H = 1e-3  # s, the SYNC period
Vec = npt.NDArray[np.float64]


@pytest.fixture(scope="module")
def model() -> RdjaModel:
    return RdjaModel.from_params(load_rdja("nagai2011"))


def run_plant(model: RdjaModel, tau_E: Callable[[float], float], tau_Am: Callable[[float, Vec], Any], n: int,
              times: Vec | None = None, substeps: int = 10, held: bool = True) -> list[ObserverSample]:
    """Exact ZOH plant from rest, sub-stepped; one ObserverSample per sample time.

    ``tau_Am(t, x)``: the motor torques for the state x = [q_A1, q_A2e, q_A1', q_A2']. ``held``: the torque
    computed at a sample is held until the next and reported there as the torque that acted over
    (t_(k-1), t_k] (cyclic synchronous torque); otherwise it varies continuously (evaluated per sub-step)
    and each sample reports its value at t_k.
    """
    A, B = state_space(model)
    x = np.zeros(4)
    t_prev = 0.0
    sample_times: Vec = np.arange(1, n + 1, dtype=np.float64) * H if times is None else times
    u_prev = np.asarray(tau_Am(0.0, x), dtype=float)
    samples = [ObserverSample(t=0.0, q_A2e=0.0, q_A_dot=np.zeros(2), tau_Am=u_prev)]
    for t in sample_times:
        h = (t - t_prev) / substeps
        Phi, Gamma = discretize(A, B, h)
        for j in range(substeps):
            tj = t_prev + j * h
            u = u_prev if held else np.asarray(tau_Am(tj + 0.5 * h, x), dtype=float)
            x = Phi @ x + Gamma @ np.array((u[0], u[1], tau_E(tj)))
        u_now = u_prev if held else np.asarray(tau_Am(float(t), x), dtype=float)
        samples.append(ObserverSample(t=float(t), q_A2e=float(x[1]), q_A_dot=x[2:4].copy(), tau_Am=u_now))
        u_prev = np.asarray(tau_Am(float(t), x), dtype=float)
        t_prev = float(t)
    return samples


def servo(t: float, x: np.ndarray) -> np.ndarray:
    """A joint-level PD on both actuators plus a sinusoidal motion: the motors keep moving, nothing runs away."""
    return (np.array((-20.0 * x[0] - 0.5 * x[2], -5.0 * x[1] - 1.0 * x[3]))
            + np.array((0.3 * math.sin(20 * t), -0.2 * math.cos(13 * t))))


def estimates(observer: MomentumObserver, samples: list[ObserverSample]) -> tuple[Vec, ObserverState]:
    state = observer.start(samples[0])
    out = [state.tau_E]
    for s in samples[1:]:
        state = observer.step(state, s)
        out.append(state.tau_E)
    return np.array(out), state


def test_step_of_external_torque_is_tracked_with_the_set_bandwidth(model: RdjaModel) -> None:
    """A 2 N m step under moving motors: first-order response of time constant 1/K_O, no bias."""
    K_O = 100.0
    tau_step = 2.0
    samples = run_plant(model, lambda t: tau_step if t >= 0.05 else 0.0,
                        servo, 300)
    est, _ = estimates(MomentumObserver(model, K_O), samples)
    t = np.array([s.t for s in samples])
    before = est[t < 0.05]
    assert np.max(np.abs(before)) < 1e-3 * tau_step   # no torque, no estimate despite the motion
    # 63 % of the step after one time constant 1/K_O = 10 ms (within a sample either way)
    k63 = int(np.argmax(est >= 0.632 * tau_step))
    assert t[k63] - 0.05 == pytest.approx(1.0 / K_O, abs=1.5 * H)
    assert est[-1] == pytest.approx(tau_step, rel=1e-3)


def test_continuous_motor_torque_with_the_trapezoid(model: RdjaModel) -> None:
    """A drive whose torque varies between samples: held_effort=False averages it by the trapezoid rule."""
    samples = run_plant(model, lambda t: 1.0, lambda t, x: servo(t, x) + np.array((2.0 * math.sin(40 * t), 0.0)), 300,
                        held=False)
    trapezoid, _ = estimates(MomentumObserver(model, 200.0, held_effort=False), samples)
    held, _ = estimates(MomentumObserver(model, 200.0, held_effort=True), samples)
    err_trapezoid = np.max(np.abs(trapezoid[100:] - 1.0))
    assert err_trapezoid < 5e-3
    assert err_trapezoid < 0.5 * np.max(np.abs(held[100:] - 1.0))


def test_observer_is_stable_beyond_the_euler_limit(model: RdjaModel) -> None:
    """K_O h = 5 (forward Euler diverges above 2): the estimate settles within a few samples."""
    samples = run_plant(model, lambda t: -1.5, servo, 40)
    est, _ = estimates(MomentumObserver(model, 5000.0), samples)
    assert np.all(np.isfinite(est))
    assert np.max(np.abs(est[3:] + 1.5)) < 1e-2   # within 1 % from the third sample on


def test_irregular_sample_intervals(model: RdjaModel) -> None:
    """Jittered SYNC times (0.5...1.5 ms) change nothing but the sampling: the estimate still converges."""
    rng = np.random.default_rng(3)
    times = np.cumsum(rng.uniform(0.5e-3, 1.5e-3, 400))
    samples = run_plant(model, lambda t: 0.8, servo, 400, times=times)
    est, _ = estimates(MomentumObserver(model, 150.0), samples)
    assert est[-1] == pytest.approx(0.8, rel=2e-3)


def test_mismatch_reports_what_no_output_torque_explains(model: RdjaModel) -> None:
    """A torque on actuator 1 alone (friction-like) is not of the form Jᵀ tau_E: the least-squares split
    puts J r/(J Jᵀ) into tau_E and leaves the orthogonal part as mismatch."""
    obs = MomentumObserver(model, 200.0)
    z = ObserverSample(t=0.0, q_A2e=0.0, q_A_dot=np.zeros(2), tau_Am=np.zeros(2))
    state = obs.start(z)
    # Momentum stays zero while actuator 1 reports 0.5 N m: something holds it with -0.5 N m.
    for k in range(1, 200):
        state = obs.step(state, ObserverSample(t=k * H, q_A2e=0.0, q_A_dot=np.zeros(2),
                                               tau_Am=np.array((0.5, 0.0))))
    J = model.J
    d = np.array((-0.5, 0.0))
    assert state.tau_E == pytest.approx(float(J @ d) / float(J @ J), rel=1e-3)
    assert state.mismatch == pytest.approx(float(np.linalg.norm(d - J * (J @ d) / (J @ J))), rel=1e-3)


def test_bad_samples_raise(model: RdjaModel) -> None:
    obs = MomentumObserver(model, 100.0)
    good = ObserverSample(t=0.0, q_A2e=0.0, q_A_dot=np.zeros(2), tau_Am=np.zeros(2))
    state = obs.start(good)
    with pytest.raises(ValueError, match="NaN or infinite"):
        obs.step(state, ObserverSample(t=H, q_A2e=float("nan"), q_A_dot=np.zeros(2), tau_Am=np.zeros(2)))
    with pytest.raises(ValueError, match="interval"):
        obs.step(state, good)   # same time again
    with pytest.raises(ValueError, match="bandwidth"):
        MomentumObserver(model, 0.0)
    with pytest.raises(ValueError, match="two values"):
        obs.step(state, ObserverSample(t=H, q_A2e=0.0, q_A_dot=np.zeros(3), tau_Am=np.zeros(2)))


def test_velocity_filter_moves_a_differenced_velocity_to_the_sample_time(model: RdjaModel) -> None:
    """Constant torques from rest through the exact plant (springs included): the drive reports the position
    difference over each interval, half a sample old; with the model's acceleration the filter gives the
    velocity at the sample time."""
    A, B = state_space(model)
    Phi, Gamma = discretize(A, B, H)
    u = np.array((0.4, -0.1, 0.3))
    x = np.zeros(4)
    vf = VelocityFilter(model, 50.0)
    state = None
    q_prev = np.zeros(2)
    errors, lags = [], []
    for k in range(1, 200):
        q2e_before = x[1]
        x = Phi @ x + Gamma @ u
        v_diff = (x[0:2] - q_prev) / H                       # mean velocity over the interval
        q_prev = x[0:2].copy()
        a = vf.acceleration(0.5 * (q2e_before + x[1]), u[:2], float(u[2]))
        state = vf.start(k * H, v_diff, a, H / 2) if state is None else vf.step(state, k * H, v_diff, a, H / 2)
        if k > 20:
            errors.append(np.abs(state.v - x[2:4]).max())
            lags.append(np.abs(v_diff - x[2:4]).max())
    scale = np.abs(x[2:4]).max()
    assert max(errors) < 2e-3 * scale           # at the sample time (the spring bends the path a little)
    assert max(errors) < 0.05 * max(lags)       # the raw difference is half a sample behind


def test_velocity_filter_acceleration_is_that_of_the_dynamics(model: RdjaModel) -> None:
    vf = VelocityFilter(model, 100.0)
    for q_A2e, tau_Am, tau_E in ((0.01, (0.5, -0.3), 2.0), (-0.2, (-4.0, 1.0), -7.5)):
        np.testing.assert_allclose(vf.acceleration(q_A2e, np.array(tau_Am), tau_E),
                                   actuator_acceleration(model, q_A2e, np.array(tau_Am), tau_E), rtol=1e-12)


def test_velocity_filter_attenuates_noise_like_its_cutoff(model: RdjaModel) -> None:
    """At rest with white noise on the measurement: the output's spread is that of a first-order low-pass,
    sqrt(g / (2 - g)) of the input's, g = 1 - exp(-2 pi f_c h)."""
    rng = np.random.default_rng(7)
    f_c = 50.0
    vf = VelocityFilter(model, f_c)
    zero = np.zeros(2)
    state = vf.start(0.0, zero, zero, 0.0)
    out = []
    for k in range(1, 20001):
        state = vf.step(state, k * H, rng.normal(0.0, 1.0, 2), zero, 0.0)
        out.append(state.v[0])
    g = 1.0 - math.exp(-2.0 * math.pi * f_c * H)
    assert np.std(out) == pytest.approx(math.sqrt(g / (2.0 - g)), rel=0.05)
    raw = VelocityFilter(model, 0.0).step(state, 20001 * H, np.array((1.0, 2.0)), np.array((10.0, 0.0)), 1e-3)
    assert raw.v.tolist() == pytest.approx([1.01, 2.0])          # no filter: the delay correction only
    with pytest.raises(ValueError):
        VelocityFilter(model, -1.0)
    with pytest.raises(ValueError):
        vf.step(state, state.t, zero, zero, 0.0)


def test_spring_zero_from_a_held_pose(model: RdjaModel) -> None:
    """At rest under an external torque with both motors holding, the static balance gives the zero back."""
    zero, deflection, tau_E = 0.012, 0.02, 3.0
    tau_Am1 = -model.J1 * tau_E                          # row 1 of eq. 40 at rest
    tau_Am2 = model.K_r * deflection - model.J2 * tau_E  # row 2 with tau_A2k = -K_r q_A2e
    n = 50
    q_A2 = np.full(n, zero + deflection)
    tau = np.tile((tau_Am1, tau_Am2), (n, 1))
    assert static_spring_zero(model, q_A2, tau) == pytest.approx(zero, abs=1e-12)
    assert static_spring_zero(model, np.full(n, zero), np.zeros((n, 2))) == pytest.approx(zero)
    with pytest.raises(ValueError):
        static_spring_zero(model, [], np.zeros((0, 2)))
    with pytest.raises(ValueError):
        static_spring_zero(model, [float("nan")], np.zeros((1, 2)))
