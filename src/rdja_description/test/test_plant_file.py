"""Plant files: the shipped ``realistic`` plant (a few % off nagai2011, friction, gains, noise), a parameter set
as a plant file (ideal), and bad non-ideal sections refused naming the file and the field."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from rdja_description.params import ParameterError, config_path, load_rdja
from rdja_description.rdja.model import RdjaModel
from rdja_description.rdja.plant_file import Friction, NonIdeal, load_plant


def test_a_parameter_set_is_a_plant_file_without_flaws() -> None:
    plant = load_plant("nagai2011")
    assert plant.params == load_rdja("nagai2011") and plant.nonideal == NonIdeal() and plant.nonideal.ideal
    assert plant.nonideal.describe() == "none" and not plant.nonideal.dry_friction


def test_the_realistic_plant_is_a_few_percent_off_the_model_with_friction_gains_and_noise() -> None:
    plant = load_plant("realistic")
    real, nominal = RdjaModel.from_params(plant.params), RdjaModel.from_params(load_rdja("nagai2011"))
    assert plant.name == "realistic"
    assert (real.alpha, real.N.tolist()) == (nominal.alpha, nominal.N.tolist())     # the same design
    assert real.K_r / nominal.K_r - 1.0 == pytest.approx(0.0365, abs=1e-3)         # the springs stiffer
    assert pytest.approx(0.051, abs=1e-3) == real.params.M_A1 / nominal.params.M_A1 - 1.0
    assert pytest.approx(0.048, abs=1e-3) == real.params.M_A2 / nominal.params.M_A2 - 1.0
    assert pytest.approx(0.033, abs=1e-3) == real.M / nominal.M - 1.0               # eq. 15
    n = plant.nonideal
    rated = 0.346                                # N m, the drives' rated torque (hardware nagai2011)
    for f in n.motor_friction:                   # 1-3 % of the rated torque
        assert 0.01 <= f.coulomb / rated <= 0.03 and 0.01 <= f.static / rated <= 0.03
        assert f.static > f.coulomb and f.stribeck_velocity > 0.0 and f.viscous > 0.0
    assert n.output_friction.coulomb == 0.05 and n.torque_gain == (1.03, 0.97)
    assert n.encoder_noise == (0.5, 0.5) and n.seed == 2011 and n.dry_friction and not n.ideal


def test_the_stribeck_curve_falls_from_the_breakaway_to_the_coulomb_friction() -> None:
    f = Friction(coulomb=0.005, static=0.007, stribeck_velocity=10.0, viscous=1e-6)
    assert f.dry_torque(0.0) == 0.007 and f.dry_torque(-10.0) == pytest.approx(0.005 + 0.002 / math.e)
    assert f.dry_torque(100.0) == pytest.approx(0.005, abs=1e-12)
    geared = f.scaled(60.0)          # at the actuator through N = 60: torques x N, speeds / N, b x N^2
    assert (geared.coulomb, geared.static, geared.stribeck_velocity, geared.viscous) == pytest.approx(
        (0.3, 0.42, 10.0 / 60.0, 3.6e-3))
    assert geared.dry_torque(10.0 / 60.0) == pytest.approx(60.0 * f.dry_torque(10.0))
    assert Friction(coulomb=0.2).dry_torque(0.0) == 0.2 and not Friction(viscous=1.0).dry


TEXT = config_path("realistic").read_text()


@pytest.mark.parametrize(("old", "new", "needle"), [
    ("motor1: {coulomb:", "motor1: {coulom:", "nonideal: friction.motor1.coulom: unknown key"),
    ("    output: {", "    elbow: {coulomb: 0.1}\n    output: {", "nonideal: friction.elbow: unknown key"),
    ("torque_gain:", "torque_gains:", "nonideal: torque_gains: unknown key"),
    ("motor2: {coulomb: 0.005, static: 0.007", "motor2: {coulomb: 0.005, static: 0.001",
     "friction.motor2.static: the breakaway 0.001 N m must be at least the Coulomb friction 0.005 N m"),
    ("motor1: {coulomb: 0.005, static: 0.007, stribeck_velocity: 10.0,", "motor1: {coulomb: 0.005, static: 0.007,",
     "friction.motor1.stribeck_velocity: missing"),
    ("motor1: {coulomb: 0.005", "motor1: {coulomb: -0.001", "friction.motor1.coulomb: must be >= 0"),
    ("motor1: {coulomb: 0.005", "motor1: {coulomb: 0.9", "friction.motor1.coulomb: must be <= 0.692"),
    ("viscous: 2.0e-3}", "viscous: much}", "friction.output.viscous: must be a number"),
    ("    output: {coulomb: 0.05, static: 0.07, stribeck_velocity: 0.05, viscous: 2.0e-3}", "    output: 0.3",
     "friction.output: must map coulomb"),
    ("torque_gain: [1.03, 0.97]", "torque_gain: [1.03]", "torque_gain: must be two numbers"),
    ("torque_gain: [1.03, 0.97]", "torque_gain: [1.03, 2.0]", "torque_gain: each must be in [0.5, 1.5]"),
    ("torque_gain: [1.03, 0.97]", "torque_gain: [1.03, .nan]", "torque_gain: each must be in [0.5, 1.5]"),
    ("encoder_noise: [0.5, 0.5]", "encoder_noise: [-0.5, 0.5]", "encoder_noise: each must be in [0, 100] counts RMS"),
    ("seed: 2011", "seed: -1", "nonideal: seed: must be an integer >= 0"),
    ("  K: 1.99e5", "  K: -1.0", "springs.K: must be > 0"),                 # the parameter set's own checks
])
def test_a_bad_plant_file_is_refused_naming_the_file_and_the_field(tmp_path: Path, old: str, new: str,
                                                                   needle: str) -> None:
    assert TEXT.count(old) == 1, old
    path = tmp_path / "plant.yaml"
    path.write_text(TEXT.replace(old, new))
    with pytest.raises(ParameterError) as err:
        load_plant(str(path))
    assert str(err.value).startswith(f"{path}: "), str(err.value)
    assert needle in str(err.value), str(err.value)


def test_a_nonideal_section_that_is_not_a_mapping_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "plant.yaml"
    path.write_text(TEXT[:TEXT.index("nonideal:")] + "nonideal: [1, 2]\n")
    with pytest.raises(ParameterError, match=r"plant\.yaml: nonideal: must be a mapping"):
        load_plant(str(path))
    path.write_text(TEXT[:TEXT.index("nonideal:")] + "nonideal:\n  friction: [0.1]\n")
    with pytest.raises(ParameterError, match="nonideal: friction: must map motor1, motor2, output"):
        load_plant(str(path))


def test_every_effect_is_off_unless_given(tmp_path: Path) -> None:
    path = tmp_path / "plant.yaml"
    path.write_text(TEXT[:TEXT.index("nonideal:")] + "nonideal:\n  friction:\n    output: {viscous: 0.01}\n")
    n = load_plant(str(path)).nonideal
    assert n.output_friction == Friction(viscous=0.01) and n.motor_friction == (Friction(), Friction())
    assert n.torque_gain == (1.0, 1.0) and n.encoder_noise == (0.0, 0.0) and not n.dry_friction
    with pytest.raises(ParameterError, match=r"absent\.yaml: no such plant file"):
        load_plant(str(tmp_path / "absent.yaml"))
    with pytest.raises(ParameterError, match=r"unknown plant 'nowhere'; presets: .*realistic"):
        load_plant("nowhere")
