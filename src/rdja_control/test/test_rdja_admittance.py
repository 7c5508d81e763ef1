"""Admittances and impedances of eq. 51-52 against the plant of eq. 40-41 closed by the law of eq. 42."""

from __future__ import annotations

import numpy as np
import pytest

from rdja_control.rdja.admittance import admittances, second_order_admittance
from rdja_control.rdja.closed_loop import continuous_closed_loop
from rdja_control.rdja.impedance import ImpedanceGains, ImpedanceLaw
from rdja_control.rdja.sweep import sweep_excitation
from rdja_description.params import load_rdja
from rdja_description.rdja.model import RdjaModel

PARAMS = load_rdja()
MODEL = RdjaModel.from_params(PARAMS)
W = sweep_excitation(PARAMS.sweep)[0]


def _plant_response(model: RdjaModel, gains: ImpedanceGains, w: np.ndarray) -> dict[str, np.ndarray]:
    """q/tau_E, q1/tau_E, q2/tau_E of the closed-loop state-space model at s = j w."""
    A_cl, B_cl, _, _ = continuous_closed_loop(model, ImpedanceLaw(model, gains))
    J1, J2 = model.J1, model.J2
    X = np.array([np.linalg.solve(1j * wi * np.eye(4) - A_cl, B_cl) for wi in w])
    return {"Y": J1 * X[:, 0] + J2 * X[:, 1], "Y1": J1 * X[:, 0], "Y2": J2 * X[:, 1]}


@pytest.mark.parametrize("springs", [True, False])
@pytest.mark.parametrize("Kd", [50.0, 500.0])
def test_the_controlled_joint_has_the_admittances_of_eq_51(springs: bool, Kd: float) -> None:
    model = MODEL if springs else RdjaModel.from_params(PARAMS.with_design(springs=None))
    gains = ImpedanceGains.from_targets(model, Kd, 0.7, 0.7)
    ad = admittances(model, gains, W)
    plant = _plant_response(model, gains, W)
    for key in ("Y", "Y1", "Y2"):
        np.testing.assert_allclose(getattr(ad, key), plant[key], rtol=1e-7, err_msg=key)
    np.testing.assert_allclose(ad.Y2, ad.Y - ad.Y1, rtol=0, atol=0)  # eq. 51


def test_the_output_admittance_is_the_second_order_target_of_eq_1() -> None:
    gains = ImpedanceGains.from_targets(MODEL, 50.0, 0.7, 0.7)
    wn = gains.wn
    Y = second_order_admittance(gains.M_d, gains.D_d, gains.Kd, 1j * np.array([0.0, wn]))
    assert Y[0] == pytest.approx(1.0 / 50.0)
    assert abs(Y[1]) == pytest.approx(1.0 / (50.0 * 2 * 0.7), rel=1e-12)  # |Y(j w_n)| = 1 / (2 zeta Kd)


def test_at_low_frequency_actuator_2_is_the_spring_and_motor_2_needs_nothing() -> None:
    gains = ImpedanceGains.from_targets(MODEL, 50.0, 0.7, 0.7)
    ad = admittances(MODEL, gains, [1e-5, 1e-3])
    assert abs(ad.Y2[0] * MODEL.K2 - 1.0) < 1e-5   # 1/Kd - 1/K1d = 1/K2 (eq. 50)
    assert abs(ad.Z_A2[0] / MODEL.K_r - 1.0) < 1e-5  # J2² K2 = K_r
    np.testing.assert_allclose(ad.Z_A2k, MODEL.K_r)
    np.testing.assert_allclose(ad.Z_A2m2, ad.Z_A2 - ad.Z_A2k)    # eq. 52
    assert abs(ad.Z_A2m2[0]) < 1e-4 * MODEL.K_r
    assert abs(ad.Z_A2m2[1]) / abs(ad.Z_A2m2[0]) == pytest.approx(100.0, rel=1e-3)  # grows as w


def test_actuator_1_carries_the_slow_motion_and_actuator_2_the_fast() -> None:
    """What Fig. 6 (a) shows: |Y1| >> |Y2| at low frequency, |Y2| > |Y1| at high frequency, where both fall as
    1/w² and |Y2 / Y1| -> M1d / M_d - 1 (inertias only)."""
    gains = ImpedanceGains.from_targets(MODEL, 50.0, 0.7, 0.7)
    ad = admittances(MODEL, gains, [W[0], W[-1], 1e6])
    assert abs(ad.Y1[0]) > 10 * abs(ad.Y2[0])
    assert abs(ad.Y2[1]) > 2 * abs(ad.Y1[1])
    assert abs(ad.Y2[2] / ad.Y1[2]) == pytest.approx(gains.M1d / gains.M_d - 1.0, rel=1e-6)


def test_negative_frequencies_are_refused() -> None:
    gains = ImpedanceGains.from_targets(MODEL, 50.0, 0.7, 0.7)
    with pytest.raises(ValueError, match="frequencies"):
        admittances(MODEL, gains, [-1.0, 2.0])
