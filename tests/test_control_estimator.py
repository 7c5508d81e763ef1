"""spring_deflection_estimator as a process, fed actuator samples by the test: kinematics, springs,
observer, malformed and stale input, spring-zero calibration, the torque-sensor source."""

from __future__ import annotations

import math
import time
from typing import Any

import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import WrenchStamped
from rdja_testing import Graph, Probe, Recorder
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from rdja_description.params import load_rdja
from rdja_description.rdja.model import RdjaModel
from rdja_msgs_py.conversions import joint_state, read_joint_state, seconds_to_stamp, stamp_to_seconds, wrench_stamped
from rdja_msgs_py.names import DIAGNOSTICS, OUTPUT_FRAME, RDJA, RDJA_ACTUATORS, RDJA_JOINTS

pytestmark = pytest.mark.system

MODEL = RdjaModel.from_params(load_rdja("nagai2011"))


def held_sample(t: float, q_A2: float, tau_E: float, zero: float = 0.0, q_A1: float = 0.1) -> JointState:
    """Actuators at rest holding the external torque tau_E with the spring deflected q_A2 - zero (eq. 40-41)."""
    m = MODEL
    tau_Am1 = -m.J1 * tau_E
    tau_Am2 = m.K_r * (q_A2 - zero) - m.J2 * tau_E
    return joint_state(seconds_to_stamp(t), RDJA_ACTUATORS, position=(q_A1, q_A2), velocity=(0.0, 0.0),
                       effort=(tau_Am1, tau_Am2))


def feed(probe: Probe, pub: Any, msgs: list[JointState], out: Recorder | None = None) -> None:
    """Publish ``msgs``; with ``out``, each one after the estimate of the one before arrived (so a busy
    machine drops nothing from the keep-last queues); without, at most 4 (the CONTROL queues keep 5)."""
    assert out is not None or len(msgs) <= 4, "more samples without estimates than a CONTROL queue holds"
    for msg in msgs:
        n = len(out) if out is not None else 0
        pub.publish(msg)
        if out is not None:
            deadline = time.monotonic() + 2.0
            while len(out) <= n and time.monotonic() < deadline:
                time.sleep(0.0005)


def connected(probe: Probe, graph: Graph, pub: Any) -> None:
    probe.wait_matched(pub, 20.0, graph)


def last_status(diag: Recorder, name: str) -> DiagnosticStatus | None:
    for msg in reversed(diag.messages):
        for s in msg.status:
            if s.name.startswith(name):
                return s
    return None


def test_estimates_kinematics_springs_and_external_torque(graph: Graph, probe: Probe) -> None:
    graph.start("rdja_control", "spring_deflection_estimator")
    js = probe.subscribe(JointState, RDJA.joint_states)
    wr = probe.subscribe(WrenchStamped, RDJA.external_wrench)
    pub = probe.publisher(JointState, RDJA.actuator_states)
    connected(probe, graph, pub)
    tau_E, q_A2 = 3.0, 0.02
    feed(probe, pub, [held_sample(50.0 + k * 1e-3, q_A2, tau_E) for k in range(300)], out=js)
    probe.wait_for(lambda: len(js) >= 295 and len(wr) >= 295, 10.0, "estimates of 300 samples", graph)
    last = js.last()
    s = read_joint_state(last, RDJA_JOINTS, require=("position", "velocity", "effort"))
    assert s.position is not None and s.effort is not None and s.velocity is not None
    q1, q2 = MODEL.J1 * 0.1, MODEL.J2 * q_A2                       # eq. 17
    assert s.position.tolist() == pytest.approx([q1 + q2, q1, q2, q_A2], abs=1e-12)
    assert s.effort[3] == pytest.approx(-MODEL.K_r * q_A2)          # tau_A2k = -K_r q_A2e (eq. 39)
    assert s.velocity.tolist() == pytest.approx([0.0, 0.0, 0.0, 0.0], abs=1e-9)
    # Observer (200 rad/s): after 0.3 s = 60 time constants the held torque is the external one.
    assert s.effort[0] == pytest.approx(tau_E, rel=1e-3)
    w = wr.last()
    assert w.header.frame_id == OUTPUT_FRAME and w.wrench.torque.z == pytest.approx(tau_E, rel=1e-3)
    # Both outputs of a sample carry its stamp.
    stamps_js = {stamp_to_seconds(m.header.stamp) for m in js.messages}
    stamps_wr = {stamp_to_seconds(m.header.stamp) for m in wr.messages}
    assert stamps_js == stamps_wr
    assert max(stamps_js) == pytest.approx(50.0 + 299e-3)


def test_malformed_and_stale_samples_are_dropped_and_reported(graph: Graph, probe: Probe) -> None:
    graph.start("rdja_control", "spring_deflection_estimator", params={"diagnostic_period": 0.2})
    js = probe.subscribe(JointState, RDJA.joint_states)
    diag = probe.subscribe(DiagnosticArray, DIAGNOSTICS)
    pub = probe.publisher(JointState, RDJA.actuator_states)
    connected(probe, graph, pub)
    good = [held_sample(10.0 + k * 1e-3, 0.0, 0.0) for k in range(5)]
    nan = held_sample(10.010, 0.0, 0.0)
    nan.position = [float("nan"), 0.0]
    wrong_names = joint_state(seconds_to_stamp(10.011), ("motor1", "motor2"), position=(0, 0), velocity=(0, 0),
                              effort=(0, 0))
    short = joint_state(seconds_to_stamp(10.012), ("actuator1",), position=(0,), velocity=(0,), effort=(0,))
    no_effort = joint_state(seconds_to_stamp(10.013), RDJA_ACTUATORS, position=(0, 0), velocity=(0, 0))
    stale = held_sample(10.002, 0.0, 0.0)   # older than the last accepted sample
    # Never more samples in flight than a keep-last queue of 5 holds, whatever the estimator's stalls.
    feed(probe, pub, good, out=js)

    def dropped() -> dict[str, str]:
        st = last_status(diag, "spring_deflection_estimator")
        v = {kv.key: kv.value for kv in st.values} if st is not None else {}
        return {k: v.get(f"dropped_{k}", "") for k in ("malformed", "stale")}

    feed(probe, pub, [nan, wrong_names, short, no_effort])
    probe.wait_for(lambda: dropped()["malformed"] == "4", 10.0, "4 malformed samples in the diagnostics", graph,
                   dropped)
    feed(probe, pub, [stale, held_sample(10.020, 0.0, 0.0)])
    probe.wait_for(lambda: dropped() == {"malformed": "4", "stale": "1"} and len(js) >= 6, 10.0,
                   "4 malformed and 1 stale sample in the diagnostics, 6 estimates", graph, dropped)
    stamps = [round(stamp_to_seconds(m.header.stamp), 6) for m in js.messages]
    assert stamps == [10.0, 10.001, 10.002, 10.003, 10.004, 10.02]   # only the good ones, in order
    for m in js.messages:
        s = read_joint_state(m, RDJA_JOINTS)
        assert s.position is not None and all(math.isfinite(x) for x in s.position)


def test_spring_zero_calibration_at_rest(graph: Graph, probe: Probe) -> None:
    graph.start("rdja_control", "spring_deflection_estimator", params={"calibration_window": 0.2})
    js = probe.subscribe(JointState, RDJA.joint_states)
    pub = probe.publisher(JointState, RDJA.actuator_states)
    connected(probe, graph, pub)
    node = "/spring_deflection_estimator/calibrate_spring_zero"
    early = probe.call(Trigger, node, Trigger.Request())
    assert not early.success and "need" in early.message
    zero = 0.0123
    # Held at rest under 2 N m with the motors holding: the static balance finds the zero anyway.
    feed(probe, pub, [held_sample(20.0 + k * 1e-3, zero + 0.015, 2.0, zero=zero) for k in range(250)], out=js)
    probe.wait_for(lambda: len(js) >= 240, 10.0, "250 samples", graph)
    result = probe.call(Trigger, node, Trigger.Request())
    assert result.success, result.message
    assert probe.get_parameters("spring_deflection_estimator", ["spring_zero"])["spring_zero"] == pytest.approx(
        zero, abs=1e-9)
    js.clear()
    feed(probe, pub, [held_sample(20.3 + k * 1e-3, zero + 0.015, 2.0, zero=zero) for k in range(5)], out=js)
    probe.wait_for(lambda: len(js) >= 4, 10.0, "samples after the calibration", graph)
    s = read_joint_state(js.last(), RDJA_JOINTS, require=("position", "effort"))
    assert s.position is not None and s.effort is not None
    assert s.position[3] == pytest.approx(0.015, abs=1e-9)       # deflection from the calibrated zero
    assert s.effort[3] == pytest.approx(-MODEL.K_r * 0.015, rel=1e-6)
    # Moving: refused, the zero stays.
    moving = [held_sample(21.0 + k * 1e-3, 0.0, 0.0) for k in range(250)]
    for k, msg in enumerate(moving):
        msg.velocity = [0.5 * math.sin(0.05 * k), 0.0]
    feed(probe, pub, moving, out=js)
    probe.wait_for(lambda: stamp_to_seconds(js.last().header.stamp) >= 21.249 - 1e-9, 10.0,
                   "the estimate of the last moving sample", graph)
    refused = probe.call(Trigger, node, Trigger.Request())
    assert not refused.success and "not at rest" in refused.message
    assert probe.get_parameters("spring_deflection_estimator", ["spring_zero"])["spring_zero"] == pytest.approx(
        zero, abs=1e-9)
    bad = probe.set_parameters("spring_deflection_estimator", {"spring_zero": 1.0})[0]
    assert not bad.successful and bad.reason     # beyond the stroke 0.331 rad


def test_torque_sensor_replaces_the_observer(graph: Graph, probe: Probe) -> None:
    graph.start("rdja_control", "spring_deflection_estimator",
                params={"torque_sensor_topic": "rdja/torque_sensor", "diagnostic_period": 0.2})
    wr = probe.subscribe(WrenchStamped, RDJA.external_wrench)
    js = probe.subscribe(JointState, RDJA.joint_states)
    diag = probe.subscribe(DiagnosticArray, DIAGNOSTICS)
    pub = probe.publisher(JointState, RDJA.actuator_states)
    sensor = probe.publisher(WrenchStamped, "rdja/torque_sensor")
    connected(probe, graph, pub)
    connected(probe, graph, sensor)
    # No sensor reading: no external torque, hence no sample out, and the diagnostics say why.
    feed(probe, pub, [held_sample(30.0 + k * 1e-3, 0.0, 0.0) for k in range(3)])

    def stale_reported() -> bool:
        st = last_status(diag, "spring_deflection_estimator")
        return st is not None and "torque sensor" in st.message
    probe.wait_for(stale_reported, 10.0, "the missing torque sensor in the diagnostics", graph)
    assert len(wr) == 0 and len(js) == 0
    # A reading, then the sample of its stamp, each pair after the estimate of the one before. The two
    # topics have no order between them: a stalled estimator may take the first sample before its
    # reading (and drop it, no reading yet); from the second on, the reading before is 1 ms old.
    for k in range(6):
        t = 30.01 + k * 1e-3
        sensor.publish(wrench_stamped(seconds_to_stamp(t), OUTPUT_FRAME, torque=(0.0, 0.0, -4.25)))
        feed(probe, pub, [held_sample(t, 0.0, 0.0)], out=wr if k else None)
    probe.wait_for(lambda: len(wr) >= 5, 10.0, "external torque from the sensor", graph, lambda: len(wr))
    assert all(m.wrench.torque.z == -4.25 for m in wr.messages)


def test_an_impossible_external_torque_is_dropped_and_reported(graph: Graph, probe: Probe) -> None:
    """Held at rest under 100 N m (inside the 124.6 N m motor 1 balances through N1 = 60 and J1 = 1/3): published.
    Then samples that report 300 N m, beyond tau_E_margin (2) x 124.6 = 249.1 N m (the observer passes the
    bound within one sample at 2000 rad/s): none beyond it is published, they are counted, and the
    diagnostics are an ERROR that names the figure and the bound. A stale sample before them (logged as a
    warning, the impossible ones as errors) does not stop the node: rclpy refuses two severities at one
    call site, which once made the first impossible sample after a stale one kill the estimator."""
    graph.start("rdja_control", "spring_deflection_estimator", params={"diagnostic_period": 0.2})
    wr = probe.subscribe(WrenchStamped, RDJA.external_wrench)
    diag = probe.subscribe(DiagnosticArray, DIAGNOSTICS)
    pub = probe.publisher(JointState, RDJA.actuator_states)
    connected(probe, graph, pub)
    feed(probe, pub, [held_sample(30.0 + k * 1e-3, 0.0, 100.0) for k in range(30)], out=wr)
    probe.wait_for(lambda: len(wr) >= 30, 10.0, "30 plausible estimates", graph)
    feed(probe, pub, [held_sample(30.0, 0.0, 100.0)])                                  # stale: a warning
    feed(probe, pub, [held_sample(30.03 + k * 1e-3, 0.0, 300.0) for k in range(4)])   # fits the keep-last queue

    def reported() -> bool:
        st = last_status(diag, "spring_deflection_estimator")
        counted = st is not None and int({kv.key: kv.value for kv in st.values}.get("dropped_implausible", "0")) >= 3
        error = any(s.name.startswith("spring_deflection_estimator") and s.level == DiagnosticStatus.ERROR
                    and "tau_E = " in s.message and "249.1 N m" in s.message for m in diag.messages for s in m.status)
        return counted and error
    probe.wait_for(reported, 10.0, "the impossible samples counted and an ERROR naming the bound", graph)
    time.sleep(0.5)
    graph.check_alive()                     # a warning and errors logged, the node still running
    published = [m.wrench.torque.z for m in wr.messages]
    print(f"{len(published)} estimates published, largest {max(published):.2f} N m; bound 249.1 N m")
    assert max(published) <= 249.12 and len(published) <= 31
    assert published[29] == pytest.approx(100.0, rel=1e-4)


def test_samples_that_waited_in_a_backlog_are_dropped(graph: Graph, probe: Probe) -> None:
    """A stream stamped 5 s in the past (a bag replayed with its stamps, no use_sim_time) is estimated: its
    offset is the stream's own. Samples that then arrive 0.5 s later than their stamps say (what a reader
    starved of CPU finds waiting in the transport) are dropped as stale, the next fresh one estimated."""
    graph.start("rdja_control", "spring_deflection_estimator", params={"diagnostic_period": 0.2})
    js = probe.subscribe(JointState, RDJA.joint_states)
    diag = probe.subscribe(DiagnosticArray, DIAGNOSTICS)
    pub = probe.publisher(JointState, RDJA.actuator_states)
    connected(probe, graph, pub)
    offset = 5.0
    for _ in range(50):                          # each stamped as it goes out
        feed(probe, pub, [held_sample(time.time() - offset, 0.0, 0.0)], out=js)
    assert len(js) == 50, f"{len(js)} of 50 samples of a stream 5 s behind the clock estimated"
    last = stamp_to_seconds(js.last().header.stamp)
    time.sleep(0.5)
    feed(probe, pub, [held_sample(last + 1e-3 * (k + 1), 0.0, 0.0) for k in range(4)])   # 0.5 s late

    def stale() -> str:
        st = last_status(diag, "spring_deflection_estimator")
        return next((kv.value for kv in st.values if kv.key == "dropped_stale"), "") if st is not None else ""

    probe.wait_for(lambda: stale() == "4", 10.0, "4 stale samples in the diagnostics", graph, stale)
    feed(probe, pub, [held_sample(time.time() - offset, 0.0, 0.0)], out=js)
    assert len(js) == 51, "the fresh sample after the backlog was not estimated"
    assert stamp_to_seconds(js.last().header.stamp) > last + 0.4
