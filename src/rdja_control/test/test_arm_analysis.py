"""The workspace comparison of 1m2b and 4m: sweep, stiffness isotropy (Table II, Fig. 5), paper checks."""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Literal

import numpy as np
import pytest

from rdja_control.arm.analysis import (
    THETA2_DEG,
    compare_isotropy,
    equilibrium_stiffness,
    paper_checks,
    sweep_theta2,
)
from rdja_description.arm.springs import quadratic_elongation, quadratic_stiffness
from rdja_description.arm.stiffness import cartesian_stiffness, condition_number
from rdja_description.params import ArmParams, load_arm

Arrangement = Literal["pair", "resultant"]
Level = Literal["min", "max"]


@pytest.fixture(scope="module")
def p() -> ArmParams:
    return load_arm()


def _crossing_deg(q: ArmParams, f_cc: float) -> float | None:
    """theta2 (deg) where cn(1m2b) = cn(4m), in closed form for L1 = L2 and equal pulley radii.

    With k_p = k_phi + k_eps and rho = k3_net / k_p, the Cartesian compliances are C_4m ∝ J Jᵀ
    (trace 3 + 2 cos theta2, det sin² theta2) and C_1m2b ∝ a aᵀ / k3_net + b bᵀ / k_p with unit a, b at
    angle theta2; cn + 1/cn + 2 = tr² / det makes the condition numbers equal where
    (1 + rho) / sqrt(rho) = 3 + 2 cos theta2, 1m2b being the lower one at smaller theta2.
    """
    k_p = 2.0 * float(quadratic_stiffness(q, quadratic_elongation(q, f_cc)))
    rho = q.k3_net / k_p
    c = ((1.0 + rho) / math.sqrt(rho) - 3.0) / 2.0
    return math.degrees(math.acos(c)) if -1.0 < c < 1.0 else None


def test_sweep_covers_theta2_1_to_179_deg(p: ArmParams) -> None:
    s = sweep_theta2(p)
    np.testing.assert_array_equal(s.theta2_deg, np.arange(1, 180))
    np.testing.assert_array_equal(THETA2_DEG, np.arange(1, 180))
    data = s.as_json()
    assert list(data) == ["theta2_deg", "fsmin_1m2b", "fsmin_4m", "cn_min_1m2b", "cn_max_1m2b", "cn_min_4m",
                          "cn_max_4m"]
    assert all(len(v) == 179 and all(isinstance(x, float) for x in v) for v in data.values())
    np.testing.assert_allclose(s.fsmin_1m2b, 9.5, rtol=1e-9)
    assert np.all(s.fsmin_4m <= s.fsmin_1m2b + 1e-9)
    assert np.all(s.cn_min_1m2b >= 1.0) and np.all(s.cn_max_4m >= 1.0)
    # 1m2b: C = a aᵀ / k3_net + b bᵀ / k_p with a·b = cos theta2, so cn is symmetric about 90 deg.
    np.testing.assert_allclose(s.cn_min_1m2b, s.cn_min_1m2b[::-1], rtol=1e-9)
    # 4m with equal radii: Kj = k_p r² I, so its cn is cond(J Jᵀ) whatever the co-contraction.
    np.testing.assert_allclose(s.cn_min_4m, s.cn_max_4m, rtol=1e-9)
    i120 = 119
    assert s.cn_min_4m[i120] == pytest.approx(3.0, rel=1e-9)  # J Jᵀ eigenvalues 1.5 and 0.5 at 120 deg


@pytest.mark.parametrize("arrangement", ["pair", "resultant"])
@pytest.mark.parametrize("level", ["min", "max"])
def test_isotropy_crossings_match_the_closed_form(p: ArmParams, arrangement: Arrangement, level: Level) -> None:
    q = replace(p, sea_arrangement=arrangement)
    cmp = compare_isotropy(q, level)
    f_cc = q.f_cc_min if level == "min" else q.f_cc_max
    expected = _crossing_deg(q, f_cc)
    if expected is None:
        assert cmp.crossings_deg == () and cmp.lower_1m2b_deg == ()
        assert not cmp.agrees_with_paper
    else:
        assert len(cmp.crossings_deg) == 1
        assert cmp.crossings_deg[0] == pytest.approx(expected, abs=1e-6)
        assert cmp.lower_1m2b_deg == ((1.0, cmp.crossings_deg[0]),)
        assert cmp.agrees_with_paper


def test_table_2_isotropy_ranges_of_the_preset(p: ArmParams) -> None:
    """With two SEA springs of k3 (the preset), Table II holds over the whole sweep with these borders.

    1m2b is more isotropic for theta2 < 114.76 deg at the minimum stiffness (5 N) and for theta2 < 65.73 deg
    at the maximum (100 N); 4m above. At the paper's poses (30 and 150 deg) both relations hold.
    """
    s = sweep_theta2(p)
    c_min = compare_isotropy(p, "min").crossings_deg[0]
    c_max = compare_isotropy(p, "max").crossings_deg[0]
    assert c_min == pytest.approx(114.76, abs=0.01)
    assert c_max == pytest.approx(65.73, abs=0.01)
    t2 = s.theta2_deg
    assert np.all(s.cn_min_1m2b[t2 < c_min] < s.cn_min_4m[t2 < c_min])
    assert np.all(s.cn_min_1m2b[t2 > c_min] > s.cn_min_4m[t2 > c_min])
    assert np.all(s.cn_max_1m2b[t2 < c_max] < s.cn_max_4m[t2 < c_max])
    assert np.all(s.cn_max_1m2b[t2 > c_max] > s.cn_max_4m[t2 > c_max])
    for deg, one_m_two_b_lower in ((30, True), (150, False)):
        i = deg - 1
        assert bool(s.cn_min_1m2b[i] < s.cn_min_4m[i]) is one_m_two_b_lower
        assert bool(s.cn_max_1m2b[i] < s.cn_max_4m[i]) is one_m_two_b_lower


def test_with_k3_as_one_resultant_spring_table_2_holds_only_at_minimum_stiffness(p: ArmParams) -> None:
    q = replace(p, sea_arrangement="resultant")
    assert compare_isotropy(q, "min").crossings_deg[0] == pytest.approx(_crossing_deg(q, 5.0), abs=1e-6)
    s = sweep_theta2(q)
    assert np.all(s.cn_max_1m2b > s.cn_max_4m)  # 4m is the more isotropic everywhere at 100 N


def test_paper_checks_pass_for_the_preset_and_say_when_a_relation_fails(p: ArmParams) -> None:
    checks = paper_checks(p)
    assert len(checks) == 8 and all(c.passed for c in checks), [c for c in checks if not c.passed]
    numbers = [c for c in checks if c.rel_error is not None]
    assert [c.expected for c in numbers] == ["9.5", "10", "9.5"]
    failed = [c.quantity for c in paper_checks(replace(p, sea_arrangement="resultant")) if not c.passed]
    assert failed == ["Table II: maximum stiffness isotropy (cn at 100 N)"]
    own = replace(p, reported={})  # a parameter set of one's own: only the relations are checked
    assert len(paper_checks(own)) == 5


def test_cartesian_stiffness_and_condition_number(p: ArmParams) -> None:
    theta = np.radians([0.0, 90.0])
    K = equilibrium_stiffness(p, theta, "4m", 5.0)
    np.testing.assert_allclose(K, K.T)
    # K d is the restoring force: the work d·K d is positive in every direction.
    assert np.all(np.linalg.eigvalsh(K) > 0.0)
    J = np.array([[-1.0, -1.0], [1.0, 0.0]])
    np.testing.assert_allclose(cartesian_stiffness(np.eye(2), J), np.linalg.inv(J @ J.T), rtol=1e-12)
    assert condition_number(np.diag([3.0, 12.0])) == pytest.approx(4.0)
    assert condition_number(np.eye(2)) == 1.0
    with pytest.raises(ValueError, match="positive definite"):
        condition_number(np.diag([1.0, -1.0]))
    with pytest.raises(ValueError, match="symmetric"):
        condition_number([[1.0, 2.0], [0.0, 1.0]])
    with pytest.raises(ValueError, match="singular"):
        cartesian_stiffness(np.eye(2), [[1.0, 1.0], [1.0, 1.0]])
    with pytest.raises(ValueError, match="finite"):
        cartesian_stiffness([[math.nan, 0.0], [0.0, 1.0]], J)
    with pytest.raises(ValueError, match="2x2"):
        condition_number(np.eye(3))


def test_analysis_refuses_bad_input(p: ArmParams) -> None:
    with pytest.raises(ValueError, match="theta2_deg"):
        sweep_theta2(p, [10.0, math.nan])
    with pytest.raises(ValueError, match="singular"):
        sweep_theta2(p, [0.0])
    with pytest.raises(ValueError, match="level"):
        compare_isotropy(p, "mid")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="range_deg"):
        compare_isotropy(p, "min", range_deg=(0.0, 90.0))
