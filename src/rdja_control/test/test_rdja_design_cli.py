"""``rdja-design`` through its installed console script: JSON, plots, the search, the paper check, errors."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
import yaml

from rdja_description.params import config_path

CONTRACT_KEYS = ["M", "M1", "M2", "gamma", "K2", "K1d_min", "wn_min", "wn_max", "wn1_min", "wn1_max", "feasible",
                 "peaks"]
PEAK_KEYS = ["tau_m1", "tau_m2", "speed_m1", "speed_m2", "power_1", "power_2", "q_a2"]
PNG = b"\x89PNG\r\n\x1a\n"


def _run(*args: str, timeout: float = 120.0) -> subprocess.CompletedProcess[str]:
    exe = shutil.which("rdja-design", path=str(Path(sys.executable).parent)) or shutil.which("rdja-design")
    assert exe is not None, "rdja-design is not installed (make build)"
    return subprocess.run([exe, *args], capture_output=True, text=True, timeout=timeout, check=False)


def _json(*args: str) -> dict[str, Any]:
    res = _run("--json", *args)
    assert res.returncode == 0, res.stderr
    return json.loads(res.stdout)  # stdout holds the JSON only


def test_json_has_the_contract_keys_and_the_papers_figures(tmp_path: Path) -> None:
    out = tmp_path / "figs"
    data = _json("--plots", str(out))
    assert list(data)[: len(CONTRACT_KEYS)] == CONTRACT_KEYS
    assert list(data["peaks"]) == PEAK_KEYS
    assert data["M"] == pytest.approx(1.21e-2, rel=2e-3)
    assert data["M1"] == pytest.approx(4.68e-2, rel=1e-3) and data["M2"] == pytest.approx(2.16e-3, rel=1e-3)
    assert round(data["gamma"], 2) == 0.18
    assert data["K2"] == pytest.approx(1.0e3, rel=2e-3) and data["K1d_min"] == pytest.approx(52.6, rel=1e-3)
    assert data["wn_min"] == pytest.approx(64.38, rel=1e-3) and data["wn_max"] == pytest.approx(203.46, rel=1e-3)
    # M1d = M~1 (eq. 29-30) by default, ~2 % below the paper's 33.55 / 146.22 (which use M1, see --m1d M1)
    assert data["wn1_min"] == pytest.approx(32.85, rel=1e-3) and data["wn1_max"] == pytest.approx(143.3, rel=1e-3)
    assert data["feasible"] is True
    assert data["peaks"]["tau_m2"] == pytest.approx(0.593, rel=2e-3)
    assert data["peaks"]["q_a2"] == pytest.approx(0.081, rel=5e-3)
    assert data["limits"]["tau_m2"] == 0.692 and data["limits"]["q_a2"] == pytest.approx(0.331, rel=1e-3)
    assert data["kd"] == 50.0
    names = sorted(p.name for p in out.iterdir())
    assert names == ["fig3_normalized_inertia.png", "fig6_admittances.png", "fig7_requirements_springs.png",
                     "fig8_requirements_no_springs.png"]
    assert data["plots"] == [str(out / n) for n in
                             ("fig3_normalized_inertia.png", "fig6_admittances.png", "fig7_requirements_springs.png",
                              "fig8_requirements_no_springs.png")]
    for png in out.iterdir():
        raw = png.read_bytes()
        assert raw.startswith(PNG) and len(raw) > 20_000, png


def test_paper_inertia_rule_gives_the_papers_wn1() -> None:
    data = _json("--m1d", "M1")
    assert data["wn1_min"] == pytest.approx(33.55, rel=1e-3) and data["wn1_max"] == pytest.approx(146.22, rel=1e-3)


def test_without_springs_the_design_is_infeasible() -> None:
    data = _json("--no-springs")
    assert data["feasible"] is False
    assert data["K2"] is None and data["limits"]["q_a2"] is None
    assert data["peaks"]["tau_m2"] == pytest.approx(1.389, rel=1e-3)
    assert data["design"]["springs"] is False
    assert any(v.startswith("tau_m2") for v in data["violations"])


def test_overrides_resize_the_springs_and_stiffer_sweeps_are_lighter() -> None:
    data = _json("--alpha", "0.8", "--n1", "30", "--n2", "12")
    assert (data["design"]["alpha"], data["design"]["N1"], data["design"]["N2"]) == (0.8, 30.0, 12.0)
    assert data["K2"] == pytest.approx(1000.0, rel=1e-9)  # eq. 48-49
    kept = _json("--alpha", "0.8", "--keep-springs")
    assert kept["K2"] == pytest.approx(443.904 / 0.8**2, rel=1e-6)
    stiff = _json("--kd", "500")
    assert stiff["kd"] == 500.0 and stiff["peaks"]["tau_m2"] < 0.593


def test_search_on_a_coarse_grid_reports_the_best_design_against_the_papers(tmp_path: Path) -> None:
    data = _json("--search", "--grid", "8,8,8", "--plots", str(tmp_path))
    s = data["search"]
    assert s["candidates"] == 512 and 0 < s["feasible"] < 512
    assert "sqrt(Kd_max / M)" in s["objective"]
    best, paper = s["best"], s["paper"]
    assert paper["alpha"] == pytest.approx(2 / 3) and (paper["N1"], paper["N2"]) == (60.0, 24.0)
    assert paper["feasible"] is True and best["feasible"] is True
    assert s["improvement"] == pytest.approx(best["wn_max"] / paper["wn_max"] - 1.0)
    # the top-level figures describe the design found
    assert data["design"]["alpha"] == best["alpha"] and data["M"] == best["M"] and data["feasible"] is True
    assert (tmp_path / "fig_search.png").read_bytes().startswith(PNG)


def test_default_output_has_the_tables_and_the_paper_check() -> None:
    res = _run()
    assert res.returncode == 0, res.stderr
    text = res.stdout
    assert "feasible: yes" in text and "paper check" in text
    for figure in ("gamma", "M exact (eq. 15)", "K1d at Kd_min", "w_n1 min, M1d = M1", "w_n max"):
        assert figure in text
    search = _run("--search", "--grid", "4,4,4")
    assert search.returncode == 0, search.stderr
    assert "best found" in search.stdout and "parameter set's design" in search.stdout


def _bad_params(tmp_path: Path) -> Path:
    data = yaml.safe_load(config_path("nagai2011").read_text())
    data["motor"]["J_rotor"] = -1.0e-6
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


@pytest.mark.parametrize(("args", "needle"), [
    (("--alpha", "1"), "alpha: 1.0 makes J~"),
    (("--alpha", "0"), "singular"),
    (("--n2", "0.5"), "N2: gear ratio must be >= 1"),
    (("--kd", "nan"), "--kd must be a finite number"),
    (("--kd", "1200"), "must stay below K2"),
    (("--params", "no_such_set"), "unknown parameter set 'no_such_set'"),
    (("--grid", "4,4"), "--grid"),
    (("--frobnicate",), "unrecognized arguments"),
    (("BAD",), "motor.J_rotor: must be > 0"),
])
def test_errors_are_one_line_with_exit_code_2(tmp_path: Path, args: tuple[str, ...], needle: str) -> None:
    if args == ("BAD",):
        args = ("--params", str(_bad_params(tmp_path)))
    res = _run(*args, "--json")
    assert res.returncode == 2
    assert res.stdout == ""
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("rdja-design: error: "), res.stderr
    assert needle in lines[0]
    assert "Traceback" not in res.stderr
