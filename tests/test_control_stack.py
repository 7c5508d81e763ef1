"""rdja-stack as a user runs it: the graph of a mechanism as separate processes, its parameter file, SIGINT
forwarded to every node, and a clear message and a non-zero exit when a node dies."""

from __future__ import annotations

import os
import re
import time
from pathlib import Path

import numpy as np
import pytest
from geometry_msgs.msg import WrenchStamped
from rdja_testing import Graph, Probe, executable
from sensor_msgs.msg import JointState

from rdja_msgs_py.names import ARM, RDJA

pytestmark = pytest.mark.system


def stack_command(*args: str) -> list[str]:
    """rdja-stack with separate node processes (``--separate``; the composed default: tests/test_composed.py)."""
    return [str(executable("rdja_control", "stack")), "--separate", *args]


def node_pids(output: str) -> dict[str, int]:
    """{node: pid} from the stack's start-up line."""
    return {name: int(pid) for name, pid in re.findall(r"(\w+) \(pid (\d+)\)", output)}


def alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return True


def test_rdja_stack_runs_the_loop_with_a_params_file_and_stops_on_sigint(
        graph: Graph, probe: Probe, tmp_path: Path) -> None:
    params = tmp_path / "params.yaml"
    params.write_text("impedance_controller:\n  ros__parameters:\n    Kd: 200.0\n    zeta: 0.8\n")
    commands = probe.subscribe(JointState, RDJA.actuator_commands)
    joints = probe.subscribe(JointState, RDJA.joint_states)
    proc = graph.run("stack", stack_command("--mechanism", "rdja", "--sim", "--params", str(params),
                                            "--log-dir", str(tmp_path / "logs")))
    probe.wait_for(lambda: len(commands) > 500 and len(joints) > 500, 40.0, "the RDJ-DA loop running", graph)
    assert probe.get_parameters("impedance_controller", ["Kd", "zeta"]) == {"Kd": 200.0, "zeta": 0.8}
    # Unloaded, the joint holds q_d = 0 (wall-clock simulation: a few mrad of CPU-stall noise at most).
    q = [m.position[0] for m in joints.messages[-300:]]
    assert np.max(np.abs(q)) < 0.01
    pids = node_pids(proc.output())
    assert set(pids) == {"can_motor_driver", "spring_deflection_estimator", "impedance_controller"}
    assert proc.interrupt(timeout=20.0) == 0
    assert not any(alive(pid) for pid in pids.values()), "a node outlived the stack"
    for name in pids:
        assert (tmp_path / "logs" / f"{name}.log").stat().st_size > 0


def test_a_node_that_dies_is_named_with_its_exit_code_and_output(graph: Graph, tmp_path: Path) -> None:
    proc = graph.run("stack", stack_command("--mechanism", "rdja", "--sim", "-p", "impedance_controller:alpha:=0.5"))
    deadline = time.monotonic() + 40.0
    while proc.alive():
        assert time.monotonic() < deadline, "the stack did not stop after its controller died"
        time.sleep(0.1)
    out = proc.output()
    assert proc.popen.returncode == 1
    assert "node impedance_controller died with exit code 2" in out
    assert "does not match the hardware" in out                         # the tail of its output
    assert not any(alive(pid) for pid in node_pids(out).values())


def test_arm_stack_starts_the_arm_graph(graph: Graph, probe: Probe) -> None:
    wrench = probe.subscribe(WrenchStamped, ARM.end_effector_wrench)
    commands = probe.subscribe(JointState, ARM.actuator_commands)
    proc = graph.run("stack", stack_command("--mechanism", "arm", "--sim"))
    probe.wait_for(lambda: len(wrench) > 100 and len(commands) > 100, 40.0, "the arm graph running", graph)
    assert probe.get_parameters("arm_1m2b_controller", ["co_contraction"]) == {"co_contraction": 5.0}
    assert proc.interrupt(timeout=20.0) == 0
