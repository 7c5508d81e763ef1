"""The ROS-free lockstep loop of tests/rdja_loop_bench.py against the node graph's demo: on the default plant
(nagai2011, no non-ideal effect) it identifies what ``make demo`` does, Kd 50.161 N m/rad, zeta 0.69097,
M 0.011971 kg m² (docs/measurements, the calibration pages), so its figures on other plants stand for the
graph's."""

from __future__ import annotations

import pytest
from rdja_loop_bench import identify, sweep_loop

# Light (ROS-free, no clock): make test runs it beside the other system tests.
pytestmark = [pytest.mark.system, pytest.mark.background]


def test_the_plant_objects_loop_identifies_what_the_demo_through_the_graph_does() -> None:
    fit, frf, _ = identify(sweep_loop("nagai2011"))
    assert len(frf.w) == 10
    assert fit.Kd == pytest.approx(50.161, rel=1e-3)
    assert fit.zeta == pytest.approx(0.69097, rel=1e-3)
    inertia = fit.M
    assert inertia == pytest.approx(0.011971, rel=1e-3)
