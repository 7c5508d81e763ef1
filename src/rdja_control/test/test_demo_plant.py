"""The demo's ``--plant``: the plant set against the model for the report, and bad uses refused before
anything starts (no ROS graph)."""

from __future__ import annotations

from pathlib import Path

import pytest

from rdja_control.tools.demo import main
from rdja_control.tools.demo_plant import plant_differences, plant_document, plant_text
from rdja_description.params import load_rdja
from rdja_description.rdja.plant_file import load_plant


def test_the_report_sets_the_realistic_plant_against_the_model() -> None:
    plant, nominal = load_plant("realistic"), load_rdja("nagai2011")
    d = plant_differences(plant, nominal)
    assert d["K_r"][0] / d["K_r"][1] == pytest.approx(1.99 / 1.92)            # the springs' K, eq. 39
    assert d["alpha"][0] == d["alpha"][1] and d["M"][0] > d["M"][1]
    text = plant_text(plant, nominal)
    assert text.startswith("plant    realistic (") and "not the model nagai2011" in text
    assert "K_r 460.1 N m/rad (+3.6 %)" in text and "alpha 0.6667 (the same)" in text
    assert "torque gains 1.03, 0.97" in text and "encoder noise 0.5, 0.5 counts RMS (seed 2011)" in text
    doc = plant_document(plant, nominal)
    assert doc["name"] == "realistic" and doc["model"] == "nagai2011"
    assert doc["against_model"]["K_r"]["error"] == pytest.approx(0.0365, abs=1e-3)
    assert doc["nonideal"]["torque_gain"] == [1.03, 0.97] and doc["nonideal"]["motor_friction"][0]["static"] == 0.007


def test_a_bad_plant_is_refused_before_the_graph_starts(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["--out", str(tmp_path / "a"), "--plant", "nowhere", "--no-design"]) == 2
    assert "--plant nowhere: unknown plant 'nowhere'" in capsys.readouterr().err
    assert main(["--out", str(tmp_path / "b"), "--mechanism", "arm", "--plant", "realistic"]) == 2
    assert "--plant, --min-dwell and --rate are options of the RDJ-DA demo" in capsys.readouterr().err
    assert not (tmp_path / "a" / "bag").exists()
