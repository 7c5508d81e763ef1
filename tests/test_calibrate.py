"""rdja-calibrate fit on real rosbag2 bags of the calibration experiment run on the simulated plant objects
(ROS-free, :mod:`rdja_calibration_bench`): what it recovers of a plant that is not the model, the parameter
set it writes, and its errors (a missing topic, an excitation too poor for a parameter, no scale)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from rdja_calibration_bench import write_calibration_bag

from rdja_control.calibration.data import CalibrationData, DataError, read_calibration_bag
from rdja_control.calibration.experiment import ExcitationPlan, plan_experiment
from rdja_control.calibration.fit import ExcitationError, FitOptions, fit_record
from rdja_control.calibration.identified import Identification
from rdja_control.tools.calibrate import main
from rdja_description.params import load_rdja
from rdja_description.rdja.compensation import load_compensation
from rdja_description.rdja.model import RdjaModel
from rdja_description.rdja.plant_file import load_plant

# Light (ROS-free fits of bags, no ROS graph, no clock): make test runs it beside the other system tests.
pytestmark = [pytest.mark.system, pytest.mark.background]

NOMINAL = RdjaModel.from_params(load_rdja("nagai2011"))
#: The short experiment of the tests (27 s of the joint's time).
SCALE = 0.3


@pytest.fixture(scope="module")
def realistic_bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    bag = tmp_path_factory.mktemp("calibration") / "realistic"
    write_calibration_bag(bag, plan_experiment(NOMINAL, SCALE), "realistic")
    return bag


def _truth(plant: str) -> dict[str, float]:
    """The plant file's values under the names of Identification.estimates."""
    pf = load_plant(plant)
    m = RdjaModel.from_params(pf.params)
    ni = pf.nonideal
    out = {"K_r": m.K_r, "K": pf.params.springs.K if pf.params.springs else 0.0, "M_A1": pf.params.M_A1,
           "M_A2": pf.params.M_A2, "M_J0": pf.params.M_J0, "M": m.M, "g1": ni.torque_gain[0], "g2": ni.torque_gain[1]}
    for point, f in zip(("motor1", "motor2", "output"), (*ni.motor_friction, ni.output_friction), strict=True):
        out.update({f"{point}.coulomb": f.coulomb, f"{point}.static": f.static,
                    f"{point}.stribeck_velocity": f.stribeck_velocity, f"{point}.viscous": f.viscous})
    return out


def test_fit_recovers_every_spring_inertia_gain_and_friction_of_the_realistic_plant(realistic_bag: Path) -> None:
    data = read_calibration_bag(realistic_bag)
    ident = Identification(fit_record(data, NOMINAL), NOMINAL, str(realistic_bag))
    truth = _truth("realistic")
    for name in ("K_r", "K", "M_A1", "M_A2", "M_J0", "M", "g1", "g2"):
        e = ident.estimates[name]
        assert e.value == pytest.approx(truth[name], rel=0.01), name      # the Done-when asks 3 %
        assert e.ci < 0.01 * abs(e.value), name
        # the nominal values are 3-5 % off: the fit is not the nominal set's
        assert e.nominal is not None
        assert abs(e.nominal / truth[name] - 1.0) > 0.025 if name not in ("M_J0",) else True
    for name in ("motor1.coulomb", "motor1.static", "motor2.coulomb", "motor2.static", "output.coulomb",
                 "motor1.viscous", "motor1.stribeck_velocity", "motor2.stribeck_velocity"):
        assert ident.value(name) == pytest.approx(truth[name], rel=0.15), name
    for name in ("output.static", "output.viscous", "output.stribeck_velocity"):
        # the least observable in the short experiment (the full one: docs/measurements): the truth inside
        # 1.5 times the 95 % interval (a statistical check; 3 in 1000 outside it by chance)
        e = ident.estimates[name]
        assert abs(e.value - truth[name]) <= 1.5 * e.ci, (name, e.value, e.ci, truth[name])
        assert e.ci < 0.5 * e.value, name
    # motor 2's viscous friction, 1.5e-6 N m s/rad: at the 14 rad/s the driver lets actuator 2 reach, 5 mN m at
    # the motor shaft, 1.5 % of its rated torque; in the short experiment determined within about half
    b2 = ident.estimates["motor2.viscous"]
    assert 0.5 * truth["motor2.viscous"] < b2.value < 1.5 * truth["motor2.viscous"] and b2.ci < b2.value
    # the residual is the encoders' quantisation through the windows, a fraction of a percent of the torques
    assert max(ident.fit.residual_share) < 0.01
    assert ident.value("spring_zero") == pytest.approx(0.0, abs=2e-5)   # the floor of the counts: -0.5 count


def test_motor2_viscous_friction_within_its_bound_and_the_strides_windows(realistic_bag: Path) -> None:
    """Motor 2's viscous friction, the weakest friction term (N2² b2 q_A2' = 12 mN m on actuator 2 at 14 rad/s
    beside its Coulomb friction's 120 mN m), within the 15 % the calibration promises even in the short
    experiment: the breakaway's share taken over each window's intervals (not at its mean speed) and a window at
    every sample (not every m-th) took it from -38 % (± 59 %) to within a few %."""
    data = read_calibration_bag(realistic_bag)
    truth = _truth("realistic")
    ident = Identification(fit_record(data, NOMINAL), NOMINAL, str(realistic_bag))
    b2 = ident.estimates["motor2.viscous"]
    assert b2.value == pytest.approx(truth["motor2.viscous"], rel=0.15)
    assert b2.ci < 0.3 * b2.value
    assert ident.value("output.viscous") == pytest.approx(truth["output.viscous"], rel=0.1)
    # every m-th window alone (the windows of the stride m = 4) is the poorer estimate of it
    sparse = Identification(fit_record(data, NOMINAL, FitOptions(stride=4)), NOMINAL, "sparse").estimates
    assert sparse["motor2.viscous"].ci > 1.3 * b2.ci


def _unloaded(bag: Path) -> CalibrationData:
    """The record of ``bag`` up to its loaded phase, without the load topic: nothing gives the scale."""
    data = read_calibration_bag(bag)
    keep = data.t - data.t[0] < plan_experiment(NOMINAL, SCALE).starts[-1]
    return CalibrationData(t=data.t[keep], q_A=data.q_A[keep], effort=data.effort[keep],
                           load=np.zeros(int(np.count_nonzero(keep))), period=data.period, source="unloaded",
                           commands=data.commands, followed=None if data.followed is None else data.followed[keep])


def test_without_a_load_the_spring_is_the_reference_and_the_ratios_stay(realistic_bag: Path) -> None:
    """Scaled together, M_A, K_r, G and F give the same motion: with K_r taken as known, the gains and inertias
    come out relative to it (g2 / K_r is the plant's), and K_r is not identified."""
    data = _unloaded(realistic_bag)
    assert not data.has_load
    fit = fit_record(data, NOMINAL)           # auto: no load, the spring
    assert fit.reference == "spring"
    truth = _truth("realistic")
    assert fit.values["K_r"] == NOMINAL.K_r and fit.std["K_r"] == 0.0
    assert fit.values["g2"] / fit.values["K_r"] == pytest.approx(truth["g2"] / truth["K_r"], rel=0.005)
    assert fit.values["g1"] / fit.values["M_A11"] == pytest.approx(
        truth["g1"] / float(RdjaModel.from_params(load_plant("realistic").params).M_A[0, 0]), rel=0.005)
    ident = Identification(fit, NOMINAL, "bag")
    assert not ident.estimates["K_r"].identified and "reference" in ident.estimates["K_r"].note


def test_fit_writes_a_parameter_set_the_nodes_load(realistic_bag: Path, tmp_path: Path,
                                                    capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "cal" / "calibrated.yaml"
    assert main(["fit", str(realistic_bag), "--json", "--write", str(out)]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["written"]["parameter_set"] == str(out) and (tmp_path / "cal" / "calibrated_bench.urdf").is_file()
    params = load_rdja(str(out))
    p = doc["parameters"]
    assert p["M_A1"]["value"] == pytest.approx(params.M_A1, rel=1e-9)
    assert p["M_J0"]["value"] == pytest.approx(params.M_J0, rel=1e-9)
    assert RdjaModel.from_params(params).K_r == pytest.approx(p["K_r"]["value"], rel=1e-9)
    comp = load_compensation(str(out))
    assert comp.active and comp.torque_gain == pytest.approx((p["g1"]["value"], p["g2"]["value"]))
    assert comp.friction[0].coulomb == pytest.approx(p["motor1.coulomb"]["value"])
    plant = load_plant(str(out))             # also a plant file: the identified bench, simulated
    assert plant.nonideal.torque_gain == comp.torque_gain
    text = out.read_text()
    assert str(realistic_bag) in text and "± " in text and "nominal" in text      # provenance in comments


def test_a_bag_without_the_commands_is_refused_naming_the_topic(tmp_path: Path,
                                                                capsys: pytest.CaptureFixture[str]) -> None:
    plan = ExcitationPlan(NOMINAL, plan_experiment(NOMINAL, 0.1).phases[:2])
    bag = tmp_path / "no_commands"
    write_calibration_bag(bag, plan, "realistic", commands=False)
    assert main(["fit", str(bag)]) == 2
    err = capsys.readouterr().err
    assert "no /rdja/actuator_commands" in err and "/rdja/actuator_states" in err
    with pytest.raises(DataError, match="no /left/rdja/actuator_states"):
        read_calibration_bag(bag, namespace="/left")


def test_an_excitation_without_slow_motion_or_load_names_what_it_cannot_determine(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """Only the multisine (no constant speeds, no resonance, no load): the breakaway of every friction point
    and the viscous friction of motor 2 are left undetermined, and the error says which and why."""
    plan = ExcitationPlan(NOMINAL, plan_experiment(NOMINAL, 0.4).phases[:2])
    bag = tmp_path / "multisine"
    write_calibration_bag(bag, plan, "realistic", load=False)
    data = read_calibration_bag(bag)
    with pytest.raises(ExcitationError) as info:
        fit_record(data, NOMINAL)
    problems = info.value.problems
    assert problems and all(k not in problems for k in ("M_A11", "M_A12", "M_A22", "g1", "g2"))
    assert any("interval" in why or "explained" in why for why in problems.values())
    assert main(["fit", str(bag)]) == 2
    err = capsys.readouterr().err
    assert "too poor for" in err and next(iter(problems)) in err
    with pytest.raises(ExcitationError, match="no known output load"):
        fit_record(data, NOMINAL, FitOptions(reference="load"))


def test_samples_where_the_drives_do_not_follow_the_commands_are_left_out(tmp_path: Path) -> None:
    """Drives that apply other torques than commanded (a stop's hold, a composed driver's own controller) in the
    last 40 %: those samples are marked, the fit uses the others alone; with none that follow the bag is
    refused."""
    plan = ExcitationPlan(NOMINAL, plan_experiment(NOMINAL, 0.4).phases[:2])
    half = 0.6 * plan.duration
    bag = tmp_path / "half"
    write_calibration_bag(bag, plan, "realistic", load=False,
                          applied=lambda t, tau: tau if t < half else (0.5 * tau[0] - 0.3, 0.5 * tau[1] + 0.2))
    data = read_calibration_bag(bag)
    assert data.followed is not None
    n = int(0.6 * len(data.followed))
    assert data.followed[2 : n - 10].all() and not data.followed[n + 10:].any()   # (2: the first commands)
    fit = fit_record(data, NOMINAL, FitOptions(reference="spring", check=False))
    truth = _truth("realistic")
    assert fit.values["g2"] / fit.values["K_r"] == pytest.approx(truth["g2"] / truth["K_r"], rel=0.01)
    never = tmp_path / "never"
    write_calibration_bag(never, plan, "realistic", load=False, applied=lambda t, tau: (0.5 * tau[0], 0.5 * tau[1]))
    with pytest.raises(DataError, match="did not follow"):
        read_calibration_bag(never)
