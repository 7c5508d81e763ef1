"""The two-link arm URDF through Pinocchio against the two-link closed forms; bad parameter files refused.

(The arm library's own Jacobian is compared with Pinocchio's in rdja_control's test_arm_kinematics.py.)
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
import yaml

from rdja_description.arm.urdf import ArmModel
from rdja_description.params import ArmParams, ParameterError, config_path, load_arm, urdf_path

POSES = [(0.0, 0.0), (0.0, math.radians(30)), (0.0, math.radians(150)), (0.7, -1.1), (-2.4, 2.9), (1.0, 1.0)]


@pytest.fixture(scope="module")
def p() -> ArmParams:
    return load_arm()


@pytest.fixture(scope="module")
def model() -> ArmModel:
    return ArmModel(urdf_path("arm_2link.urdf"))


def _links_from_xml(path: Path) -> dict[str, dict[str, float]]:
    """Mass, centre-of-mass offset along the link and I_zz of each link, read from the URDF text itself."""
    root = ET.parse(path).getroot()
    out = {}
    for link in root.iter("link"):
        inertial = link.find("inertial")
        if inertial is None:
            continue
        mass = inertial.find("mass")
        origin = inertial.find("origin")
        inertia = inertial.find("inertia")
        assert mass is not None and origin is not None and inertia is not None
        out[link.attrib["name"]] = {"m": float(mass.attrib["value"]),
                                    "c": float(origin.attrib["xyz"].split()[0]),
                                    "I": float(inertia.attrib["izz"])}
    return out


@pytest.mark.parametrize("theta", POSES)
def test_urdf_kinematics_is_the_two_link_closed_form(p: ArmParams, model: ArmModel,
                                                     theta: tuple[float, float]) -> None:
    t1, t12 = theta[0], theta[0] + theta[1]
    L1, L2 = p.L1, p.L2
    np.testing.assert_allclose(model.end_effector(np.array(theta)),
                               [L1 * math.cos(t1) + L2 * math.cos(t12), L1 * math.sin(t1) + L2 * math.sin(t12)],
                               atol=1e-12)
    np.testing.assert_allclose(model.jacobian(np.array(theta)),
                               [[-L1 * math.sin(t1) - L2 * math.sin(t12), -L2 * math.sin(t12)],
                                [L1 * math.cos(t1) + L2 * math.cos(t12), L2 * math.cos(t12)]], atol=1e-12)


@pytest.mark.parametrize("theta", POSES)
def test_urdf_mass_matrix_is_the_two_link_closed_form(p: ArmParams, model: ArmModel,
                                                      theta: tuple[float, float]) -> None:
    links = _links_from_xml(urdf_path("arm_2link.urdf"))
    m1, c1, I1 = links["link1"]["m"], links["link1"]["c"], links["link1"]["I"]
    m2, c2, I2 = links["link2"]["m"], links["link2"]["c"], links["link2"]["I"]
    L1 = p.L1
    cos2 = math.cos(theta[1])
    M11 = I1 + m1 * c1**2 + I2 + m2 * (L1**2 + c2**2 + 2 * L1 * c2 * cos2)
    M12 = I2 + m2 * (c2**2 + L1 * c2 * cos2)
    M22 = I2 + m2 * c2**2
    np.testing.assert_allclose(model.mass_matrix(np.array(theta)), [[M11, M12], [M12, M22]], rtol=1e-9)
    assert (p.m1, p.m2) == (m1, m2)
    np.testing.assert_allclose([p.I1, p.I2], [I1, I2], rtol=1e-12)
    np.testing.assert_allclose([I1, I2], [m1 * L1**2 / 12, m2 * p.L2**2 / 12], rtol=1e-5)  # uniform rods


def _write_params(tmp_path: Path, edit: dict[str, dict[str, object]]) -> Path:
    data = yaml.safe_load(config_path("salvucci2013").read_text())
    for section, values in edit.items():
        data[section].update(values)
    path = tmp_path / "arm.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


@pytest.mark.parametrize(("edit", "field"), [
    ({"springs": {"k3": -500.0}}, "k3"),
    ({"pulleys": {"r12": -0.1}}, "r12"),
    ({"motors": {"tau_max": -10.0}}, "tau_max"),
    ({"co_contraction": {"min": -5.0}}, "co_contraction.min"),
    ({"springs": {"k2": float("nan")}}, "k2"),
    ({"co_contraction": {"min": 1.0}}, "least force"),
    ({"springs": {"sea_arrangement": "triple"}}, "sea_arrangement"),
    ({"links": {"L1": 1.5}}, "disagrees with the URDF"),
])
def test_bad_parameter_files_are_refused_naming_the_field(tmp_path: Path, edit: dict[str, dict[str, object]],
                                                          field: str) -> None:
    path = _write_params(tmp_path, edit)
    with pytest.raises(ParameterError, match=field) as info:
        load_arm(str(path))
    assert str(path) in str(info.value)


def test_a_valid_copy_of_the_preset_loads_the_same(tmp_path: Path, p: ArmParams) -> None:
    q = load_arm(str(_write_params(tmp_path, {})))
    assert (q.L1, q.k3, q.k3_net, q.sea_arrangement, q.f_cc_min) == (p.L1, p.k3, p.k3_net, p.sea_arrangement, 5.0)
