"""Recorded peaks against the limits of eq. 44-47 of the nagai2011 joint."""

from __future__ import annotations

import numpy as np
import pytest

from rdja_control.validation.limits import check_limits
from rdja_description.params import load_rdja
from rdja_description.rdja.model import RdjaModel


@pytest.fixture(scope="module")
def model() -> RdjaModel:
    return RdjaModel.from_params(load_rdja("nagai2011"))


def test_limits_are_those_of_the_paper(model: RdjaModel) -> None:
    # eq. 44-47 with N = (60, 24), tau_mimax = 0.692 N m, qdot_mimax = 4.05e3 rad/s, 50 W, L_s / (2 R_k)
    assert list(model.N) == [60.0, 24.0]
    assert model.stroke == pytest.approx(0.0225 / (2 * 0.034))
    assert model.K_r == pytest.approx(2 * 0.034**2 * 1.92e5)


def test_peaks_sources_and_violations(model: RdjaModel) -> None:
    t = np.arange(0.0, 1.0, 1e-3)
    qd_A = np.column_stack([50.0 * np.sin(2 * np.pi * t), 200.0 * np.sin(2 * np.pi * t)])  # rad/s, actuator side
    q_A = np.column_stack([np.zeros_like(t), 0.1 * np.ones_like(t)])
    t_cmd = t + 0.4e-3  # commands arrive between the state samples
    tau_Am = np.column_stack([30.0 * np.cos(2 * np.pi * t_cmd), 20.0 * np.sin(2 * np.pi * t_cmd)])
    tau_A2k = -model.K_r * 0.2 * np.sin(2 * np.pi * 3 * t)
    checks, notes = check_limits(model, t_state=t, q_A=q_A, qd_A=qd_A, t_cmd=t_cmd, tau_Am=tau_Am,
                                 t_spring=t, tau_A2k=tau_A2k)
    assert notes == []
    by = {c.key: c for c in checks}
    assert [c.key for c in checks] == ["tau_m1", "tau_m2", "speed_m1", "speed_m2", "power_1", "power_2", "q_a2"]
    # motor torque = tau_Am / N (eq. 34-35): 30 / 60 = 0.5 N m holds, 20 / 24 = 0.83 N m exceeds 0.692
    assert by["tau_m1"].peak == pytest.approx(np.abs(tau_Am[:, 0]).max() / 60.0) and by["tau_m1"].ok
    assert by["tau_m2"].peak == pytest.approx(np.abs(tau_Am[:, 1]).max() / 24.0) and not by["tau_m2"].ok
    assert by["tau_m2"].peak == pytest.approx(20.0 / 24.0, rel=1e-4)
    assert by["tau_m2"].limit == pytest.approx(0.692)
    # motor speed = N q_A' (eq. 34): 3000 rad/s holds, 4800 exceeds 4050
    assert by["speed_m1"].peak == pytest.approx(60 * 50.0) and by["speed_m1"].ok
    assert by["speed_m2"].peak == pytest.approx(24 * 200.0) and not by["speed_m2"].ok
    assert by["speed_m2"].t_peak == pytest.approx(0.25, abs=1e-3)
    # power: the command in force at each state sample (the one 0.6 ms older), times the velocity
    # (motoring only: a braking torque is bounded by the torque limit alone, rdja_description.rdja.limits)
    held = np.vstack([np.zeros(2), tau_Am[:-1]])
    expected = np.maximum(held * qd_A, 0.0)[1:].max(axis=0)
    assert by["power_1"].peak == pytest.approx(expected[0])
    assert by["power_2"].peak == pytest.approx(expected[1])
    assert by["power_2"].peak > 50.0 and not by["power_2"].ok
    assert by["q_a2"].peak == pytest.approx(0.2, rel=1e-4) and by["q_a2"].ok
    assert "eq. 39" in by["q_a2"].source


def test_braking_power_is_not_held_against_the_power_limit(model: RdjaModel) -> None:
    """Braking at 0.5 N m of motor torque and 3000 rad/s absorbs 1500 W: within eq. 46, and eq. 47 bounds
    the motoring power only, here 0.5 x 100 = 50 W at the limit."""
    t = np.arange(4, dtype=np.float64) * 1e-3
    qd_A = np.column_stack([np.array([50.0, 50.0, -100.0 / 60.0, 0.0]), np.zeros(4)])   # rad/s, actuator 1
    tau_A = np.column_stack([-0.5 * 60.0 * np.ones(4), np.zeros(4)])                    # N m, actuator side
    checks, _ = check_limits(model, t_state=t, qd_A=qd_A, tau_A=tau_A)
    by = {c.key: c for c in checks}
    assert by["power_1"].peak == pytest.approx(50.0) and by["power_1"].ok
    assert by["power_1"].t_peak == pytest.approx(2e-3)
    assert by["tau_m1"].ok and "motoring" in by["power_1"].source


def test_missing_data_is_said_not_checked(model: RdjaModel) -> None:
    checks, notes = check_limits(model)
    assert checks == []
    assert len(notes) == 3 and all("not checked" in n for n in notes)
    t = np.arange(10, dtype=np.float64) * 1e-3
    checks, notes = check_limits(model, t_state=t, q_A=np.full((10, 2), -0.4), tau_A=np.full((10, 2), 1.0))
    by = {c.key: c for c in checks}
    assert by["q_a2"].peak == pytest.approx(0.4) and not by["q_a2"].ok  # beyond the 0.331 rad stroke
    assert "actuator_states effort" in by["tau_m1"].source
    assert any("speed" in n for n in notes)
