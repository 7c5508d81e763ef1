"""The one rule of eq. 44-47 (rdja_description.rdja.limits): motoring against braking, at the corner points.

Numbers of the nagai2011 motors (Table / REFERENCE): tau_max = 0.692 N m, P_max = 50 W, q_m'max = 4050 rad/s;
the torque and power limits meet at the corner speed P_max / tau_max = 72.25 rad/s.
"""

from __future__ import annotations

import math

import pytest

from rdja_description.rdja.limits import (
    NON_FINITE,
    POWER,
    SPEED,
    STROKE,
    limit_torque,
    motoring_power,
    torque_power_clip,
)

TAU, P, W = 0.692, 50.0, 4050.0
CORNER = P / TAU


def lim(tau: float, speed: float, **kw: float) -> tuple[float, tuple[str, ...]]:
    return limit_torque(tau, speed, tau_max=TAU, power_max=P, speed_max=W, **kw)


def test_below_the_corner_speed_the_torque_limit_binds_both_ways() -> None:
    assert pytest.approx(72.254, rel=1e-4) == CORNER
    assert lim(1.0, 0.5 * CORNER) == (TAU, (POWER,))
    assert lim(-1.0, 0.5 * CORNER) == (-TAU, (POWER,))
    assert lim(0.5, 0.5 * CORNER) == (0.5, ())              # inside: the same float back


def test_at_the_corner_torque_and_power_limits_agree() -> None:
    tau, hit = lim(1.0, CORNER)
    assert tau == pytest.approx(TAU) and tau * CORNER <= P * (1 + 1e-12) and hit == (POWER,)


def test_above_the_corner_motoring_is_capped_by_power_braking_by_torque_only() -> None:
    speed = 1000.0
    tau, hit = lim(0.5, speed)                             # motoring: 500 W asked
    assert tau == pytest.approx(P / speed) and hit == (POWER,)
    tau, hit = lim(-0.5, -speed)                           # motoring backwards
    assert tau == pytest.approx(-P / speed) and hit == (POWER,)
    assert lim(-0.5, speed) == (-0.5, ())                  # braking: 500 W absorbed, allowed
    assert lim(0.5, -speed) == (0.5, ())
    assert lim(-2.0, speed) == (-TAU, (POWER,))            # braking beyond the torque limit


def test_at_the_speed_limit_only_braking_passes() -> None:
    assert lim(0.01, W) == (0.0, (SPEED,))
    assert lim(-0.01, -W) == (0.0, (SPEED,))
    assert lim(-0.5, W) == (-0.5, ())
    assert lim(0.02, math.nextafter(W, 0.0)) == (pytest.approx(P / W), (POWER,))   # just below: power caps


def test_at_the_stroke_only_pulling_back_passes() -> None:
    s = 0.331
    assert lim(0.1, 0.0, deflection=s, stroke=s) == (0.0, (STROKE,))
    assert lim(-0.1, 0.0, deflection=s, stroke=s) == (-0.1, ())
    assert lim(0.1, 0.0, deflection=math.nextafter(s, 0.0), stroke=s) == (0.1, ())
    assert lim(0.1, W, deflection=s, stroke=s) == (0.0, (STROKE,))   # zeroed once, no further hit


def test_non_finite_input_gives_zero_torque() -> None:
    for tau, speed, d in ((math.nan, 0.0, 0.0), (0.1, math.inf, 0.0), (0.1, 0.0, -math.inf)):
        assert lim(tau, speed, deflection=d) == (0.0, (NON_FINITE,))


def test_the_clip_never_reverses_a_torque_and_motoring_power_ignores_braking() -> None:
    for tau in (-3.0, -0.3, 0.0, 0.3, 3.0):
        for speed in (-5000.0, -100.0, 0.0, 100.0, 5000.0):
            c = torque_power_clip(tau, speed, TAU, P)
            assert c * tau >= 0.0 and abs(c) <= TAU and motoring_power(c, speed) <= P * (1 + 1e-12)
    assert motoring_power(-0.5, 1000.0) == 0.0 and motoring_power(0.05, 1000.0) == pytest.approx(50.0)


def test_the_clip_is_min_of_max_comparison_for_comparison() -> None:
    """torque_power_clip's clip without the builtins is min(max(tau, -tau_max), tau_max) for every input,
    NaN and odd limits included."""
    values = (-5.0, -2.0, -1.0, -0.0, 0.0, 0.5, 2.0, 7.0, math.inf, -math.inf, math.nan)
    for tau in values:
        for tau_max in values:
            want = min(max(tau, -tau_max), tau_max)
            got = torque_power_clip(tau, 0.0, tau_max, math.inf)
            assert repr(got) == repr(want)   # signed zeros and NaN alike


def test_finite_values_whose_sum_overflows_are_limited_not_zeroed() -> None:
    assert lim(1e308, 1e308) == (0.0, (SPEED,))
    assert lim(1e308, -1e308) == (TAU, (POWER,))
    assert lim(1e308, math.nan) == (0.0, (NON_FINITE,))
