"""The design problem: springs sized by eq. 48-49, the vectorised candidate evaluation against the single-design
sweep, and the search on a coarse grid that holds the paper's design."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from rdja_control.rdja.design import (
    DesignGrid,
    design_params,
    design_springs,
    evaluate_candidates,
    evaluate_design,
    search_designs,
)
from rdja_control.rdja.sweep import PEAK_KEYS
from rdja_description.params import ParameterError, load_rdja
from rdja_description.rdja.model import RdjaModel

PARAMS = load_rdja()
# a coarse grid through the paper's design (alpha = 2/3, N1 = 60, N2 = 24)
GRID = DesignGrid(alpha=np.array([0.3, 0.5, 2.0 / 3.0, 0.8, 0.9]),
                  N1=np.array([8.0, 12.0, 20.0, 30.0, 60.0, 120.0]),
                  N2=np.array([1.5, 3.0, 6.0, 12.0, 24.0, 48.0]))


@pytest.mark.parametrize("alpha", [0.3, 2.0 / 3.0, 0.9])
def test_springs_are_sized_for_K2_of_twice_Kd_max(alpha: float) -> None:
    pack = design_springs(PARAMS, alpha)
    model = RdjaModel.from_params(PARAMS.with_design(alpha=alpha, springs=pack))
    assert pytest.approx(2.0 * PARAMS.Kd_max, rel=1e-12) == model.K2
    assert pack.count == PARAMS.springs.count and pack.R_k == PARAMS.springs.R_k  # type: ignore[union-attr]
    assert model.stroke == pytest.approx(PARAMS.springs.L_s / (2 * PARAMS.springs.R_k))  # type: ignore[union-attr]
    if alpha == 2.0 / 3.0:  # the paper's pair of 192 N/mm springs is this size to 0.12 %
        assert pytest.approx(192e3, rel=2e-3) == pack.K


@pytest.mark.parametrize("springs", [True, False])
def test_vectorised_candidates_equal_the_single_design_sweep(springs: bool) -> None:
    alphas, n1s, n2s = [2.0 / 3.0, 0.8, 0.45], [60.0, 20.0, 150.0], [24.0, 5.0, 80.0]
    got = evaluate_candidates(PARAMS, alphas, n1s, n2s, springs=springs)
    for i, (a, n1, n2) in enumerate(zip(alphas, n1s, n2s, strict=True)):
        ev = evaluate_design(design_params(PARAMS, alpha=a, N1=n1, N2=n2, springs="resize" if springs else "none"))
        assert got["M"][i] == pytest.approx(ev.model.M, rel=1e-12)
        assert got["M1d"][i] == pytest.approx(ev.model.M1_tilde, rel=1e-12)
        for key in PEAK_KEYS:
            assert got[key][i] == pytest.approx(ev.peaks.as_dict()[key], rel=1e-9, abs=1e-15), key
        assert bool(got["feasible"][i]) is ev.feasible


def test_search_finds_the_least_inertia_feasible_design() -> None:
    s = search_designs(PARAMS, GRID)
    assert s.n_candidates == 5 * 6 * 6 and 0 < s.n_feasible < s.n_candidates
    assert s.best is not None and s.best.feasible
    best_M = s.best.model.M
    assert np.all(s.M[s.feasible] >= best_M * (1 - 1e-12))  # no feasible candidate is lighter
    assert best_M == pytest.approx(s.M[s.feasible].min(), rel=1e-12)
    # the objective: w_n at Kd_max = sqrt(Kd_max / M)
    assert s.best.wn_max == pytest.approx(math.sqrt(PARAMS.Kd_max / best_M))
    # the paper's design is on the grid and feasible, so the best is at least as good
    ref = s.reference
    assert ref.feasible and ref.params.alpha == PARAMS.alpha
    assert s.feasible[2, 4, 4]
    assert s.improvement >= 0.0
    assert s.best.wn_max >= ref.wn_max
    assert s.wn_max_per_alpha.shape == (5,)
    assert np.nanmax(s.wn_max_per_alpha) == pytest.approx(s.best.wn_max, rel=1e-12)


def test_springs_widen_the_feasible_set() -> None:
    """Without the springs the paper's design is infeasible and no design on the grid is as light."""
    with_springs = search_designs(PARAMS, GRID)
    without = search_designs(PARAMS, GRID, springs=False)
    assert not without.feasible[2, 4, 4]
    assert not without.reference.feasible
    assert without.n_feasible < with_springs.n_feasible
    assert without.best is not None and with_springs.best is not None
    assert without.best.wn_max < with_springs.best.wn_max


def test_the_stiffer_sweep_is_easier_on_the_motors() -> None:
    """The paper sweeps at Kd_min because the required torques are largest there."""
    soft = evaluate_design(PARAMS)
    stiff = evaluate_design(PARAMS, Kd=PARAMS.Kd_max)
    assert stiff.peaks.tau_m2 < soft.peaks.tau_m2 and stiff.peaks.speed_m1 < soft.peaks.speed_m1


@pytest.mark.parametrize("alpha", [0.0, 1.0])
def test_a_design_with_singular_J_tilde_is_refused(alpha: float) -> None:
    with pytest.raises(ParameterError, match=r"alpha: .* singular"):
        design_params(PARAMS, alpha=alpha)
    with pytest.raises(ValueError, match="alpha"):
        evaluate_candidates(PARAMS, [alpha], [60.0], [24.0])


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"alpha": float("nan")}, "alpha must be finite"),
    ({"N1": 0.0}, "N1: gear ratio must be >= 1"),
    ({"N2": float("inf")}, "N2 must be finite"),
])
def test_invalid_design_values_are_refused(kwargs: dict[str, Any], match: str) -> None:
    with pytest.raises(ValueError, match=match):
        design_params(PARAMS, **kwargs)


def test_bad_grids_and_candidates_are_refused() -> None:
    with pytest.raises(ValueError, match=r"alpha must lie in \(0, 1\)"):
        DesignGrid(alpha=np.array([0.5, 1.0]), N1=np.array([10.0]), N2=np.array([10.0]))
    with pytest.raises(ValueError, match=">= 1"):
        DesignGrid(alpha=np.array([0.5]), N1=np.array([0.5]), N2=np.array([10.0]))
    with pytest.raises(ValueError, match="equal lengths"):
        evaluate_candidates(PARAMS, [0.5, 0.6], [10.0], [10.0])
    with pytest.raises(ValueError, match="Kd must be in"):
        evaluate_candidates(PARAMS, [0.5], [10.0], [10.0], Kd=1500.0)
    with pytest.raises(ValueError, match="no spring pack"):
        search_designs(PARAMS.with_design(springs=None), GRID)


def test_the_default_grid_holds_a_million_designs() -> None:
    grid = DesignGrid.regular()
    assert grid.size == 1_000_000
    assert grid.alpha.min() > 0.0 and grid.alpha.max() < 1.0 and grid.N1.min() >= 1.0 and grid.N2.min() >= 1.0
