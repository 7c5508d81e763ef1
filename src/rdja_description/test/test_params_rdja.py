"""The RDJ-DA parameter set: the nagai2011 preset, its motor + gearhead and spring models, and bad YAML files
that must fail naming the file and the field."""

from __future__ import annotations

import copy
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

from rdja_description.params import ParameterError, config_path, load_rdja, preset_names, urdf_path

BASE = yaml.safe_load(config_path("nagai2011").read_text())


def test_the_preset_is_the_papers_design() -> None:
    p = load_rdja()
    assert "nagai2011" in preset_names()
    assert (p.name, p.alpha, p.beta, p.N1, p.N2) == ("nagai2011", pytest.approx(2 / 3), 1.0, 60.0, 24.0)
    assert (p.r1, p.r2) == (pytest.approx(0.5), pytest.approx(1.0))  # alpha = r2 / (r1 + r2), eq. 33
    assert p.M_J0 == 1.0e-2 and p.M_I0 == 9.58e-5
    assert p.motor1 == p.motor2  # two identical 50 W motors
    assert (p.motor1.tau_max, p.motor1.speed_max, p.motor1.power_max) == (0.692, 4050.0, 50.0)
    assert p.springs is not None and p.springs.K_r == pytest.approx(2 * 0.034**2 * 192e3)  # eq. 39
    assert p.springs.stroke == pytest.approx(0.0225 / 0.068)                              # eq. 44
    assert p.sweep.i_first == 1 and p.sweep.i_last == 53
    assert set(p.reported) >= {"gamma", "M1", "M2", "M", "K2", "K1d_min", "wn_min", "wn_max", "wn1_min", "wn1_max"}


def test_motor_and_gearhead_model_gives_the_papers_actuator_inertias() -> None:
    """Three stages for N1 = 60 and two for N2 = 24 (section IV-B) at 6 per stage; M_A1 = 5.2e-3, M_A2 = 9.6e-4."""
    p = load_rdja()
    m = p.motor1
    np.testing.assert_array_equal(m.stages([1.0, 2.0, 6.0, 6.01, 24.0, 36.0, 60.0, 216.0, 217.0]),
                                  [0, 1, 1, 2, 2, 2, 3, 3, 4])
    assert pytest.approx(5.2e-3, rel=1e-6) == p.M_A1 and pytest.approx(9.6e-4, rel=1e-6) == p.M_A2
    N = np.array([1.0, 10.0, 60.0, 150.0])
    np.testing.assert_allclose(m.reflected_inertia(N), [float(m.reflected_inertia(n)) for n in N])
    np.testing.assert_allclose(m.reflected_inertia(N), N**2 * (m.J_rotor + m.stages(N) * m.J_stage))
    with pytest.raises(ValueError, match="gear ratio N must be finite and >= 1"):
        m.stages([0.5])


def test_with_design_keeps_the_bench_and_validates() -> None:
    p = load_rdja()
    q = p.with_design(alpha=0.8, N1=30.0, N2=12.0)
    assert (q.alpha, q.N1, q.N2, q.M_J0, q.springs) == (0.8, 30.0, 12.0, p.M_J0, p.springs)
    assert q.r1 + q.r2 == pytest.approx(p.r1 + p.r2)
    assert p.with_design(springs=None).springs is None
    with pytest.raises(ParameterError, match="N2: gear ratio must be >= 1"):
        p.with_design(N2=0.0)


def _write(tmp_path: Path, edit: Callable[[dict[str, Any]], None], urdf: str | None = None) -> Path:
    data = copy.deepcopy(BASE)
    edit(data)
    if urdf is not None:
        data["urdf"] = urdf
    path = tmp_path / "params.yaml"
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
    (_set("motor.J_rotor", -1.0e-6), "motor.J_rotor: must be > 0, got -1e-06"),
    (_set("motor.J_stage", -1.0e-9), "motor.J_stage: must be >= 0"),
    (_set("design.N1", 0), "design.N1: must be >= 1, got 0"),
    (_set("design.N2", 0.0), "design.N2: must be >= 1, got 0"),
    (_set("design.alpha", 1.0), "alpha: 1.0 makes J~ = [[J1, 0], [J1, J2]] singular"),
    (_set("design.alpha", 0.0), "alpha: 0.0 makes J~"),
    (_set("design.alpha", 0.5), "design.alpha: 0.5 disagrees with the URDF"),
    (_set("springs.K", -5.0), "springs.K: must be > 0"),
    (_set("springs.count", 0), "springs.count: must be an integer >= 1"),
    (_set("motor.tau_max", float("nan")), "motor.tau_max: must be finite"),
    (_set("impedance.Kd_min", "soft"), "impedance.Kd_min: must be a number, got 'soft'"),
    (_set("impedance.Kd_max", 10.0), "Kd_min 50.0 > Kd_max 10.0"),
    (_drop("impedance.zeta"), "impedance.zeta: missing"),
    (_set("mechanism", "arm_1m2b"), "mechanism: expected 'rdja'"),
    (_set("sweep.i_last", 0), "sweep.i_last: must be an integer >= 1"),
])
def test_bad_values_name_the_file_and_the_field(tmp_path: Path, edit: Callable[[dict[str, Any]], None],
                                                needle: str) -> None:
    path = _write(tmp_path, edit)
    with pytest.raises(ParameterError) as err:
        load_rdja(str(path))
    assert str(err.value).startswith(f"{path}: ")
    assert needle in str(err.value)


def test_a_negative_inertia_in_the_urdf_is_refused(tmp_path: Path) -> None:
    text = urdf_path("rdja_bench.urdf").read_text()
    body = 'ixx="1.0e-2" ixy="0" ixz="0" iyy="1.0e-2" iyz="0" izz="1.0e-2"'
    assert body in text
    urdf = tmp_path / "bench.urdf"
    urdf.write_text(text.replace(body, body.replace('izz="1.0e-2"', 'izz="-1.0e-2"')))
    path = _write(tmp_path, lambda d: None, urdf=str(urdf))
    with pytest.raises(ParameterError, match=r"params\.yaml: urdf: .*bench\.urdf: joint .output.: inertia"):
        load_rdja(str(path))


def test_unreadable_files_are_refused(tmp_path: Path) -> None:
    broken = tmp_path / "broken.yaml"
    broken.write_text("design: [1, 2\n")
    with pytest.raises(ParameterError, match=r"broken\.yaml: cannot read"):
        load_rdja(str(broken))
    listed = tmp_path / "list.yaml"
    listed.write_text("- 1\n- 2\n")
    with pytest.raises(ParameterError, match="must hold a mapping"):
        load_rdja(str(listed))
    with pytest.raises(ParameterError, match="no such parameter set file"):
        load_rdja(str(tmp_path / "absent.yaml"))
    with pytest.raises(ParameterError, match=r"unknown parameter set 'nagai2099'; presets: .*nagai2011"):
        load_rdja("nagai2099")
