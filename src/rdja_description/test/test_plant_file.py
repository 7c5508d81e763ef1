"""Plant files: the shipped ``realistic`` plant (a few % off nagai2011, friction, gains, noise), a parameter set
as a plant file (ideal), and bad non-ideal sections refused naming the file and the field."""

from __future__ import annotations

import copy
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
import yaml

from rdja_description.params import ParameterError, config_path, load_rdja
from rdja_description.rdja.model import RdjaModel
from rdja_description.rdja.plant_file import Friction, NonIdeal, load_plant

REALISTIC = yaml.safe_load(config_path("realistic").read_text())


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


def _write(tmp_path: Path, edit: Callable[[dict[str, Any]], None]) -> Path:
    data = copy.deepcopy(REALISTIC)
    edit(data)
    path = tmp_path / "plant.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def _set(key: str, value: Any) -> Callable[[dict[str, Any]], None]:
    def edit(data: dict[str, Any]) -> None:
        *head, last = key.split(".")
        node = data
        for part in head:
            node = node[part]
        node[last] = value
    return edit


def _drop(key: str) -> Callable[[dict[str, Any]], None]:
    def edit(data: dict[str, Any]) -> None:
        *head, last = key.split(".")
        node = data
        for part in head:
            node = node[part]
        del node[last]
    return edit


@pytest.mark.parametrize(("edit", "needle"), [
    (_set("nonideal.friction.motor1.coulom", 0.005), "nonideal: friction.motor1.coulom: unknown key"),
    (_set("nonideal.friction.elbow", {"coulomb": 0.1}), "nonideal: friction.elbow: unknown key"),
    (_set("nonideal.torque_gains", [1.0, 1.0]), "nonideal: torque_gains: unknown key"),
    (_set("nonideal.friction.motor2.static", 0.001), "friction.motor2.static: the breakaway 0.001 N m must be "
                                                     "at least the Coulomb friction 0.005 N m"),
    (_drop("nonideal.friction.motor1.stribeck_velocity"), "friction.motor1.stribeck_velocity: missing"),
    (_set("nonideal.friction.motor1.coulomb", -0.001), "friction.motor1.coulomb: must be >= 0"),
    (_set("nonideal.friction.motor1.coulomb", 0.9), "friction.motor1.coulomb: must be <= 0.692"),
    (_set("nonideal.friction.output.viscous", "much"), "friction.output.viscous: must be a number"),
    (_set("nonideal.friction.output", 0.3), "friction.output: must map coulomb"),
    (_set("nonideal.friction", [0.1]), "nonideal: friction: must map motor1, motor2, output"),
    (_set("nonideal.torque_gain", [1.03]), "torque_gain: must be two numbers"),
    (_set("nonideal.torque_gain", [1.03, 2.0]), "torque_gain: each must be in [0.5, 1.5]"),
    (_set("nonideal.torque_gain", [1.03, float("nan")]), "torque_gain: each must be in [0.5, 1.5]"),
    (_set("nonideal.encoder_noise", [-0.5, 0.5]), "encoder_noise: each must be in [0, 100] counts RMS"),
    (_set("nonideal.seed", -1), "nonideal: seed: must be an integer >= 0"),
    (_set("nonideal", [1, 2]), "nonideal: must be a mapping"),
    (_set("springs.K", -1.0), "springs.K: must be > 0"),            # the parameter set's own checks
])
def test_a_bad_plant_file_is_refused_naming_the_file_and_the_field(tmp_path: Path,
                                                                   edit: Callable[[dict[str, Any]], None],
                                                                   needle: str) -> None:
    path = _write(tmp_path, edit)
    with pytest.raises(ParameterError) as err:
        load_plant(str(path))
    assert str(err.value).startswith(f"{path}: "), str(err.value)
    assert needle in str(err.value), str(err.value)


def test_every_effect_is_off_unless_given(tmp_path: Path) -> None:
    path = _write(tmp_path, _set("nonideal", {"friction": {"output": {"viscous": 0.01}}}))
    n = load_plant(str(path)).nonideal
    assert n.output_friction == Friction(viscous=0.01) and n.motor_friction == (Friction(), Friction())
    assert n.torque_gain == (1.0, 1.0) and n.encoder_noise == (0.0, 0.0) and not n.dry_friction
    with pytest.raises(ParameterError, match=r"absent\.yaml: no such plant file"):
        load_plant(str(tmp_path / "absent.yaml"))
    with pytest.raises(ParameterError, match=r"unknown plant 'nowhere'; presets: .*realistic"):
        load_plant("nowhere")
