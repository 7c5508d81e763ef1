"""A bad bench URDF is reported with the URDF's path and the joint at fault."""

from __future__ import annotations

from pathlib import Path

import pytest

from rdja_description.params import ParameterError, config_path, load_rdja, urdf_path


def _bad_set(tmp_path: Path, old: str, new: str) -> Path:
    urdf = urdf_path("rdja_bench.urdf").read_text()
    assert old in urdf
    bad_urdf = tmp_path / "bench.urdf"
    bad_urdf.write_text(urdf.replace(old, new, 1))
    yaml_text = config_path("nagai2011").read_text().replace("urdf: rdja_bench.urdf", f"urdf: {bad_urdf}")
    bad_yaml = tmp_path / "set.yaml"
    bad_yaml.write_text(yaml_text)
    return bad_yaml


def test_negative_output_inertia_names_the_urdf(tmp_path: Path) -> None:
    bad = _bad_set(tmp_path, 'izz="1.0e-2"', 'izz="-1.0e-2"')
    with pytest.raises(ParameterError, match=r"bench\.urdf: joint 'output': inertia"):
        load_rdja(str(bad))


def test_urdf_gear_ratio_must_match_the_design(tmp_path: Path) -> None:
    bad = _bad_set(tmp_path, "<mechanicalReduction>60</mechanicalReduction>",
                   "<mechanicalReduction>50</mechanicalReduction>")
    with pytest.raises(ParameterError, match=r"design\.N1: 60 disagrees with the URDF"):
        load_rdja(str(bad))


def test_zero_pulley_ratio_is_refused(tmp_path: Path) -> None:
    bad = _bad_set(tmp_path, "<pulleyRatio>0.5</pulleyRatio>", "<pulleyRatio>0</pulleyRatio>")
    with pytest.raises(ParameterError, match=r"pulleyRatio> must be finite and > 0"):
        load_rdja(str(bad))
