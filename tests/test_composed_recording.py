"""The composed container's own bag recorder (``composed_stack --record``): the 1 kHz topics written from the
threads that publish them, the others over DDS, into a rosbag2 bag another process can read.

What must hold: every sample of the chain is in the bag (stamps one SYNC apart, none missing), each as the
same CDR a DDS reader in another process gets, with the controller's parameters and their live change;
a load from another process is recorded over DDS; a publisher in another process on the loop's command
topic is warned about by the driver and the recorder, by name, and its messages are not recorded (the bag
holds the loop's commands only); a recorded topic that is not the loop's and gains a publisher in another
process is recorded over DDS from then on; and under the load the bag's ground truth shows the static
stiffness of eq. 42, q = tau / Kd.
"""

from __future__ import annotations

import itertools
import json
import time
from pathlib import Path
from typing import Any

import pytest
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
from rclpy.serialization import deserialize_message
from rdja_testing import Graph, Probe
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger
from test_control_impedance import ramp_load, wait_sim

from rdja_msgs_py import qos
from rdja_msgs_py.bags.reading import custom_data, open_bag, raw_messages
from rdja_msgs_py.conversions import stamp_to_seconds
from rdja_msgs_py.names import DIAGNOSTICS, RDJA, RDJA_ACTUATORS

pytestmark = pytest.mark.system

CONTROLLER = "impedance_controller"
CHAIN = (RDJA.actuator_states, RDJA.joint_states, RDJA.external_wrench, RDJA.actuator_commands,
         RDJA.sim_ground_truth)
TOPICS = (*CHAIN, RDJA.sim_external_wrench, DIAGNOSTICS)


def _bag(path: Path) -> tuple[dict[str, list[tuple[int, bytes]]], dict[str, str]]:
    """{topic: [(receive ns, CDR)]} and the custom data of a closed bag."""
    with open_bag(path) as reader:
        out: dict[str, list[tuple[int, bytes]]] = {c.topic: [] for c in reader.connections}
        for conn, t, data in raw_messages(reader, list(reader.connections), str(path)):
            out[conn.topic].append((t, data))
        return out, custom_data(reader)


def _stamps_ns(items: list[tuple[int, bytes]], msg_type: Any = JointState) -> list[int]:
    msgs = [deserialize_message(d, msg_type) for _, d in items]
    return [m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec for m in msgs]


def _call(probe: Probe, service: str) -> Trigger.Response:
    return probe.call(Trigger, service, Trigger.Request(), timeout=30.0)


def _foreign(diag: Any, name: str) -> str:
    """The ``foreign_publishers`` value of the newest status ``name`` on /diagnostics ("" before one)."""
    for msg in reversed(diag.messages):
        for status in msg.status:
            if status.name == name:
                return next((kv.value for kv in status.values if kv.key == "foreign_publishers"), "")
    return ""


def _marked(names: Any) -> JointState:
    msg = JointState()
    msg.name = list(names)
    msg.effort = [123.0 + k for k in range(len(msg.name))]
    return msg


def test_the_composed_recorder_takes_every_sample_in_process_and_the_rest_over_dds(
        graph: Graph, probe: Probe, tmp_path: Path) -> None:
    bag = tmp_path / "bag"
    seen = probe.subscribe(JointState, RDJA.actuator_states)       # a DDS reader in another process
    truth_dds = probe.subscribe(JointState, RDJA.sim_ground_truth)
    diag = probe.subscribe(DiagnosticArray, DIAGNOSTICS)
    node = graph.start("rdja_control", "composed_stack",
                       args=["--record", str(bag), "--record-topics", *TOPICS, "--record-on-request"],
                       params={"can_motor_driver:simulate": True, "can_motor_driver:lockstep": True,
                               "can_motor_driver:lockstep_rate": 1.0, f"{CONTROLLER}:input_timeout": 2.0})
    probe.wait_for(lambda: len(seen) > 300, 60.0, "the composed loop running", graph)
    load = probe.publisher(WrenchStamped, RDJA.sim_external_wrench, qos.COMMAND_INPUT)
    assert not bag.exists(), "on request: no bag before ~/record"

    deadline = time.monotonic() + 30.0
    while "not yet published" in (state := _call(probe, "/rdja_bag_recorder/record")).message:
        assert time.monotonic() < deadline, state.message
        time.sleep(0.1)
    assert state.success and f"recording {len(TOPICS) + 1} topics" in state.message, state.message
    assert probe.set_parameters(CONTROLLER, {"Kd": 200.0})[0].successful
    tau = 2.0
    ramp_load(probe, load, truth_dds, 0.0, tau, 0.3)
    wait_sim(truth_dds, 1.5, graph)

    # A publisher in another process on the loop's command topic: the driver and the recorder name it on
    # /diagnostics; its messages are not the loop's and stay out of the bag.
    intruder = probe.publisher(JointState, RDJA.actuator_commands)
    commands_topic = "/" + RDJA.actuator_commands
    probe.wait_for(lambda: _foreign(diag, "can_motor_driver: commands") == "/test_probe"
                   and _foreign(diag, "/rdja_bag_recorder") == f"{commands_topic}: /test_probe", 20.0,
                   "the driver's and the recorder's warnings naming the intruder", graph,
                   lambda: (_foreign(diag, "can_motor_driver: commands"), _foreign(diag, "/rdja_bag_recorder")))
    assert f"{commands_topic} has a publisher that is not the control loop's: /test_probe" in node.output()
    for _ in range(3):
        intruder.publish(_marked(RDJA_ACTUATORS))
        time.sleep(0.05)
    # One on a tapped topic that is not the loop's (the plant's ground truth): from the next discovery on,
    # over DDS.
    truth_intruder = probe.publisher(JointState, RDJA.sim_ground_truth)
    probe.wait_for(lambda: "recorded over DDS from now on" in node.output(), 20.0,
                   "the recorder moving sim/ground_truth to DDS", graph)
    probe.wait_matched(truth_intruder, graph=graph, subscribers=2)       # (this process's reader, the recorder)
    for _ in range(3):
        mark = _marked(("output",))
        mark.header.stamp = truth_dds.last().header.stamp      # (the probe's own reader reads the plant's time)
        truth_intruder.publish(mark)
        time.sleep(0.05)
    wait_sim(truth_dds, 0.3, graph)

    stopped = _call(probe, "/rdja_bag_recorder/stop")
    assert stopped.success and stopped.message.startswith(f"wrote {bag}"), stopped.message
    again = _call(probe, "/rdja_bag_recorder/record")
    assert not again.success and "closed" in again.message
    messages, custom = _bag(bag)

    # The command intruder's messages are not in the bag; the ground-truth intruder's came over DDS, and the
    # plant's kept coming after the move (below).
    def marks(topic: str) -> list[int]:
        return [i for i, (_, d) in enumerate(messages["/" + topic])
                if list(deserialize_message(d, JointState).effort)[:1] == [123.0]]
    assert marks(RDJA.actuator_commands) == [], "the intruder's commands recorded as the loop's"
    truth_marks = marks(RDJA.sim_ground_truth)
    assert len(truth_marks) == 3, "the ground-truth intruder's messages, over DDS"
    messages["/" + RDJA.sim_ground_truth] = [c for i, c in enumerate(messages["/" + RDJA.sim_ground_truth])
                                             if i not in truth_marks]
    # Every SYNC's sample, one period apart, none missing, on each in-process topic; on sim/ground_truth
    # one gap, the move to DDS (until the plant's publisher writes to the recorder's new reader).
    for topic in CHAIN:
        stamps = _stamps_ns(messages["/" + topic], WrenchStamped if topic == RDJA.external_wrench else JointState)
        steps = [b - a for a, b in itertools.pairwise(stamps)]
        gaps = [g for g in steps if g != 1_000_000]
        assert len(stamps) > 1500 and min(steps) == 1_000_000, (topic, len(stamps), sorted(set(steps))[:5])
        if topic == RDJA.sim_ground_truth:
            assert len(gaps) <= 1 and sum(gaps) <= 200_000_000, gaps
            last_state = _stamps_ns(messages["/" + RDJA.actuator_states])[-1]
            assert stamps[-1] > last_state - 50_000_000, "the plant's ground truth kept coming after the move"
        else:
            assert not gaps, (topic, gaps[:5])

    # The same CDR a reader in another process got, sample for sample.
    states = _stamps_ns(messages["/" + RDJA.actuator_states])
    by_stamp = {s: d for s, (_, d) in zip(states, messages["/" + RDJA.actuator_states], strict=True)}
    compared = 0
    for m in seen.messages:
        s = m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec
        if s in by_stamp:
            got = deserialize_message(by_stamp[s], JointState)
            assert (list(got.name), list(got.position), list(got.velocity), list(got.effort)) == (
                list(m.name), list(m.position), list(m.velocity), list(m.effort))
            compared += 1
    assert compared > 1500, compared

    # The load from this process, over DDS; /diagnostics; the parameters and their live change.
    assert any(deserialize_message(d, WrenchStamped).wrench.torque.z == tau
               for _, d in messages["/" + RDJA.sim_external_wrench])
    assert messages[DIAGNOSTICS]
    params = json.loads(custom["rdja.parameters"])
    assert params[f"/{CONTROLLER}"]["Kd"] == 50.0
    changes = json.loads(custom["rdja.parameter_changes"])
    assert [c[1:] for c in changes if c[2] == "Kd"] == [[f"/{CONTROLLER}", "Kd", 200.0]]

    # Eq. 42 in the bag: the true output settled at tau / Kd under the load.
    truth = [deserialize_message(d, JointState) for _, d in messages["/" + RDJA.sim_ground_truth]]
    t_end = stamp_to_seconds(truth[-1].header.stamp)
    q = [m.position[list(m.name).index("output")] for m in truth
         if t_end - 0.8 <= stamp_to_seconds(m.header.stamp) <= t_end - 0.3]
    assert sum(q) / len(q) == pytest.approx(tau / 200.0, rel=0.05)

    assert node.interrupt() == 0, node.output()[-3000:]


def test_a_wall_clock_recording_from_start_up_is_closed_on_sigint(graph: Graph, probe: Probe, tmp_path: Path) -> None:
    bag = tmp_path / "bag"
    seen = probe.subscribe(JointState, RDJA.actuator_states)
    node = graph.start("rdja_control", "composed_stack", args=["--record", str(bag)],
                       params={"can_motor_driver:simulate": True})
    probe.wait_for(lambda: len(seen) > 2000, 60.0, "2 s of the composed loop", graph)
    assert node.interrupt() == 0, node.output()[-3000:]
    assert "rdja-bag: wrote" in node.output()
    messages, custom = _bag(bag)
    # The default topics: every topic of the joint that was published, and /parameter_events.
    assert {"/" + t for t in CHAIN} <= set(messages) and "/parameter_events" in messages
    recorded = set(_stamps_ns(messages["/" + RDJA.actuator_states]))
    received = {m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec for m in seen.messages}
    assert received <= recorded, f"{len(received - recorded)} samples another process got are not in the bag"
    assert f"/{CONTROLLER}" in json.loads(custom["rdja.parameters"])


def test_a_bag_that_exists_is_refused_before_the_drives_start(graph: Graph, tmp_path: Path) -> None:
    bag = tmp_path / "bag"
    bag.mkdir()
    node = graph.start("rdja_control", "composed_stack", args=["--record", str(bag)],
                       params={"can_motor_driver:simulate": True})
    assert node.popen.wait(60.0) == 2
    out = node.output()
    assert "cannot start" in out and "never overwritten" in out, out[-2000:]
    assert "bus up" not in out and "drives enabled" not in out and not any(bag.iterdir())


def test_the_message_of_a_move_to_dds_is_recorded_once(ros_domain: int, tmp_path: Path) -> None:
    """The in-process recorder moves a tapped topic to DDS when a publisher of another node appears on it. A
    publisher that handed a message to the tap just before the move writes it to DDS after (its thread
    preempted between the two, as on a loaded host): should the recorder's new reader have matched by then,
    that message reaches it a second time. The bag holds it once, and the next one over DDS."""
    import threading

    import rclpy
    from builtin_interfaces.msg import Time
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.serialization import serialize_message

    from rdja_control.composed.recorder import InProcessRecorder
    from rdja_control.tools.bag_record import RecordOptions
    from rdja_msgs_py.conversions import joint_state
    from rdja_msgs_py.publishing import RawOut
    from rdja_msgs_py.taps import TAPS

    topic = "/rdja_test/moved"
    rclpy.init(domain_id=ros_domain)
    executor = SingleThreadedExecutor()
    try:
        plant = rclpy.create_node("plant_side")
        out = RawOut(plant, JointState, topic)
        recorder = InProcessRecorder(RecordOptions(output=tmp_path / "bag", topics=(topic,), parameter_events=False),
                                     [plant], realtime=False)
        for node in (plant, recorder):
            executor.add_node(node)
        threading.Thread(target=executor.spin, daemon=True).start()
        recorder.begin()
        deadline = time.monotonic() + 20.0
        while topic not in recorder.tapped:
            assert time.monotonic() < deadline, "the topic never tapped"
            time.sleep(0.01)
        k, k1 = (serialize_message(joint_state(Time(sec=1, nanosec=ns), ("output",), position=(0.0,)))
                 for ns in (0, 1_000_000))
        taps = TAPS.taps.get(topic)          # what the publisher's thread read before the move ...
        TAPS.deliver_to(taps or (), k)       # ... and handed to the tap
        other = rclpy.create_node("another_process")
        other.create_publisher(JointState, topic, 10)
        while topic in recorder.tapped or out.pub.get_subscription_count() < 1:
            assert time.monotonic() < deadline, "the topic never moved to DDS"
            time.sleep(0.01)
        out.pub.publish(k)                   # its DDS write, once the recorder's new reader has matched
        out.pub.publish(k1)
        while recorder.counts[topic] < 2:
            assert time.monotonic() < deadline, f"{recorder.counts[topic]} messages recorded"
            time.sleep(0.01)
        time.sleep(0.2)                      # (a doubled one would have come by now)
        recorder.finish()
    finally:
        executor.shutdown()
        rclpy.shutdown()
    messages, _ = _bag(tmp_path / "bag")
    assert _stamps_ns(messages[topic]) == [1_000_000_000, 1_001_000_000]
