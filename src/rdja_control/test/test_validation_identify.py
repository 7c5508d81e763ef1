"""Frequency responses and the second-order fit on exactly simulated joints (eq. 1, zero-order hold)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rdja_control.validation.excitation import stepped_sine
from rdja_control.validation.frf import FrfError, detect_dwells, estimate_frf, sine_phasor
from rdja_control.validation.identify import IdentificationError, Sampling, SecondOrder, fit_second_order
from rdja_description.params import load_rdja
from rdja_description.rdja.model import RdjaModel

H = 1e-3
# The RDJ-DA of nagai2011 at Kd_min with zeta = 0.7: M = 1.21e-2 kg m^2 (eq. 15-16), wn = 64.4 rad/s.
TRUE = SecondOrder.from_targets(50.0, 0.7, 1.21e-2)


def _sweep(w: np.ndarray, noise: float = 0.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    ex = stepped_sine(w, 1.0, H, settle_time=0.15, cycles=4)
    q, _ = TRUE.simulate(ex.u, H)
    u = ex.u + noise * np.random.default_rng(3).normal(size=ex.u.shape)
    return ex.t, u, q


def test_paper_joint_has_the_natural_frequency_of_the_table() -> None:
    model = RdjaModel.from_params(load_rdja("nagai2011"))
    desired = SecondOrder.from_targets(50.0, 0.7, model.M)
    assert desired.wn == pytest.approx(64.38, rel=5e-3)  # REFERENCE.md: wn_min = 64.38 rad/s
    assert desired.zeta == pytest.approx(0.7)


def test_simulation_is_the_exact_zoh_response() -> None:
    # a held unit step: the final value 1/K and the overshoot exp(-pi zeta / sqrt(1 - zeta^2)) of eq. 1
    light = SecondOrder.from_targets(50.0, 0.3, 1.21e-2)
    q, qd = light.simulate(np.ones(3000), H)
    assert q[0] == 0.0 and qd[0] == 0.0
    assert q[-1] == pytest.approx(1.0 / 50.0, rel=1e-6)
    assert q.max() * 50.0 - 1.0 == pytest.approx(math.exp(-math.pi * 0.3 / math.sqrt(1 - 0.09)), rel=1e-3)
    np.testing.assert_allclose(np.diff(q) / H, 0.5 * (qd[1:] + qd[:-1]), atol=2e-3 * np.abs(qd).max())


def test_dwells_of_a_stepped_sine_are_found_again() -> None:
    w = np.geomspace(10.0, 500.0, 12)
    ex = stepped_sine(w, 50.0 / w, H, settle_time=0.1, cycles=4)
    dwells = detect_dwells(ex.t, ex.u)
    assert len(dwells) == len(w)
    np.testing.assert_allclose([d.w for d in dwells], w, rtol=1e-4)
    for found, true in zip(dwells, ex.dwells, strict=True):
        assert true.t_start - 1e-3 <= found.t_start and found.t_end <= true.t_end + 1e-3


def test_noise_chatter_does_not_split_dwells() -> None:
    w = np.geomspace(10.0, 300.0, 8)
    t, u, _ = _sweep(w, noise=0.02)  # 2 % of the amplitude, white, at every sample
    dwells = detect_dwells(t, u)
    assert len(dwells) == len(w)
    np.testing.assert_allclose([d.w for d in dwells], w, rtol=2e-3)


def test_sine_phasor_is_exact_on_a_sinusoid_with_offset_and_drift() -> None:
    t = np.arange(0.0, 2.0, H)
    y = 0.3 * np.cos(7.0 * t - 0.4) + 2.0 + 0.1 * t
    P, r2 = sine_phasor(t, y, 7.0)
    assert abs(P - 0.3 * np.exp(-0.4j)) < 1e-9
    assert r2 == pytest.approx(1.0, abs=1e-12)


def test_stepped_sine_fit_within_a_fraction_of_a_percent_and_the_delay_matters() -> None:
    w = np.geomspace(10.0, 500.0, 12)
    t, u, q = _sweep(w)
    frf = estimate_frf(t, u, t, q, settle_time=5.0 / (TRUE.zeta * TRUE.wn))
    assert frf.method == "stepped_sine" and len(frf.w) == len(w)
    Y = Sampling.zoh(H).correct(frf.w, frf.H)
    np.testing.assert_allclose(np.abs(Y / TRUE.response(frf.w)), 1.0, atol=3e-3)
    fit = fit_second_order(frf.w, Y, frf.coherence)
    assert fit.Kd == pytest.approx(50.0, rel=2e-3)
    assert fit.zeta == pytest.approx(0.7, rel=2e-3)
    assert pytest.approx(1.21e-2, rel=3e-3) == fit.M
    assert fit.rel_std["M"] < 1e-2
    # without the half-sample delay of the hold the damping comes out 6 % low: the phase lag h/2 w
    # (5.7 deg at 200 rad/s) reads as less damping-and-more-inertia
    raw = fit_second_order(frf.w, frf.H, frf.coherence)
    assert raw.zeta < 0.96 * 0.7


def test_h1_identifies_under_broadband_input() -> None:
    u = 5.0 * np.random.default_rng(1).normal(size=40_000)
    q, _ = TRUE.simulate(u, H)
    t = np.arange(len(u), dtype=np.float64) * H
    frf = estimate_frf(t, u, t, q)
    assert frf.method == "h1"
    assert np.all(frf.coherence > 0.8)
    fit = fit_second_order(frf.w, Sampling.zoh(H).correct(frf.w, frf.H), frf.coherence)
    assert fit.Kd == pytest.approx(50.0, rel=0.02)
    assert fit.zeta == pytest.approx(0.7, rel=0.03)
    assert pytest.approx(1.21e-2, rel=0.03) == fit.M


def test_fit_is_exact_on_an_exact_response_and_refuses_nonsense() -> None:
    w = np.geomspace(5.0, 800.0, 9)
    fit = fit_second_order(w, TRUE.response(w))
    assert fit.Kd == pytest.approx(50.0, rel=1e-10)
    assert pytest.approx(1.21e-2, rel=1e-10) == fit.M
    assert pytest.approx(TRUE.D, rel=1e-10) == fit.D
    with pytest.raises(IdentificationError, match="at least 3"):
        fit_second_order(w[:2], TRUE.response(w[:2]))
    with pytest.raises(IdentificationError, match="not a passive"):
        fit_second_order(w, -TRUE.response(w))


def test_sampling_factor_and_bad_series() -> None:
    s = Sampling.zoh(1e-3)
    assert s.delay == 0.5e-3
    f = s.factor([200.0])[0]
    assert abs(f) == pytest.approx(math.sin(0.1) / 0.1)
    assert np.angle(f) == pytest.approx(-0.1)
    with pytest.raises(ValueError, match="hold"):
        Sampling(hold=float("nan"), delay=0.0)
    t = np.arange(100, dtype=np.float64) * H
    with pytest.raises(FrfError, match="NaN"):
        estimate_frf(t, np.full(100, np.nan), t, np.zeros(100))
    with pytest.raises(FrfError, match="no stepped-sine dwell"):
        estimate_frf(t, np.random.default_rng(0).normal(size=100), t, np.zeros(100), method="sine")
    with pytest.raises(FrfError, match="too few"):
        estimate_frf(t[:5], np.zeros(5), t[:5], np.zeros(5))
