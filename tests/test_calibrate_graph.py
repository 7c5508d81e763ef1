"""``rdja-calibrate run`` + ``fit`` through the node graph: the shortest experiment (``--scale 0.1``, 26 s of
the joint's time) on the simulated ``realistic`` plant, in lockstep with the composed container's calibration
loop (``composed_stack --calibrate``) and its in-process recorder; then the fit of that bag, which recovers
the plant file's spring, inertias and torque gains (not the nominal set's, 3-5 % off) and writes a parameter
set the nodes load. The experiment's every phase reaches the bag: the commands answer the samples, the known
load is applied by the plant from its stamps."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
from rdja_testing import ros_env

from rdja_control.calibration.compare import plant_values
from rdja_description.params import load_rdja
from rdja_description.rdja.plant_file import load_plant

# Light (a lockstep graph, no wall-clock deadline): make test runs it beside the other system tests.
pytestmark = [pytest.mark.system, pytest.mark.background]


def test_run_and_fit_through_the_graph_recover_the_realistic_plant(tmp_path: Path, ros_domain: int) -> None:
    out = tmp_path / "cal"
    run = subprocess.run(
        [sys.executable, "-m", "rdja_control.tools.calibrate", "run", "--out", str(out), "--plant", "realistic",
         "--scale", "0.1", "--domain-id", str(ros_domain)],
        capture_output=True, text=True, timeout=300, env=ros_env(ros_domain), check=False)
    assert run.returncode == 0, f"run failed ({run.returncode}):\n{run.stdout[-4000:]}\n{run.stderr[-4000:]}"
    assert "no driver publishes" in run.stdout and "starting the simulated stack in lockstep" in run.stdout
    doc = json.loads((out / "run.json").read_text())
    assert doc["where"] == "sim" and doc["plant"]["name"] == "realistic"
    assert doc["commands"] > 0.95 * doc["experiment_s"] / 1e-3      # one command a sample
    written = out / "calibrated.yaml"
    fit = subprocess.run(
        [sys.executable, "-m", "rdja_control.tools.calibrate", "fit", str(out / "bag"), "--json", "--compare",
         "realistic", "--write", str(written)],
        capture_output=True, text=True, timeout=120, env=ros_env(ros_domain), check=False)
    assert fit.returncode == 0, f"fit failed ({fit.returncode}):\n{fit.stdout[-4000:]}\n{fit.stderr[-4000:]}"
    result = json.loads(fit.stdout)
    assert result["reference"]["kind"] == "load"          # the scale from the load the plant applied
    truth = plant_values(load_plant("realistic"))
    rows = result["comparison"]["parameters"]
    for name in ("K_r", "K", "M_A1", "M_A2", "M_J0", "M"):
        assert abs(rows[name]["error"]) < 0.03, (name, rows[name])
        assert abs(rows[name]["nominal"] / truth[name] - 1.0) > 0.025        # (the nominal value is not)
    for name in ("g1", "g2", "motor1.coulomb", "motor2.coulomb", "output.coulomb"):
        assert abs(rows[name]["error"]) < rows[name]["bound"], (name, rows[name])
    assert max(result["fit"]["residual_share"].values()) < 0.01
    params = load_rdja(str(written))
    assert result["parameters"]["M_J0"]["value"] == pytest.approx(params.M_J0, rel=1e-9)
