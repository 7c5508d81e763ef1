"""The simulated plant's own truth, ``sim_plant``: the driver's simulated joint follows the plant file, not the
model, in a driver of its own and in the composed stack; a bad plant file stops the start with a clear error.

A plant file with a spring twice as stiff and a rotor twice as heavy as nagai2011's: under 2 N m at the
output with the drives limp, the ground truth follows eq. 40-41 of the plant file's model (propagated
exactly from a sample), and not the nominal one, which it leaves by far more than the bound. The driver's
simulation diagnostic names the plant.
"""

from __future__ import annotations

import copy
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
from rdja_faults import status
from rdja_testing import Graph, Probe
from sensor_msgs.msg import JointState
from test_composed import start_composed
from test_driver_plant import eq_40_41_under

from rdja_description.params import config_path, load_rdja
from rdja_description.rdja.model import RdjaModel
from rdja_description.rdja.plant_file import load_plant
from rdja_msgs_py.conversions import wrench_stamped
from rdja_msgs_py.names import DIAGNOSTICS, OUTPUT_FRAME, RDJA
from rdja_msgs_py.qos import COMMAND_INPUT

# Light (lockstep graphs and start-up errors, no wall-clock deadline): make test runs it beside the other system tests.
pytestmark = [pytest.mark.system, pytest.mark.background]

def other_plant(tmp_path: Path) -> Path:
    """nagai2011 with a spring twice as stiff and a rotor twice as heavy: a plant that is not the model."""
    data = copy.deepcopy(yaml.safe_load(config_path("nagai2011").read_text()))
    data["name"] = "stiff_heavy"
    data["springs"]["K"] = 2.0 * float(data["springs"]["K"])         # (YAML 1.1 reads 1.92e5 as text)
    data["motor"]["J_rotor"] = 2.0 * float(data["motor"]["J_rotor"])
    path = tmp_path / "stiff_heavy.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def simulation_values(diag: object) -> dict[str, str]:
    s = status(diag, "simulation")
    return {} if s is None else {kv.key: kv.value for kv in s.values}


def test_the_simulated_joint_follows_its_own_plant_file(graph: Graph, probe: Probe, tmp_path: Path) -> None:
    """Lockstep, no controller, stop_reaction limp (zero torque until a first command): the plant under 2 N m
    at the output is eq. 40-41 of the plant file's model."""
    path = other_plant(tmp_path)
    plant = RdjaModel.from_params(load_plant(str(path)).params)
    nominal = RdjaModel.from_params(load_rdja("nagai2011"))
    truth = probe.subscribe(JointState, RDJA.sim_ground_truth)
    diag = probe.subscribe(DiagnosticArray, DIAGNOSTICS)
    pub = probe.publisher(WrenchStamped, RDJA.sim_external_wrench, COMMAND_INPUT)
    proc = graph.start("rdja_drivers", "can_motor_driver", params={
        "simulate": True, "lockstep": True, "stop_reaction": "limp", "sim_plant": str(path)})
    probe.wait_matched(pub, 30.0, graph)
    probe.wait_for(lambda: len(truth) > 200, 20.0, "ground truth", graph)
    probe.wait_for(lambda: simulation_values(diag).get("plant") == "stiff_heavy", 10.0,
                   "the simulation's diagnostic naming the plant", graph, lambda: simulation_values(diag))
    assert "simulated plant: stiff_heavy" in proc.output() and "not the model nagai2011" in proc.output()
    tau_E = 2.0
    pub.publish(wrench_stamped(probe.now(), OUTPUT_FRAME, torque=(0.0, 0.0, tau_E)))
    probe.wait_for(lambda: truth.last().effort[2] == tau_E, 10.0, "the external torque on the plant", graph)
    t0 = time.monotonic()
    probe.wait_for(lambda: len(truth.since(t0)) > 60, 10.0, "ground truth under the torque", graph)
    checked = 0
    for (dt, measured, x), (_, _, x_model) in zip(eq_40_41_under(truth, plant, tau_E),
                                                  eq_40_41_under(truth, nominal, tau_E), strict=True):
        scale = np.abs(x).max()
        assert np.allclose(measured, x, atol=0.02 * scale), (dt, measured, x)              # the plant file's
        assert not np.allclose(measured, x_model, atol=0.1 * scale), "the plant is the model"
        checked += 1
    assert checked >= 5
    pub.publish(wrench_stamped(probe.now(), OUTPUT_FRAME))


def test_a_bad_plant_file_stops_the_start_with_a_clear_error(graph: Graph, tmp_path: Path) -> None:
    data = yaml.safe_load(config_path("realistic").read_text())
    data["nonideal"]["torque_gain"] = [1.03, 9.0]
    bad = tmp_path / "bad_plant.yaml"
    bad.write_text(yaml.safe_dump(data))
    for value, needle in ((str(bad), f"sim_plant: {bad}: nonideal: torque_gain: each must be in [0.5, 1.5]"),
                          ("nowhere", "sim_plant: unknown plant 'nowhere'; presets:")):
        proc = graph.start("rdja_drivers", "can_motor_driver", params={"simulate": True, "sim_plant": value})
        assert proc.popen.wait(60.0) == 2
        assert f"[can_motor_driver] cannot start: {needle}" in proc.output(), proc.output()[-2000:]
    proc = graph.start("rdja_drivers", "can_motor_driver", params={"sim_plant": "realistic"})
    assert proc.popen.wait(60.0) == 2
    assert "sim_plant:=realistic is the simulated plant's mechanism: it needs simulate:=true" in proc.output()


def test_the_composed_stack_hosts_the_plant_file(graph: Graph, probe: Probe) -> None:
    """The composed stack with ``can_motor_driver:sim_plant:=realistic``: the simulation names it, the loop
    runs (the realistic plant's friction and noise under the nominal controller), and the ground truth is
    the plant's (its spring torque is -K_r q_A2e with the plant's K_r, 460 N m/rad, not the model's 444)."""
    diag = probe.subscribe(DiagnosticArray, DIAGNOSTICS)
    truth, load = start_composed(graph, probe, lockstep=True, driver={"sim_plant": "realistic"})
    probe.wait_for(lambda: simulation_values(diag).get("plant") == "realistic", 20.0,
                   "the simulation's diagnostic naming the plant", graph, lambda: simulation_values(diag))
    load.publish(wrench_stamped(probe.now(), OUTPUT_FRAME, torque=(0.0, 0.0, 5.0)))   # type: ignore[attr-defined]
    probe.wait_for(lambda: abs(truth.last().position[3]) > 1e-3, 20.0, "the spring deflected by the load", graph)
    m = truth.last()
    K_r = RdjaModel.from_params(load_plant("realistic").params).K_r
    assert m.effort[3] == pytest.approx(-K_r * m.position[3], rel=1e-9)
    assert abs(K_r - RdjaModel.from_params(load_rdja("nagai2011")).K_r) > 10.0
