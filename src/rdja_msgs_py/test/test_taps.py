"""In-process recording's parts: the registry's taps on the publishing helpers, and the queued bag writer."""

from __future__ import annotations

import threading
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
import rclpy
from rclpy.node import Node
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState

from rdja_msgs_py.bags.reading import open_bag, raw_messages
from rdja_msgs_py.bags.writing import BagWriter, QueuedWriter
from rdja_msgs_py.publishing import JointStateOut, TorqueOut
from rdja_msgs_py.taps import TAPS, TapRegistry


class _Owner:
    """A tap's owner as a hot path is one: a lock, and what a failing callback does."""

    def __init__(self) -> None:
        self.lock = threading.RLock()
        self.failed: list[BaseException] = []

    def fail(self, exc: BaseException) -> None:
        self.failed.append(exc)


class _Source:
    def __init__(self, topic: str, node_key: tuple[str, str]) -> None:
        self.topic = topic
        self.node_key = node_key


@pytest.fixture
def node() -> Iterator[Node]:
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    n = Node("tapped", namespace="/t", context=ctx)
    yield n
    TAPS.untap(_OWNER)
    n.destroy_node()
    rclpy.try_shutdown(context=ctx)


_OWNER = _Owner()


def test_a_topic_is_local_only_while_every_publisher_the_graph_shows_is_a_source_of_this_process() -> None:
    registry = TapRegistry()
    a = _Source("/rdja/actuator_states", ("/", "can_motor_driver"))
    registry.add_source(a)
    assert registry.local_only("/rdja/actuator_states", [("/", "can_motor_driver")])
    # a publisher of another process (or one this process does not know) on the topic: not local
    assert not registry.local_only("/rdja/actuator_states", [("/", "can_motor_driver"), ("/", "user")])
    assert not registry.local_only("/rdja/actuator_states", [("/", "can_motor_driver")] * 2)
    assert not registry.local_only("/rdja/joint_states", [("/", "can_motor_driver")])   # no source on it
    assert not registry.local_only("/rdja/actuator_states", [])                          # no publisher yet
    # the foreign publishers by name: another node, and a second publisher of a node name this process has once
    assert registry.foreign("/rdja/actuator_states", [("/", "can_motor_driver"), ("/", "user")]) == [("/", "user")]
    assert registry.foreign("/rdja/actuator_states", [("/", "can_motor_driver")] * 2) == [("/", "can_motor_driver")]
    assert registry.foreign("/rdja/actuator_states", [("/", "can_motor_driver")]) == []
    assert registry.has_source("/rdja/actuator_states") and not registry.has_source("/rdja/joint_states")
    del a                                                           # a source that is gone counts no more
    assert not registry.local_only("/rdja/actuator_states", [("/", "can_motor_driver")])


def test_taps_get_each_message_and_a_failing_one_fails_its_owner_only() -> None:
    registry = TapRegistry()
    good, bad = _Owner(), _Owner()
    got: list[bytes] = []

    def boom(data: bytes) -> None:
        raise RuntimeError("disk on fire")

    registry.tap("/x", bad, boom)
    registry.tap("/x", good, got.append)
    registry.deliver_to(registry.taps["/x"], b"\x00\x01")
    assert got == [b"\x00\x01"] and len(bad.failed) == 1 and not good.failed
    registry.untap(bad)
    assert [o for o, _ in registry.taps["/x"]] == [good]
    registry.tap("/y", good, got.append)
    registry.untap(good, "/x")
    assert "/x" not in registry.taps and "/y" in registry.taps
    registry.clear()
    assert registry.taps == {}


def test_a_tapped_publisher_hands_over_the_cdr_rclpy_reads_and_writes_nothing_without_a_tap(node: Node) -> None:
    out = JointStateOut(node, "joints", ["a", "b"])
    wrench = TorqueOut(node, "wrench", "output")
    assert TAPS.local_only("/t/joints", [("/t", "tapped")])      # a source of this process
    got: list[bytes] = []
    out.publish(5_000_000_001, position=[0.1, 0.2])                  # no tap, no reader: nothing made
    TAPS.tap("/t/joints", _OWNER, got.append)
    TAPS.tap("/t/wrench", _OWNER, got.append)
    out.publish(1_500_000_000, position=[1.0, -2.0], velocity=[3.0, 4.0], effort=[0.5, 0.25])
    wrench.publish(7, 2.5)
    assert len(got) == 2 and not _OWNER.failed
    msg = deserialize_message(got[0], JointState)
    assert list(msg.name) == ["a", "b"] and (msg.header.stamp.sec, msg.header.stamp.nanosec) == (1, 500_000_000)
    assert list(msg.position) == [1.0, -2.0] and list(msg.velocity) == [3.0, 4.0] and list(msg.effort) == [0.5, 0.25]
    from geometry_msgs.msg import WrenchStamped

    w = deserialize_message(got[1], WrenchStamped)
    assert w.header.frame_id == "output" and w.header.stamp.nanosec == 7 and w.wrench.torque.z == 2.5
    TAPS.untap(_OWNER)
    out.publish(2_000_000_000, position=[0.0, 0.0])
    assert len(got) == 2


def _read(bag: Path) -> list[tuple[int, bytes]]:
    with open_bag(bag) as reader:
        return [(t, data) for _, t, data in raw_messages(reader, list(reader.connections), str(bag))]


def test_the_queued_writer_writes_every_message_in_order_and_closes_a_readable_bag(tmp_path: Path) -> None:
    bag = BagWriter(tmp_path / "bag")
    bag.open()
    queued = QueuedWriter(bag, period=0.005)
    conn = queued.add_topic("/rdja/actuator_states", "sensor_msgs/msg/JointState")
    from rclpy.serialization import serialize_message

    payloads = []
    for k in range(3000):
        m = JointState()
        m.header.stamp.nanosec = k
        m.position = [float(k)]
        payloads.append(serialize_message(m))
        queued.write(conn, 1_000_000 + k, payloads[-1])
    queued.close()
    queued.close()                                     # idempotent
    assert queued.count == 3000 and queued.dropped == 0 and queued.error is None
    assert _read(tmp_path / "bag") == [(1_000_000 + k, p) for k, p in enumerate(payloads)]


def test_a_queue_at_its_limit_drops_and_counts_and_a_writer_error_stops_the_writing(tmp_path: Path) -> None:
    bag = BagWriter(tmp_path / "bag")
    bag.open()
    queued = QueuedWriter(bag, period=60.0, limit=10)     # the thread does not wake during the test
    conn = queued.add_topic("/x", "std_msgs/msg/Empty")
    for k in range(15):
        queued.write(conn, k + 1, b"\x00\x01\x00\x00\x00")
    assert queued.queued == 10 and queued.dropped == 5
    queued.close()                                      # close writes what was queued
    assert queued.count == 10 and len(_read(tmp_path / "bag")) == 10

    bag2 = BagWriter(tmp_path / "bag2")
    bag2.open()
    failing = QueuedWriter(bag2, period=60.0)
    conn2 = failing.add_topic("/x", "std_msgs/msg/Empty")

    def full(*args: Any) -> None:
        raise OSError(28, "No space left on device")

    bag2.write = full  # type: ignore[method-assign,assignment]   # (a full disk: what the writer meets)
    failing.write(conn2, 1, b"\x00\x01\x00\x00\x00")
    failing.write(conn2, 2, b"\x00\x01\x00\x00\x00")
    failing.close()
    assert isinstance(failing.error, OSError) and failing.count == 0 and failing.dropped == 1
    failing.write(conn2, 3, b"\x00\x01\x00\x00\x00")    # nothing is queued after an error
    assert failing.queued == 0 and failing.dropped == 2
