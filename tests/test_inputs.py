"""References that never lock the controller out or mislead it, in the composed graph on the wall clock.

A reference stamped in 2036 is refused, and the references after it are taken (the stamp rules of
rdja_control.setpoint_gate); references outside rdja_bench.urdf's range (|q_d| <= 1.676 rad: J1 = 1/3 of
actuator 1's +-6.2832 rad, 10 % inside; |q_d'| <= 20.25 rad/s) are refused with the figures and change
nothing, and no limit stop follows; an unstamped reference (what ``ros2 topic pub`` sends) is taken as
given now. Reference steps of 1.5 rad with no load move the output by 1.5 rad (eq. 42 at rest) and the
estimator finds no impossible state on the way (its observer mismatch judged once it persists,
rdja_control.rdja.plausibility).
"""

from __future__ import annotations

import time

import pytest
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rdja_testing import Graph, Probe, Recorder
from sensor_msgs.msg import JointState
from test_composed import CONTROLLER, start_composed
from test_control_impedance import driver_commands

from rdja_msgs_py import qos
from rdja_msgs_py.conversions import joint_state
from rdja_msgs_py.names import DIAGNOSTICS, RDJA

pytestmark = pytest.mark.system

OUTPUT = 2                     # index of the output joint in rdja/sim/ground_truth
ESTIMATOR = "spring_deflection_estimator"


def _status(diag: Recorder, prefix: str) -> dict[str, str] | None:
    for msg in reversed(diag.messages):
        for st in msg.status:
            if st.name.startswith(prefix):
                return {kv.key: kv.value for kv in st.values}
    return None


def _q_d(diag: Recorder) -> float | None:
    st = _status(diag, f"{CONTROLLER}: impedance")
    return None if st is None else float(st["q_d_rad"])


def _output(truth: Recorder) -> float:
    return float(truth.last().position[OUTPUT])


def test_references_stamps_ranges_and_a_1_5_rad_step_wall_clock(graph: Graph, probe: Probe) -> None:
    diag = probe.subscribe(DiagnosticArray, DIAGNOSTICS)
    truth, _ = start_composed(graph, probe, lockstep=False, diagnostic_period=0.2)
    ref = probe.publisher(JointState, RDJA.reference, qos.COMMAND_INPUT)
    probe.wait_matched(ref, 20.0, graph)
    probe.wait_for(lambda: _q_d(diag) is not None, 10.0, "the controller's diagnostics", graph)

    def send(q_d: float, q_d_dot: float = 0.0, stamp: Time | None = None) -> None:
        ref.publish(joint_state(probe.now() if stamp is None else stamp, ("output",), position=(q_d,),
                                velocity=(q_d_dot,)))

    def taken(q_d: float, what: str) -> None:
        probe.wait_for(lambda: _q_d(diag) == q_d, 10.0, f"q_d = {q_d} rad ({what}) in the diagnostics", graph,
                       lambda: _q_d(diag))

    def refused(text: str, before: float) -> None:
        probe.wait_for(lambda: text in graph.processes[0].output(), 10.0, f"the refusal {text!r} logged", graph)
        time.sleep(0.5)                                          # two diagnostics later: nothing changed
        assert _q_d(diag) == before

    # 1. A reference stamped in 2036 (2.08e9 s): refused; the references after it are taken.
    send(0.3, stamp=Time(sec=2_085_000_000, nanosec=0))
    refused("ahead of this node's clock", 0.0)
    for q_d in (0.2, 0.25):
        send(q_d)
        taken(q_d, "stamped now, after the one in 2036")

    # 2. Out of range: refused with the figures, the last reference stays and nothing stops.
    for q_d, q_d_dot, text in ((10.0, 0.0, "q_d = 10 rad is outside [-1.676, 1.676] rad"),
                               (1e300, 0.0, "q_d = 1e+300 rad is outside"),
                               (0.0, 1e6, "|q_d'| = 1e+06 rad/s is beyond 20.25 rad/s")):
        send(q_d, q_d_dot)
        refused(text, 0.25)
    fault = driver_commands(diag, "safety").get("fault", "none")
    assert fault == "none", f"a stop after the refused references: {fault}"

    # 3. Unstamped (stamp 0, as ros2 topic pub sends it): now.
    send(-0.1, stamp=Time())
    taken(-0.1, "unstamped")

    # 4. Steps of 1.5 rad each way, no load: the output gets there, the estimator sees no impossible state.
    for q_d in (1.5, 0.0, 1.5, 0.0):
        send(q_d)
        taken(q_d, "a 1.5 rad step")
        probe.wait_for(lambda q_d=q_d: abs(_output(truth) - q_d) < 0.02, 10.0,  # type: ignore[misc]
                       f"the output at {q_d} rad", graph, lambda: _output(truth))
        time.sleep(0.3)
    log = graph.processes[0].output()
    errors = [s.message for m in diag.messages for s in m.status
              if s.name.startswith(ESTIMATOR) and s.level == DiagnosticStatus.ERROR]
    assert "implausible" not in log and "impossible state" not in log and not errors, (
        errors[:3], [line for line in log.splitlines() if "implausible" in line][:3])
    est = _status(diag, ESTIMATOR)
    assert est is not None and int(est.get("dropped_implausible", "0")) == 0, est
    fault = driver_commands(diag, "safety").get("fault", "none")
    assert fault == "none", f"a stop during the 1.5 rad steps: {fault}"
