"""``rdja-arm`` through its installed console script: JSON, plots, the paper check and its errors."""

from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
import yaml

from rdja_description.params import config_path

CONTRACT_KEYS = ["theta2_deg", "fsmin_1m2b", "fsmin_4m", "cn_min_1m2b", "cn_max_1m2b", "cn_min_4m", "cn_max_4m"]
PNG = b"\x89PNG\r\n\x1a\n"


def _run(*args: str, timeout: float = 60.0) -> subprocess.CompletedProcess[str]:
    exe = shutil.which("rdja-arm")
    assert exe is not None, "rdja-arm is not installed (make build)"
    return subprocess.run([exe, *args], capture_output=True, text=True, timeout=timeout, check=False)


def test_json_holds_the_contract_keys_and_plots_are_written(tmp_path: Path) -> None:
    out = tmp_path / "plots"
    res = _run("--json", "--plots", str(out))
    assert res.returncode == 0, res.stderr
    data = json.loads(res.stdout)  # stdout is JSON only
    assert list(data) == CONTRACT_KEYS
    assert data["theta2_deg"] == [float(d) for d in range(1, 180)]
    assert all(len(data[k]) == 179 for k in CONTRACT_KEYS)
    np.testing.assert_allclose(data["fsmin_1m2b"], 9.5, rtol=1e-9)
    assert all(f4 <= f1 + 1e-9 for f1, f4 in zip(data["fsmin_1m2b"], data["fsmin_4m"], strict=True))
    i30, i150 = 29, 149  # Table II at the paper's stretched and bent poses
    for level in ("min", "max"):
        assert data[f"cn_{level}_1m2b"][i30] < data[f"cn_{level}_4m"][i30]
        assert data[f"cn_{level}_1m2b"][i150] > data[f"cn_{level}_4m"][i150]
    names = sorted(p.name for p in out.iterdir())
    assert names == ["fig2_max_force.png", "fig3_fsmin.png", "fig4_stiffness.png", "fig5_condition_numbers.png"]
    for png in out.iterdir():
        raw = png.read_bytes()
        assert raw.startswith(PNG) and len(raw) > 10_000, png


def test_default_output_has_the_summary_and_a_passing_paper_check() -> None:
    res = _run()
    assert res.returncode == 0, res.stderr
    text = res.stdout
    assert "Paper check" in text and "8 of 8 checks pass" in text and "FAIL" not in text
    assert "114.76" in text and "65.73" in text  # the theta2 where the isotropy ranking changes
    assert "tau_beta 9.5" in text and "tau_alpha 10" in text


def test_the_resultant_sea_reading_is_reported_as_failing_one_relation() -> None:
    res = _run("--sea-arrangement", "resultant")
    assert res.returncode == 0, res.stderr
    assert "7 of 8 checks pass" in res.stdout
    fails = [line for line in res.stdout.splitlines() if "FAIL" in line]
    assert len(fails) == 1 and "maximum stiffness" in fails[0]


@pytest.mark.parametrize("args", [
    ["--params", "/nonexistent/arm.yaml"],
    ["--params", "no_such_preset"],
    ["--bogus"],
    ["--sea-arrangement", "triple"],
])
def test_errors_are_one_line_with_exit_status_2(args: list[str]) -> None:
    res = _run(*args)
    assert res.returncode == 2
    assert res.stdout == ""
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("rdja-arm: error:"), res.stderr
    assert "Traceback" not in res.stderr


def test_a_parameter_file_with_a_negative_value_is_refused(tmp_path: Path) -> None:
    data = yaml.safe_load(config_path("salvucci2013").read_text())
    data["springs"]["k3"] = -500.0
    bad = tmp_path / "bad_arm.yaml"
    bad.write_text(yaml.safe_dump(data))
    res = _run("--params", str(bad), "--json")
    assert res.returncode == 2 and res.stdout == ""
    assert res.stderr.count("\n") == 1 and "k3" in res.stderr and "must be > 0" in res.stderr
