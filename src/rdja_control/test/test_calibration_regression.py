"""The regression of rdja-calibrate (rdja_control.calibration.regression) on a synthetic record: the breakaway's
share of a window whose speed changes is the mean over its intervals, not the curve at its mean speed."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rdja_control.calibration.data import CalibrationData
from rdja_control.calibration.regression import Regression, Windows
from rdja_description.params import load_rdja
from rdja_description.rdja.model import RdjaModel

MODEL = RdjaModel.from_params(load_rdja("nagai2011"))
T = 1e-3


def _record(speed2: np.ndarray) -> CalibrationData:
    """Actuator 2 at the interval speeds ``speed2`` (rad/s), actuator 1 at 1 rad/s, no load."""
    n = len(speed2) + 1
    q = np.zeros((n, 2))
    q[1:, 0] = np.cumsum(np.full(n - 1, 1.0 * T))
    q[1:, 1] = np.cumsum(speed2 * T)
    return CalibrationData(t=np.arange(n, dtype=float) * T, q_A=q, effort=np.zeros((n, 2)), load=np.zeros(n), period=T,
                           source="synthetic")


def test_the_breakaway_share_is_the_mean_over_the_intervals_of_a_window_whose_speed_changes() -> None:
    """Motor 2's speed ramps from 0.1 to 1.1 v_S and back within each window (a sawtooth of 8 intervals): the
    Stribeck column is N2 sum_j w_j exp(-(v_j / v_S)²), the triangle's weights over the intervals; the curve
    at the window's mean speed (what the regression took before) is 2 % off it, as large as the column's
    share of a 0.1 % viscous term."""
    N2 = float(MODEL.N[1])
    v_S = 10.0                                              # rad/s at motor 2's shaft
    ramp = np.linspace(0.1, 1.1, 8) * v_S / N2              # actuator 2's interval speeds
    speed2 = np.tile(ramp, 40)
    windows = Windows.of(_record(speed2), MODEL, (1e-6, 1e-6, 1e-6), half_width=4, stride=1)
    reg = Regression(windows, MODEL)
    A, _, dA = reg.matrix((1.0, v_S, 1.0))
    rows2 = A[reg.n1:]
    assert reg.n2 > 200
    m = 4
    offsets = np.arange(-m, m + 1)
    phi = 1.0 - np.abs(offsets) / m
    weights = 0.5 * (phi[1:] + phi[:-1]) / m
    k = np.searchsorted(np.arange(len(speed2) + 1) * T, windows.t[reg.index2])
    x = N2 * speed2[k[:, None] + np.arange(-m, m)] / v_S     # the intervals of each window, in v_S
    expected = N2 * np.exp(-x**2) @ weights
    np.testing.assert_allclose(rows2[:, 12], expected, rtol=1e-12)
    np.testing.assert_allclose(dA[reg.n1:, 1], N2 * (2.0 * x**2 * np.exp(-x**2)) @ weights, rtol=1e-12)
    at_mean = N2 * np.exp(-(N2 * windows.v[reg.index2, 1] / v_S) ** 2)
    assert np.max(np.abs(at_mean / expected - 1.0)) > 0.02
    # a window at constant speed: the two are one
    steady = Windows.of(_record(np.full(200, 0.5 * v_S / N2)), MODEL, (1e-6, 1e-6, 1e-6), stride=1)
    sreg = Regression(steady, MODEL)
    col = sreg.matrix((1.0, v_S, 1.0))[0][sreg.n1:, 12]
    assert col == pytest.approx(N2 * math.exp(-0.25), rel=1e-9)
