"""The demo on a plant that is not the model: ``--plant realistic`` in lockstep, the quick sweep, capped at
real time as tests/test_demo.py runs it. The simulated joint is the plant file's (the bag's ground truth
has its spring, K_r = 460 N m/rad, not the model's 444), the estimator and the controller keep nagai2011, and
the report sets the plant against the model and states the identified Kd, zeta, M against the targets. The
realistic gearmotor friction (a breakaway of 0.42 N m on actuator 1) is not broken away by the sweep's torques
above about 100 rad/s, so the validation fails: the demo exits 1, as it must for a joint off its targets."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from rdja_testing import ros_env

from rdja_control.tools.demo_report import read_sweep
from rdja_description.rdja.model import RdjaModel
from rdja_description.rdja.plant_file import load_plant

pytestmark = [pytest.mark.system, pytest.mark.background]


def test_the_demo_runs_on_the_realistic_plant_and_reports_what_the_nominal_parameters_cost(
        tmp_path: Path, ros_domain: int) -> None:
    out = tmp_path / "demo"
    run = subprocess.run(
        [sys.executable, "-m", "rdja_control.tools.demo", "--out", str(out), "--quick", "--min-dwell", "0.5",
         "--rate", "1.0", "--no-design", "--plant", "realistic", "--domain-id", str(ros_domain)],
        capture_output=True, text=True, timeout=400, env=ros_env(ros_domain), check=False)
    assert run.returncode in (0, 1), f"demo failed ({run.returncode}):\n{run.stdout[-6000:]}\n{run.stderr[-4000:]}"
    assert "plant    realistic (" in run.stdout and "not the model nagai2011" in run.stdout
    assert "K_r 460.1 N m/rad (+3.6 %)" in run.stdout
    assert "plant    on realistic, the nominal parameters of nagai2011 give Kd " in run.stdout
    report = json.loads((out / "report.json").read_text())
    plant = report["plant"]
    assert plant["name"] == "realistic" and plant["model"] == "nagai2011"
    assert plant["against_model"]["K_r"]["error"] == pytest.approx(0.0365, abs=1e-3)
    errors = report["validation"]["errors"]
    assert report["passed"] is (run.returncode == 0) and max(abs(e) for e in errors.values()) > 0.1
    record, _ = read_sweep(Path(report["bag"]))
    truth = record.truth
    assert truth is not None and truth.effort is not None and truth.position is not None
    moved = np.abs(truth.position[:, 3]) > 1e-3
    K_r = RdjaModel.from_params(load_plant("realistic").params).K_r
    assert np.count_nonzero(moved) > 100
    assert np.allclose(truth.effort[moved, 3], -K_r * truth.position[moved, 3], rtol=1e-9)   # the plant's spring
