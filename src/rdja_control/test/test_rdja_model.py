"""Inertia of the RDJ-DA: eq. 7 against eq. 16, eq. 13 against Pinocchio on the bench URDF, Fig. 3's claim,
and the singular velocity ratios."""

from __future__ import annotations

import numpy as np
import pytest

from rdja_description.bench import bench_actuator_inertia
from rdja_description.params import ParameterError, load_rdja, urdf_path
from rdja_description.rdja.model import RdjaModel, normalized_inertia, output_inertia

PARAMS = load_rdja()
MODEL = RdjaModel.from_params(PARAMS)


def test_eq7_is_eq16_in_the_standard_form() -> None:
    m = MODEL
    assert PARAMS.M_J0 * normalized_inertia(m.alpha, m.beta, m.gamma, m.rho) == pytest.approx(m.M_approx, rel=1e-12)
    rng = np.random.default_rng(11)
    for _ in range(50):
        alpha, beta = rng.uniform(-1.0, 2.0), rng.uniform(0.3, 3.0)
        M_A1, M_A2, M_J0 = rng.uniform(1e-4, 1e-2, size=3)
        if abs(alpha) < 1e-3 or abs(1 - alpha) < 1e-3:
            continue
        M1 = M_A1 / (beta * (1 - alpha)) ** 2  # eq. 16
        M2 = M_A2 / (beta * alpha) ** 2
        eq16 = M_J0 + 1.0 / (1.0 / M1 + 1.0 / M2)
        eq7 = M_J0 * normalized_inertia(alpha, beta, M_A2 / M_A1, M_A1 / M_J0)
        assert eq7 == pytest.approx(eq16, rel=1e-12)


def test_fig3_inertia_is_below_link_plus_actuator_1_where_the_paper_says() -> None:
    """beta = rho = 1: M̄ < 2 exactly when alpha < 0 or alpha > 2 gamma / (1 + gamma) (section II-B)."""
    alpha = np.linspace(-1.0, 2.0, 3001)
    for gamma in (0.05, 0.18, 0.5, 1.0, 2.0):
        below = normalized_inertia(alpha, 1.0, gamma, 1.0) < 2.0
        claim = (alpha < 0.0) | (alpha > 2 * gamma / (1 + gamma))
        edge = (np.abs(alpha) < 1e-9) | (np.abs(alpha - 2 * gamma / (1 + gamma)) < 1e-9)
        np.testing.assert_array_equal(below[~edge], claim[~edge])


def test_actuator_inertia_from_pinocchio_equals_eq_13() -> None:
    """M_A from the URDF through Pinocchio's CRBA and the pulley loop, and the output inertia M of eq. 15."""
    p = PARAMS
    M_A = bench_actuator_inertia(urdf_path("rdja_bench.urdf"), p.r1, p.r2, p.M_A1 - p.M_A01, p.M_A2 - p.M_A02)
    np.testing.assert_allclose(M_A, MODEL.M_A, rtol=1e-12)
    J, J_I = MODEL.J, MODEL.J_I
    closed_form = np.diag([p.M_A1, p.M_A2]) + p.M_J0 * np.outer(J, J) + p.M_I0 * np.outer(J_I, J_I)
    np.testing.assert_allclose(M_A, closed_form, rtol=1e-12)
    assert output_inertia(M_A, J) == pytest.approx(MODEL.M, rel=1e-12)
    assert pytest.approx(1.0 / (J @ np.linalg.solve(closed_form, J)), rel=1e-12) == MODEL.M


def test_M1_tilde_is_actuator_1s_inertia_with_actuator_2_free() -> None:
    """M~1 = (J~1 M_A⁻¹ J~1ᵀ)⁻¹ (eq. 29) exceeds M1 = M_A1/J1²: the link rides on actuator 1 too."""
    Jt1 = np.array([MODEL.J1, 0.0])
    assert MODEL.M1_tilde == pytest.approx(1.0 / (Jt1 @ np.linalg.inv(MODEL.M_A) @ Jt1), rel=1e-12)
    M = MODEL.M_A
    assert MODEL.M1_tilde == pytest.approx((M[0, 0] - M[0, 1] ** 2 / M[1, 1]) / MODEL.J1**2, rel=1e-12)
    assert MODEL.M1_tilde > MODEL.M1


@pytest.mark.parametrize("alpha", [0.0, 1.0])
def test_alpha_that_makes_J_tilde_singular_is_refused(alpha: float) -> None:
    with pytest.raises(ParameterError, match=r"alpha: .* singular"):
        PARAMS.with_design(alpha=alpha)
