"""Safety of the control nodes as processes: bad parameter names and files stop every node with one line that
names the key or the file and line; a controller SIGSTOPped under a load resumes from where the joint went,
without a saturated lurch (driver simulated in lockstep, so the physics do not depend on the host's load;
the pause itself is wall clock).
"""

from __future__ import annotations

import signal
import time
from pathlib import Path

import numpy as np
import pytest
from rdja_testing import Graph, NodeProcess, Probe, Recorder
from sensor_msgs.msg import JointState

from rdja_description.params import load_rdja
from rdja_description.rdja.model import RdjaModel
from rdja_msgs_py.conversions import read_joint_state, stamp_to_seconds
from rdja_msgs_py.names import RDJA, RDJA_ACTUATORS

pytestmark = pytest.mark.system

MODEL = RdjaModel.from_params(load_rdja("nagai2011"))
NODES = (("rdja_control", "impedance_controller"), ("rdja_control", "spring_deflection_estimator"),
         ("rdja_control", "arm_1m2b_controller"), ("rdja_drivers", "can_motor_driver"))


def wait_exit(graph: Graph, proc: NodeProcess, what: str) -> str:
    deadline = time.monotonic() + 60.0
    while proc.alive() and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not proc.alive(), f"{what}: still running\n{proc.output()[-2000:]}"
    graph.processes.remove(proc)
    return proc.output()


def test_unknown_parameter_names_and_a_bad_params_file_stop_every_node_with_one_line(
        graph: Graph, tmp_path: Path) -> None:
    wild = tmp_path / "shared.yaml"      # a wildcard section may hold other nodes' parameters: accepted
    wild.write_text("/**:\n  ros__parameters:\n    Kd: 100.0\n")
    bad = tmp_path / "bad.yaml"
    bad.write_text("impedance_controller:\n  ros__parameters:\n    Kd: [100.0\n")
    # Every start at once (each process stops by itself at start-up, or runs: the wildcard one).
    ok = graph.start("rdja_control", "arm_1m2b_controller", params_file=wild)
    started = []
    for package, exe in NODES:
        typo = tmp_path / f"{exe}.yaml"
        typo.write_text(f"{exe}:\n  ros__parameters:\n    Kdd: 100\n")
        for kind, start in (("-p", {"params": {"Kdd": 100.0}}), ("file", {"params_file": typo})):
            started.append((f"{exe} with Kdd ({kind})", "typo", graph.start(package, exe, **start)))
        started.append((f"{exe} with a bad params file", "yaml", graph.start(package, exe, params_file=bad)))
    for what, kind, proc in started:
        out = wait_exit(graph, proc, what)
        assert "Traceback" not in out, f"{what}:\n{out[-1500:]}"
        if kind == "typo":
            assert "unknown parameter 'Kdd'" in out, f"{what}:\n{out[-1500:]}"
        else:
            assert proc.popen.returncode == 2, f"{what}: exit code {proc.popen.returncode}"
            assert f"parameter file {bad}: line" in out and "YAML error" in out, f"{what}:\n{out[-1500:]}"
    # The wildcard one has run as long as the others took to start and stop.
    time.sleep(0.5)
    assert ok.alive(), f"the wildcard section was refused:\n{ok.output()[-1500:]}"


def output_state(truth: Recorder) -> tuple[float, float, float]:
    """(stamp s, q rad, q' rad/s) of the newest ground truth."""
    m = truth.last()
    i = list(m.name).index("output")
    return stamp_to_seconds(m.header.stamp), float(m.position[i]), float(m.velocity[i])


def test_a_stopped_controller_resumes_through_its_gap_path_without_a_lurch(graph: Graph, probe: Probe) -> None:
    """The controller is SIGSTOPped for 1 s and continued (lockstep simulation, unloaded joint at rest): after
    SIGCONT it steps on queued samples whose stamps jump past its input_timeout, re-initialises (logged), and
    its commands stay those of a joint at rest: |tau_Am| far below the motors' limits, the output where it was.
    (A loaded joint runs off while no one commands it until the driver's stop holds it; the resume from
    such a pose is stepped in tests/test_control_guard.py.)"""
    truth = probe.subscribe(JointState, RDJA.sim_ground_truth)
    graph.start("rdja_drivers", "can_motor_driver", params={"simulate": True, "lockstep": True, "lockstep_wait": 0.005})
    graph.start("rdja_control", "spring_deflection_estimator")
    ctrl = graph.start("rdja_control", "impedance_controller", params={"input_timeout": 0.1})
    commands = probe.subscribe(JointState, RDJA.actuator_commands)
    probe.wait_for(lambda: len(commands) > 200 and len(truth) > 200, 40.0, "the closed loop running", graph)
    _, q_before, _ = output_state(truth)
    ctrl.popen.send_signal(signal.SIGSTOP)
    try:
        time.sleep(1.0)
        t_cont = output_state(truth)[0]
    finally:
        ctrl.popen.send_signal(signal.SIGCONT)

    def answers() -> list[JointState]:   # commands answering samples (the timeout's zero is stamped wall clock)
        return [m for m in commands.messages if t_cont - 0.2 < stamp_to_seconds(m.header.stamp) < 1e6]
    probe.wait_for(lambda: len(answers()) > 200, 60.0, "200 commands after SIGCONT", graph)
    probe.wait_for(lambda: "controlling again after" in ctrl.output(), 10.0, "the resume logged", graph)
    efforts = np.array([read_joint_state(m, RDJA_ACTUATORS, require=("effort",)).effort for m in answers()])
    peak = np.max(np.abs(efforts), axis=0)
    _, q_after, v_after = output_state(truth)
    resumes = [line for line in ctrl.output().splitlines() if "controlling again" in line]
    print(f"peak |tau_Am| after SIGCONT {peak.tolist()} N m; output {q_before:.6f} -> {q_after:.6f} rad "
          f"({v_after:.2e} rad/s); {resumes[-1] if resumes else 'no resume logged'}")
    assert np.all(peak < 0.05 * MODEL.tau_A_max), f"peak |tau_Am| {peak} N m after the resume"
    assert abs(q_after - q_before) < 1e-3 and abs(v_after) < 0.05
