"""Every figure of the RDJ-DA table in REFERENCE.md (Nagai et al., section IV-B) from the nagai2011 parameter
set, the readings the paper's text leaves open, and its qualitative claims about the springs."""

from __future__ import annotations

import math

import pytest

from rdja_control.rdja.design import evaluate_design
from rdja_control.rdja.paper_check import paper_check
from rdja_description.params import load_rdja
from rdja_description.rdja.model import RdjaModel

PARAMS = load_rdja()
MODEL = RdjaModel.from_params(PARAMS)
ALPHA = 2.0 / 3.0


def rel(x: float, ref: float) -> float:
    return abs(x / ref - 1.0)


def test_the_design_and_its_limits_are_the_papers() -> None:
    assert (MODEL.alpha, MODEL.beta, MODEL.N[0], MODEL.N[1]) == (pytest.approx(ALPHA), 1.0, 60.0, 24.0)
    assert PARAMS.M_J0 == 1.00e-2 and (PARAMS.Kd_min, PARAMS.Kd_max) == (50.0, 500.0)
    assert (PARAMS.zeta, PARAMS.zeta1) == (0.7, 0.7)
    assert MODEL.stroke == pytest.approx(0.0225 / (2 * 0.034)) and rel(MODEL.stroke, 0.331) < 1e-3
    assert tuple(MODEL.speed_A_max) == pytest.approx((4.05e3 / 60, 4.05e3 / 24))   # eq. 45
    assert tuple(MODEL.tau_A_max) == pytest.approx((60 * 0.692, 24 * 0.692))       # eq. 46
    assert tuple(MODEL.power_max) == (50.0, 50.0)                                    # eq. 47


def test_inertias() -> None:
    assert rel(MODEL.M1, 4.68e-2) < 1e-3
    assert rel(MODEL.M2, 2.16e-3) < 1e-3
    assert rel(PARAMS.M_I0, 9.58e-5) < 1e-9
    assert rel(MODEL.M, 1.21e-2) < 2e-3         # exact, eq. 15: 1.2083e-2
    assert rel(MODEL.M_approx, 1.21e-2) < 3e-3  # M_I0 neglected, eq. 16: 1.2065e-2
    assert 0.0 < MODEL.M - MODEL.M_approx < 2e-3 * MODEL.M  # pulley I adds a little


def test_gamma_is_the_papers_to_its_two_digits_and_to_its_mass_ratio() -> None:
    """The paper prints gamma = 0.18 (2.6 % below 0.1846); its M2/M1 = 4.61e-2 = gamma/4 implies 0.1844."""
    assert round(MODEL.gamma, 2) == 0.18
    assert rel(MODEL.gamma, 4.0 * 4.61e-2) < 2e-3
    assert rel(MODEL.gamma, 2.16e-3 / 4.68e-2 * ALPHA**2 / (1 - ALPHA) ** 2) < 1e-3


def test_the_mass_ratio_is_1_minus_alpha_squared_not_the_texts_slip() -> None:
    ratio = MODEL.M2 / MODEL.M1
    assert ratio == pytest.approx((1 - ALPHA) ** 2 * MODEL.gamma / ALPHA**2, rel=1e-12)
    assert rel(ratio, 4.61e-2) < 2e-3
    slip = (1 - ALPHA**2) * MODEL.gamma / ALPHA**2  # (1 - alpha²) gamma / alpha², as printed
    assert rel(slip, 4.61e-2) > 3.0


def test_springs_and_stiffnesses() -> None:
    assert rel(MODEL.K_r, 444.0) < 1e-3                            # 2 R_k² K, two 192 N/mm springs
    assert pytest.approx(2 * 0.034**2 * 192e3 / ALPHA**2) == MODEL.K2
    assert rel(MODEL.K2, 998.8) < 1e-4 and rel(MODEL.K2, 1.00e3) < 2e-3  # eq. 49: K2 = 2 Kd_max
    assert rel(MODEL.K1d(50.0), 52.6) < 1e-3                     # eq. 50
    assert rel(MODEL.K1d(500.0), 1.00e3) < 2e-3                  # eq. 48-49: K1d_max = K2


def test_output_natural_frequencies() -> None:
    """w_n = sqrt(Kd / M): within 0.1 % of 64.38 / 203.46 with either M; 64.38 is eq. 16 to four digits."""
    for M in (MODEL.M, MODEL.M_approx):
        assert rel(math.sqrt(50.0 / M), 64.38) < 1e-3
        assert rel(math.sqrt(500.0 / M), 203.46) < 1e-3
    assert round(math.sqrt(50.0 / MODEL.M_approx), 2) == 64.38
    assert round(math.sqrt(50.0 / MODEL.M), 2) != 64.38


def test_actuator_1_natural_frequencies_use_M1_not_eq_30() -> None:
    """The paper's w_n1 = 33.55 / 146.22 come from M1d = M1 = M_A1 / J1² (33.54 / 146.3); the M~1 of
    eq. 29-30 that its text prescribes gives frequencies about 2 % lower."""
    K1_min, K1_max = MODEL.K1d(50.0), MODEL.K1d(500.0)
    assert rel(math.sqrt(K1_min / MODEL.M1), 33.55) < 1e-3
    assert rel(math.sqrt(K1_max / MODEL.M1), 146.22) < 1e-3
    assert MODEL.M1_tilde == pytest.approx(4.877e-2, rel=1e-3)
    low_min = 1.0 - math.sqrt(K1_min / MODEL.M1_tilde) / 33.55
    low_max = 1.0 - math.sqrt(K1_max / MODEL.M1_tilde) / 146.22
    assert 0.015 < low_min < 0.025 and 0.015 < low_max < 0.025
    # the design tool reports both readings; its default follows eq. 30 like the controller
    assert evaluate_design(PARAMS).wn1_min == pytest.approx(math.sqrt(K1_min / MODEL.M1_tilde))
    assert evaluate_design(PARAMS, m1d="M1").wn1_min == pytest.approx(math.sqrt(K1_min / MODEL.M1))


def test_the_springs_keep_motor_2_within_its_torque_limit_and_without_them_it_is_not() -> None:
    """Fig. 7 against Fig. 8 at Kd_min (the paper's central claim)."""
    with_springs = evaluate_design(PARAMS)
    without = evaluate_design(PARAMS.with_design(springs=None))
    assert with_springs.feasible and with_springs.peaks.tau_m2 < 0.692
    assert not without.feasible and without.peaks.tau_m2 > 0.692
    assert with_springs.peaks.q_a2 < MODEL.stroke  # Fig. 7 (a): within the spring stroke


def test_the_paper_check_covers_every_reported_figure_within_2_percent() -> None:
    rows = paper_check(PARAMS)
    assert {r.key for r in rows} == set(PARAMS.reported)
    for r in rows:
        if r.key == "gamma":
            assert 0.02 < r.rel_error < 0.03  # printed to two digits, see above
        elif "M~1" in r.label:
            assert -0.025 < r.rel_error < -0.015  # eq. 30 as written, see above
        else:
            assert abs(r.rel_error) < 0.01, r
