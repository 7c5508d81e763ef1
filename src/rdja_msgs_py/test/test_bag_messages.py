"""Reading the stack's bags with rosbags' own types: rosbags refuses rclpy's bytes of a JointState with
efforts only (``/rdja/actuator_commands``) and of ``/parameter_events``; :mod:`rdja_msgs_py.bags.messages`
reads every message with the values that were sent."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from builtin_interfaces.msg import Time
from geometry_msgs.msg import WrenchStamped
from rcl_interfaces.msg import Parameter, ParameterEvent, ParameterValue
from rclpy.serialization import serialize_message
from rosbags.rosbag2 import Reader
from rosbags.serde import SerdeError
from sensor_msgs.msg import JointState

from rdja_msgs_py.bags.events import PARAMETER_EVENT, PARAMETER_EVENTS, read_parameter_events
from rdja_msgs_py.bags.messages import CdrError, deserialize, read_messages
from rdja_msgs_py.bags.reading import BagError, open_bag
from rdja_msgs_py.bags.writing import BagWriter
from rdja_msgs_py.names import OUTPUT_FRAME, RDJA, RDJA_ACTUATORS, RDJA_JOINTS
from rdja_msgs_py.typestore import MSG_TYPES, jazzy_typestore

T0_NS = 1_700_000_000 * 1_000_000_000
N = 50
COMMANDS, JOINTS, WRENCH = "/" + RDJA.actuator_commands, "/" + RDJA.joint_states, "/" + RDJA.external_wrench


def _stamp(k: int) -> Time:
    sec, nanosec = divmod(T0_NS + k * 1_000_000, 1_000_000_000)
    return Time(sec=sec, nanosec=nanosec)


def _command(k: int) -> JointState:
    """What impedance_controller publishes: the two actuators' efforts, no position or velocity."""
    m = JointState(name=list(RDJA_ACTUATORS), effort=[0.01 * k, -0.3 + 1e-3 * k])
    m.header.stamp = _stamp(k)
    return m


def _joints(k: int) -> JointState:
    m = JointState(name=list(RDJA_JOINTS), position=[0.1 * k, 1.0, 2.0, 3.0], velocity=[k, 0.5, 0.25, 0.125],
                   effort=[0.0, 0.0, 0.0, -44.4 * k])
    m.header.stamp = _stamp(k)
    return m


def _wrench(k: int) -> WrenchStamped:
    m = WrenchStamped()
    m.header.stamp, m.header.frame_id = _stamp(k), OUTPUT_FRAME
    m.wrench.torque.z = 0.5 * k
    return m


def _event(k: int) -> ParameterEvent:
    gains = [Parameter(name="Kd", value=ParameterValue(type=3, double_value=50.0 + k)),
             Parameter(name="zeta", value=ParameterValue(type=3, double_value=0.7))]
    return ParameterEvent(stamp=_stamp(k), node="/impedance_controller",
                          new_parameters=gains if k == 0 else [], changed_parameters=[] if k == 0 else gains[:1])


def demo_like_bag(path: Path) -> Path:
    """A bag as the demo records it: rclpy's CDR of the loop's topics and the controller's gains, written
    by the stack's own writer."""
    with BagWriter(path) as w:
        conns = {t: w.add_topic(t, MSG_TYPES[kind]) for t, kind in
                 ((COMMANDS, "JointState"), (JOINTS, "JointState"), (WRENCH, "WrenchStamped"))}
        events = w.add_topic(PARAMETER_EVENTS, PARAMETER_EVENT)
        for k in range(N):
            t = T0_NS + k * 1_000_000
            w.write(conns[JOINTS], t + 100, serialize_message(_joints(k)))
            w.write(conns[WRENCH], t + 200, serialize_message(_wrench(k)))
            w.write(conns[COMMANDS], t + 300, serialize_message(_command(k)))
            if k % 10 == 0:
                w.write(events, t + 400, serialize_message(_event(k)))
    return path


def test_rosbags_refuses_rclpy_bytes_of_the_commands_and_parameter_events(tmp_path: Path) -> None:
    bag = demo_like_bag(tmp_path / "bag")
    store = jazzy_typestore()
    refused: dict[str, int] = {}
    sizes: set[int] = set()
    with Reader(bag) as reader:
        for conn, _, data in reader.messages():
            try:
                store.deserialize_cdr(data, conn.msgtype)
            except SerdeError as exc:
                assert str(exc) == f"CDR message size mismatch for {conn.msgtype!r}."
                refused[conn.topic] = refused.get(conn.topic, 0) + 1
                if conn.topic == COMMANDS:
                    sizes.add(len(data))
    # every command (92 bytes from rclpy; 84 as rosbags would write it) and every parameter event
    assert refused == {COMMANDS: N, PARAMETER_EVENTS: N // 10}
    assert sizes == {92} and len(store.serialize_cdr(store.deserialize_cdr(
        serialize_message(_joints(0)), MSG_TYPES["JointState"]), MSG_TYPES["JointState"])) == len(
        serialize_message(_joints(0)))   # a JointState with every field set is the same in both


def test_read_messages_gives_every_message_with_the_values_sent(tmp_path: Path) -> None:
    bag = demo_like_bag(tmp_path / "bag")
    got = list(read_messages(bag))
    assert len(got) == 3 * N + N // 10
    assert [m.log_time_ns for m in got] == sorted(m.log_time_ns for m in got)
    by_topic: dict[str, list] = {}
    for m in got:
        by_topic.setdefault(m.topic, []).append(m.message)
        assert m.message.__msgtype__ == m.msgtype          # rosbags' own class of the type
    commands = by_topic[COMMANDS]
    assert len(commands) == N
    for k, c in enumerate(commands):
        assert c.name == list(RDJA_ACTUATORS) and len(c.position) == 0 and len(c.velocity) == 0
        assert c.effort.tolist() == [0.01 * k, -0.3 + 1e-3 * k]
        assert (c.header.stamp.sec, c.header.stamp.nanosec) == (_stamp(k).sec, _stamp(k).nanosec)
    for k, j in enumerate(by_topic[JOINTS]):
        np.testing.assert_array_equal(j.position, _joints(k).position)
        np.testing.assert_array_equal(j.velocity, _joints(k).velocity)
        np.testing.assert_array_equal(j.effort, _joints(k).effort)
    assert [w.wrench.torque.z for w in by_topic[WRENCH]] == [0.5 * k for k in range(N)]
    assert [w.header.frame_id for w in by_topic[WRENCH]] == [OUTPUT_FRAME] * N
    events = by_topic[PARAMETER_EVENTS]
    assert [[(p.name, p.value.double_value) for p in e.new_parameters + e.changed_parameters] for e in events] == \
        [[("Kd", 50.0), ("zeta", 0.7)]] + [[("Kd", 50.0 + k)] for k in range(10, N, 10)]

    only = list(read_messages(bag, topics=[COMMANDS]))
    assert [m.topic for m in only] == [COMMANDS] * N


def test_the_validation_reads_the_controller_gains_from_rclpy_parameter_events(tmp_path: Path) -> None:
    bag = demo_like_bag(tmp_path / "bag")
    with open_bag(bag) as reader:
        changes = read_parameter_events(reader, str(bag))
    assert [(c.node, c.name, c.value) for c in changes] == \
        [("/impedance_controller", "Kd", 50.0), ("/impedance_controller", "zeta", 0.7)] + \
        [("/impedance_controller", "Kd", 50.0 + k) for k in range(10, N, 10)]


def test_bytes_that_do_not_decode_say_which_type_and_where(tmp_path: Path) -> None:
    data = serialize_message(_command(3))
    with pytest.raises(CdrError, match=r"cannot decode a sensor_msgs/msg/JointState: .*sequence length"):
        deserialize(data[:70], MSG_TYPES["JointState"])      # cut inside the efforts
    with pytest.raises(CdrError, match="invalid or unsupported CDR encapsulation"):
        deserialize(b"\x07\x07" + data[2:], MSG_TYPES["JointState"])
    with pytest.raises(CdrError, match="sensor_msgs/msg/Nothing"):
        deserialize(data, "sensor_msgs/msg/Nothing")
    bag = demo_like_bag(tmp_path / "bag")
    with pytest.raises(BagError, match="no topic /rdja/nothing in the bag"):
        list(read_messages(bag, topics=["/rdja/nothing"]))
