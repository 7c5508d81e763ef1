"""The torque-gain and friction compensation of a calibrated joint (rdja_control.rdja.compensation): the law,
its use in the controller and estimator steps, and the ``compensation`` section of a parameter set."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from rdja_control.rdja.compensation import CompensationLaw, compensation_of
from rdja_control.rdja.controller_step import Command, ImpedanceStep
from rdja_control.rdja.estimator_step import ActuatorSample, JointEstimate, RdjaEstimatorStep
from rdja_control.rdja.ramp import GainTargets
from rdja_description.config_reader import ParameterError
from rdja_description.params import config_path, load_rdja
from rdja_description.rdja.compensation import Compensation, load_compensation
from rdja_description.rdja.model import RdjaModel
from rdja_description.rdja.plant_file import Friction

MODEL = RdjaModel.from_params(load_rdja("nagai2011"))
MOTOR = Friction(coulomb=0.005, static=0.007, stribeck_velocity=10.0, viscous=1.5e-6)
OUTPUT = Friction(coulomb=0.05, static=0.07, stribeck_velocity=0.05, viscous=2e-3)
LAW = CompensationLaw(MODEL, Compensation(torque_gain=(1.03, 0.97), friction=(MOTOR, MOTOR, OUTPUT)))


def test_the_friction_at_speed_is_each_points_law_through_its_gear() -> None:
    """At 1 rad/s of actuator 1 (60 rad/s at motor 1, J1 rad/s at the output) and actuator 2 still: motor 1's
    Coulomb + Stribeck + viscous law times N1 plus J1 times the output's, on actuator 1; J2 times the output's
    on actuator 2 (motor 2 at rest in mid-period: no dry friction compensated)."""
    N1 = float(MODEL.N[0])
    w = N1 * 1.0
    motor1 = 0.005 + 0.002 * math.exp(-(w / 10.0) ** 2) + 1.5e-6 * w
    vo = MODEL.J1 * 1.0
    out = 0.05 + 0.02 * math.exp(-(vo / 0.05) ** 2) + 2e-3 * vo
    f1, f2 = LAW.friction(1.0, 0.0)
    assert f1 == pytest.approx(N1 * motor1 + MODEL.J1 * out, rel=1e-12)
    assert f2 == pytest.approx(MODEL.J2 * out, rel=1e-12)


def test_command_and_applied_are_inverse_and_the_sign_is_averaged_over_a_reversal() -> None:
    for v1, v2, dv1, dv2 in ((0.3, -0.02, 0.0, 0.0), (-2.0, 0.5, 0.1, -0.3), (0.0, 0.0, 0.0, 0.0)):
        c = LAW.command(1.2, -0.4, v1, v2, dv1, dv2)
        assert LAW.applied(*c, v1, v2, dv1, dv2) == pytest.approx((1.2, -0.4), abs=1e-12)
    # a period through zero speed that reverses within it: half the dry friction, as the sign's mean
    full = LAW.friction(0.5, 0.0)[0]
    reversing = LAW.friction(0.5, 0.0, 2.0, 0.0)[0]
    assert 0.0 < reversing < full


def test_the_controller_pays_the_friction_and_divides_by_the_gains() -> None:
    """With the compensation the controller's command is (tau_42 + F_A) / g of its command without it (limits
    off; the state at rest: no speed, the friction zero, only the gains remain)."""
    e = JointEstimate(stamp_ns=1_000_000, q=0.012, q1=0.01, q2=0.002, q_A2e=0.002 / MODEL.J2, q_dot=0.0,
                      q1_dot=0.0, q2_dot=0.0, q_A2_dot=0.0, tau_E=0.5, tau_1=0.0, tau_2=0.0,
                      tau_A2k=-MODEL.K_r * 0.002 / MODEL.J2)
    plain = ImpedanceStep(MODEL, GainTargets(200.0, 0.7, 0.7), limits=False).step(e)
    comp = ImpedanceStep(MODEL, GainTargets(200.0, 0.7, 0.7), limits=False, compensation=LAW).step(e)
    assert isinstance(plain, Command) and isinstance(comp, Command)
    np.testing.assert_allclose(comp.tau_Am, plain.tau_Am / np.array([1.03, 0.97]), rtol=1e-12)


def test_the_estimator_sees_the_net_torque() -> None:
    """The estimator with the compensation takes g tau - F_A as the motor torque: its estimate of a sample whose
    reported efforts are (net + F_A) / g is the plain estimator's of the net efforts."""
    v = (0.4, -0.1)
    net = (0.8, -0.3)
    reported = LAW.command(*net, *v, v[0], v[1])          # (the first interval: the speeds change from rest)
    samples = [ActuatorSample(t=1e-3, stamp_ns=1_000_000, q_A=np.array([0.01, 0.002]), q_A_dot=np.array(v),
                              tau_Am=np.array(t)) for t in (net, reported)]
    plain = RdjaEstimatorStep(MODEL).step(samples[0])
    comp = RdjaEstimatorStep(MODEL, compensation=LAW).step(samples[1])
    assert isinstance(plain, JointEstimate) and isinstance(comp, JointEstimate)
    assert comp.tau_E == pytest.approx(plain.tau_E, abs=1e-9)


def test_a_set_without_the_section_compensates_nothing_and_a_bad_section_is_refused(tmp_path: Path) -> None:
    assert not load_compensation("nagai2011").active and compensation_of(MODEL) is None
    assert not load_compensation("realistic").active      # a plant file's nonideal alone turns nothing on
    text = config_path("realistic").read_text()
    good = tmp_path / "calibrated.yaml"
    good.write_text(text + "compensation: {torque_gain: true, friction: true}\n")
    comp = load_compensation(str(good))
    assert comp.active and comp.torque_gain == (1.03, 0.97) and comp.friction[2] == OUTPUT
    bad = tmp_path / "bad.yaml"
    bad.write_text(text + "compensation: {friction: yes please}\n")
    with pytest.raises(ParameterError, match="friction"):
        load_compensation(str(bad))
    bare = tmp_path / "bare.yaml"
    bare.write_text(config_path("nagai2011").read_text() + "compensation: {friction: true}\n")
    with pytest.raises(ParameterError, match="no nonideal"):
        load_compensation(str(bare))
