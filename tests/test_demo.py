"""``make demo`` end to end, shortened: the whole simulated RDJ-DA graph, a sweep, a real bag, its validation.

``python -m rdja_control.tools.demo --quick --kd 100 --min-dwell 0.5 --rate 1.0`` runs can_motor_driver
(simulated CiA 402 drives and plant, lockstep), spring_deflection_estimator and impedance_controller composed in one
process on this test's domain, sets Kd = 100 N m/rad through the parameter service, drives six eq. 43
dwells (19 .. 256 rad/s, around wn = sqrt(Kd / M) = 91 rad/s; 4.3 s of excitation, each dwell its 1 + 3
periods and at least 0.5 s) on rdja/sim/external_wrench, records them with ``rdja-bag record`` and
validates the bag. The identified Kd must be the commanded one within 5 % (issue 5), and the outputs
must be there: report.json with its keys, a bag ``rdja-bag info`` reads, PNG plots.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from rdja_testing import ros_env

# Light (lockstep, capped at real time by --rate): make test runs it beside the other system tests.
pytestmark = [pytest.mark.system, pytest.mark.background]

KD = 100.0
MIN_DWELL = 0.5      # s: each dwell still holds its 1 + 3 periods (4.3 s of excitation instead of 6.6 s)


def test_demo_validates_the_commanded_kd_within_5_percent(tmp_path: Path, ros_domain: int) -> None:
    out = tmp_path / "demo"
    run = subprocess.run(
        [sys.executable, "-m", "rdja_control.tools.demo", "--out", str(out), "--quick", "--kd", str(KD),
         "--min-dwell", str(MIN_DWELL), "--rate", "1.0", "--no-design", "--domain-id", str(ros_domain)],
        capture_output=True, text=True, timeout=280, env=ros_env(ros_domain), check=False)
    assert run.returncode == 0, f"demo failed ({run.returncode}):\n{run.stdout[-6000:]}\n{run.stderr[-4000:]}"
    assert "PASSED" in run.stdout
    assert "|Y| rad/(N m)" in run.stdout and "spring stroke" in run.stdout

    report = json.loads((out / "report.json").read_text())
    assert {"mechanism", "passed", "validation", "sweep", "controller", "design", "bag", "plots"} <= set(report)
    assert report["passed"] is True
    v = report["validation"]
    assert {"Kd", "zeta", "M", "wn", "frf", "desired", "limits"} <= set(v)
    assert v["desired"]["Kd"] == KD                       # recorded from the controller set live
    assert v["Kd"] == pytest.approx(KD, rel=0.05)
    assert v["M"] == pytest.approx(1.208e-2, rel=0.1)     # eq. 15 of nagai2011, M_d = M
    assert len(v["frf"]) >= 6                            # a dwell the host disturbed may split in two
    assert all(c["ok"] for c in v["limits"])
    assert report["controller"]["Kd"] == KD
    assert report["sweep"]["subset"] == "quick" and len(report["sweep"]["dwells"]) == 6
    excitation = report["sweep"]["duration_s"]
    assert excitation == pytest.approx(4.297, abs=1e-3)

    bag = Path(report["bag"])
    assert bag == out / "bag"
    rdja_bag = shutil.which("rdja-bag")
    assert rdja_bag is not None, "rdja-bag is not installed in the venv (make setup)"
    info = subprocess.run([rdja_bag, "info", str(bag), "--json"], capture_output=True, text=True, timeout=60,
                          check=False)
    assert info.returncode == 0, info.stderr
    doc = json.loads(info.stdout)
    counts = {t["name"]: t["count"] for t in doc["topics"]}
    for topic in ("/rdja/joint_states", "/rdja/sim/external_wrench", "/rdja/actuator_commands",
                  "/rdja/actuator_states"):
        assert counts.get(topic, 0) > 1000 * excitation, counts     # the sweep's samples at 1 kHz
    assert doc["parameters"]["/impedance_controller"]["Kd"] == KD
    for png in report["plots"]:
        assert Path(png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
