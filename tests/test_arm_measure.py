"""``rdja-arm measure`` through the node graph, short (``--quick``: one pose, four directions): the JSON it
writes has every measured value beside the analysis at the same pose and level, with its error, and the
figures are written from it; ``--from`` renders an earlier measurement again without a graph.

The figures of a quick run are coarse (its pushes and ramps are several times faster than the slow modes
allow), so the test holds them to what such a run still shows: the stiffness within 20 %, a yield found in
every direction, within 25 % of the analysis (the full run's tolerances are 3 % and 5 %: ``make measure-arm``).
"""

from __future__ import annotations

import json
import math
import subprocess
from pathlib import Path

import pytest
from rdja_testing import executable, ros_env

# Not beside the wall-clock tests: in lockstep the arm's time runs as fast as the graph answers, and the
# measuring process (its pushes stamped ahead) must keep ahead of it, which a worker at nice 10 did not
# always (a quick push's stiffness 20.2 % off, its bound 20 %).
pytestmark = pytest.mark.system


def test_measure_writes_the_measured_values_beside_the_analysis(ros_domain: int, tmp_path: Path) -> None:
    out = tmp_path / "measure"
    cmd = [str(executable("rdja_control", "rdja-arm")), "measure", "--structure", "4m", "--poses", "90",
           "--directions", "4", "--quick", "--json", "--out", str(out), "--domain-id", str(ros_domain)]
    proc = subprocess.run(cmd, check=False, env=ros_env(ros_domain), capture_output=True, text=True, timeout=300)
    assert proc.returncode in (0, 1), proc.stderr[-3000:]
    doc = json.loads(proc.stdout)
    assert "ETA" in proc.stderr and "arm time" in proc.stderr                       # the progress line
    assert json.loads((out / "measure.json").read_text()) == doc
    rep = doc["structures"]["4m"]
    assert rep["structure"] == "4m" and rep["mechanism"] == "arm4m" and rep["actuators"] == 4
    assert rep["levels"] == {"min": 5.0, "max": 90.0} and rep["paper_levels"] == {"min": 5.0, "max": 100.0}
    (pose,) = rep["poses"]
    assert pose["theta2_deg"] == pytest.approx(90.0) and pose["equilibrium_shift_m"] < 2e-3
    for level in ("min", "max"):
        st = pose["stiffness"][level]
        m, a, err = st["measured"], st["analysis"], st["error"]
        for key in ("K", "eigenvalues", "directions", "condition_number", "principal_angles_deg"):
            assert key in m and key in a
        for j in range(2):
            assert err["eigenvalues"][j] == pytest.approx(m["eigenvalues"][j] / a["eigenvalues"][j] - 1.0)
            assert abs(err["eigenvalues"][j]) < 0.2
        assert err["condition_number"] == pytest.approx(m["condition_number"] / a["condition_number"] - 1.0)
        assert len(m["pushes"]) == 2
    assert "analysis_at_paper_level" in pose["stiffness"]["max"]
    force = pose["force"]
    assert len(force["directions_deg"]) == len(force["measured"]) == len(force["analysis"]) == 4
    assert all(y["yielded"] for y in force["yields"])
    for measured, analysis, error in zip(force["measured"], force["analysis"], force["error"], strict=True):
        assert error == pytest.approx(measured / analysis - 1.0) and abs(error) < 0.25
    assert len(force["analysis_polygon"]) == 4 and len(force["measured_polygon"]["points"]) == 4
    fs = force["fsmin"]
    assert fs["analysis"] == pytest.approx(6.718, abs=1e-3)                          # 4m at theta2 = 90 deg
    assert math.isfinite(fs["measured"]) and fs["error"] == pytest.approx(fs["measured"] / fs["analysis"] - 1.0)
    summary = rep["summary"]
    assert set(summary["worst_error"]) == set(summary["tolerance"]) == {"fsmin", "condition_number", "eigenvalues"}
    assert "table2" not in doc                                                       # one structure: no Table II
    for name in ("fig2_max_force_measured", "fig3_fsmin_measured", "fig4_stiffness_measured",
                 "fig5_condition_numbers_measured"):
        assert (out / f"{name}.png").stat().st_size > 10_000

    again = subprocess.run([str(executable("rdja_control", "rdja-arm")), "measure", "--from", str(out / "measure.json"),
                            "--out", str(tmp_path / "again")], check=False, env=ros_env(ros_domain),
                           capture_output=True, text=True, timeout=120)
    assert again.returncode == proc.returncode, again.stderr
    assert "4m (salvucci2013_4m): measured / analysis / error" in again.stdout
    assert (tmp_path / "again" / "fig3_fsmin_measured.png").exists()
