"""Publishers the stack does not expect, in wall clock as they were found: a second stack on the same domain,
an outside command stream beside the controller.

What must hold: a second driver of the same name in the graph is refused at start, before it touches a bus
(exit 2, the reason on stderr), and the first stack runs on; two stacks of the same hardware in namespaces
of their own share /diagnostics, yet a halt of one holds only its own controller (composed: the hold
travels with the sample; separate: the controller follows only the status of the driver that subscribes
its command topic); and an open-loop command stream beside a controller is named in the driver's
diagnostics and refused once the controller has answered the samples, so it neither mixes into the
controller's commands nor takes the drives over from a hold, after ~/recover with the controller running or
gone: actuator 1 never moves fast (the finding: 79 rad/s against its 67.5 rad/s limit, after the stream
released a hold).
"""

from __future__ import annotations

import threading
import time
from pathlib import Path

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from rdja_faults import safety_message, status
from rdja_testing import Graph, NodeProcess, Probe, Recorder
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from rdja_msgs_py.conversions import joint_state
from rdja_msgs_py.names import DIAGNOSTICS, RDJA, RDJA_ACTUATORS
from rdja_msgs_py.node_support import DISCOVERY_WAIT

pytestmark = pytest.mark.system

#: What a controller logs when it follows its driver's halt.
HALT_FOLLOWED = "the driver holds the drives (halted (quick stop))"
#: A driver in lockstep at most real time (no deadline a loaded host can make it miss).
LOCKSTEP = {"lockstep": True, "lockstep_rate": 1.0}


def _running(probe: Probe, graph: Graph, truth: Recorder, what: str, n: int = 300) -> None:
    start = len(truth)
    probe.wait_for(lambda: len(truth) > start + n, 60.0, what, graph)


def _call(probe: Probe, service: str) -> Trigger.Response:
    r = probe.call(Trigger, service, Trigger.Request(), timeout=30.0)
    assert r.success, f"{service}: {r.message}"
    return r


def test_a_second_driver_of_the_same_name_is_refused_at_start(graph: Graph, probe: Probe) -> None:
    truth = probe.subscribe(JointState, RDJA.sim_ground_truth)
    first = graph.start("rdja_control", "composed_stack", params={"can_motor_driver:simulate": True})
    _running(probe, graph, truth, "the first stack running")
    alone = {"simulate": True, "discovery_wait": DISCOVERY_WAIT}          # the default wait, as users get it
    composed = {"can_motor_driver:simulate": True, "can_motor_driver:discovery_wait": DISCOVERY_WAIT}
    for package, exe, params in (("rdja_drivers", "can_motor_driver", alone),
                                 ("rdja_control", "composed_stack", composed)):
        second = graph.start(package, exe, params=params)
        try:
            assert second.popen.wait(60.0) == 2, second.output()[-3000:]
        finally:
            second.interrupt()
        out = second.output()
        assert "cannot start" in out and "another node named /can_motor_driver is in the graph" in out, out[-3000:]
        assert "bus up" not in out and "drives enabled" not in out, out[-3000:]
        graph.processes.remove(second)
    _running(probe, graph, truth, "the first stack running on")
    assert first.alive()


def _stack_b(graph: Graph) -> dict[str, NodeProcess]:
    """The RDJ-DA stack in /b as separate processes (the same hardware as /a's), in lockstep at most real time
    (its nodes on the wall clock: /a publishes a /clock too)."""
    ns = ["--ros-args", "-r", "__ns:=/b"]
    return {"driver": graph.start("rdja_drivers", "can_motor_driver", args=ns, params=LOCKSTEP | {"simulate": True}),
            "estimator": graph.start("rdja_control", "spring_deflection_estimator", args=ns),
            "controller": graph.start("rdja_control", "impedance_controller", args=ns, params={"input_timeout": 2.0})}


def test_a_halt_of_another_stack_on_the_domain_holds_only_its_own_controller(graph: Graph, probe: Probe,
                                                                            tmp_path: Path) -> None:
    """/a composed and /b in separate processes, both nagai2011 on one domain, each in lockstep at most real
    time (a fault stop a loaded host could cause would mask the halt): /a's halt is followed by /a's
    controller only, /b's halt by /b's only."""
    truth_a = probe.subscribe(JointState, "/a/" + RDJA.sim_ground_truth)
    truth_b = probe.subscribe(JointState, "/b/" + RDJA.sim_ground_truth)
    stack_a = tmp_path / "a.yaml"        # (a node-scoped -p names a node without its namespace)
    stack_a.write_text("/a/can_motor_driver:\n  ros__parameters:\n    simulate: true\n    lockstep: true\n"
                       "    lockstep_rate: 1.0\n/a/impedance_controller:\n  ros__parameters:\n"
                       "    input_timeout: 2.0\n")
    a = graph.start("rdja_control", "composed_stack", args=["--ros-args", "-r", "__ns:=/a"], params_file=stack_a)
    b = _stack_b(graph)
    _running(probe, graph, truth_a, "stack /a running")
    _running(probe, graph, truth_b, "stack /b running")
    probe.wait_for(lambda: "no reference yet: holding the output" in b["controller"].output(), 30.0,
                   "/b's controller commanding", graph)
    time.sleep(1.0)                           # (both controllers have heard their drivers' statuses by now)

    _call(probe, "/a/can_motor_driver/halt")
    probe.wait_for(lambda: HALT_FOLLOWED in a.output(), 20.0, "/a's controller following /a's halt", graph)
    time.sleep(1.5)                           # three periods of /a's driver's diagnostics for /b to hear
    assert HALT_FOLLOWED not in b["controller"].output(), b["controller"].output()[-3000:]
    _call(probe, "/a/can_motor_driver/recover")

    _call(probe, "/b/can_motor_driver/halt")
    probe.wait_for(lambda: HALT_FOLLOWED in b["controller"].output(), 20.0,
                   "/b's controller following /b's halt (its own driver's status on /diagnostics)", graph)
    time.sleep(1.5)
    assert a.output().count(HALT_FOLLOWED) == 1, a.output()[-3000:]
    _call(probe, "/b/can_motor_driver/recover")
    graph.check_alive()


class _Stream:
    """An open-loop command stream on rdja/actuator_commands from the probe's process: (3, 0) N m stamped
    with the wall clock, every 2 ms, from a thread of its own."""

    def __init__(self, probe: Probe) -> None:
        self.pub = probe.publisher(JointState, RDJA.actuator_commands)
        self.probe = probe
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self.sent = 0

    def _run(self) -> None:
        while not self._stop.is_set():
            self.pub.publish(joint_state(self.probe.now(), RDJA_ACTUATORS, effort=(3.0, 0.0)))
            self.sent += 1
            time.sleep(0.002)

    def __enter__(self) -> _Stream:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join(2.0)


def _commands(diag: Recorder) -> dict[str, str]:
    s = status(diag, "commands")
    return {} if s is None else {kv.key: kv.value for kv in s.values}


@pytest.mark.parametrize("lockstep", [False, True], ids=["wall-clock", "lockstep"])
def test_an_open_loop_stream_beside_the_controller_is_refused_and_releases_no_hold(graph: Graph, probe: Probe,
                                                                                   lockstep: bool) -> None:
    """Wall clock, as found; in lockstep (at most real time) too, which a loaded host cannot keep from running
    (the stream, stamped with the wall clock, is an open-loop publisher there as well)."""
    diag = probe.subscribe(DiagnosticArray, DIAGNOSTICS)
    truth = probe.subscribe(JointState, RDJA.sim_ground_truth)
    sim_time = {"use_sim_time": True} if lockstep else {}
    graph.start("rdja_drivers", "can_motor_driver", params={
        "simulate": True, **({"lockstep": True, "lockstep_rate": 1.0, "lockstep_wait": 0.05} if lockstep else {})})
    graph.start("rdja_control", "spring_deflection_estimator", params=sim_time)
    controller = graph.start("rdja_control", "impedance_controller", params=sim_time)
    _running(probe, graph, truth, "the separate stack running")
    deadline = time.monotonic() + 60.0
    while int(_commands(diag).get("on_time", "0")) <= 500:
        if time.monotonic() > deadline:    # (answers seconds old are refused as stale: no controller at all)
            pytest.skip(f"the host did not run the separate chain: its commands never came on time "
                        f"({_commands(diag)})")
        time.sleep(0.1)
    driver = graph.processes[0]
    with _Stream(probe) as stream:
        # the driver names both publishers, and refuses the stream while the controller answers the samples
        probe.wait_for(lambda: _commands(diag).get("foreign_publishers") == "/impedance_controller, /test_probe"
                       and int(_commands(diag).get("refused", "0")) > 100, 30.0,
                       "the driver's warning and its refusals", graph, lambda: _commands(diag))
        assert "answers no sample of this driver" in _commands(diag)["last_refused"]
        assert "2 publishers on /rdja/actuator_commands: /impedance_controller, /test_probe" in driver.output()
        # a halt and ~/recover: the controller takes the drives over, not the stream
        _call(probe, "/can_motor_driver/halt")
        probe.wait_for(lambda: "halted" in safety_message(diag), 10.0, "the drives halted", graph)
        _call(probe, "/can_motor_driver/recover")
        # (on a loaded host the driver follows it with bursts of late commands, its WARN, or its watchdog stops)
        probe.wait_for(lambda: safety_message(diag) in ("no fault",) or "watchdog" in safety_message(diag)
                       or safety_message(diag).startswith("burst: "), 20.0,
                       "the controller in charge again", graph, lambda: safety_message(diag))
        # the controller gone: the driver stops and holds the drives (its watchdog, or the command timeout);
        # after ~/recover the stream, refused still, releases no hold
        assert controller.interrupt() == 0
        graph.processes.remove(controller)
        probe.wait_for(lambda: "fault stop" in safety_message(diag) or "holding" in safety_message(diag), 10.0,
                       "the driver's stop with the controller gone", graph, lambda: safety_message(diag))
        if "fault stop" in safety_message(diag):
            _call(probe, "/can_motor_driver/recover")
            probe.wait_for(lambda: "holding" in safety_message(diag), 10.0, "the hold after the recovery", graph,
                           lambda: safety_message(diag))
        t_held = time.monotonic()
        n = stream.sent
        time.sleep(2.0)
        assert stream.sent > n + 200
        assert "holding" in safety_message(diag), safety_message(diag)
        held = truth.since(t_held)
    speed = max(abs(m.velocity[0]) for m in truth.messages)
    moved = float(np.ptp([m.position[0] for m in held]))
    print(f"open-loop stream of {stream.sent} commands: actuator 1 at most {speed:.3f} rad/s; held {moved * 1e3:.2f} "
          f"mrad over 2 s with the controller gone")
    assert speed < 5.0, f"actuator 1 reached {speed:.2f} rad/s (its limit 67.5 rad/s)"
    assert moved < 0.01, f"actuator 1 moved {moved:.4f} rad while the driver held it"
