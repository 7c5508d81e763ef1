"""The nodes' hot path (rdja_msgs_py.hotpath): a lean wait loop over the 1 kHz subscriptions.

Real rclpy nodes on a domain of their own: names, namespaces and remapping apply to hot-path
subscriptions as to any other; their callbacks run on the hot path's thread only, never at the same
time as the node's other (locked) callbacks; a callback that raises shuts the node down, not silently.
"""

from __future__ import annotations

import contextlib
import threading
import time
from typing import Any

import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState

from rdja_msgs_py.conversions import read_joint_state_cdr, seconds_to_stamp
from rdja_msgs_py.hotpath import HotPath

# Deep enough that a burst loses nothing (the nodes' CONTROL profile keeps the newest 5 only).
DEEP = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)


def _wait(pred: Any, timeout: float, what: str) -> None:
    end = time.monotonic() + timeout
    while not pred():
        assert time.monotonic() < end, f"timed out waiting for {what}"
        time.sleep(0.01)


class _Node:
    """A node with a hot path, spun by a single-threaded executor in a thread, in a context of its own."""

    def __init__(self, domain: int, callback: Any, *, raw: bool = False, timer: Any = None) -> None:
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain)
        self.node = rclpy.create_node("hot_node", namespace="/ns", context=self.context,
                                      cli_args=["--ros-args", "-r", "samples:=renamed"])
        self.hot = HotPath(self.node, "hot-test")
        self.hot.subscribe(JointState, "samples", callback, DEEP, raw=raw)
        if timer is not None:
            self.node.create_timer(0.001, self.hot.locked(timer))
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.thread = threading.Thread(target=self._spin, daemon=True)
        self.hot.start()
        self.thread.start()

    def _spin(self) -> None:
        with contextlib.suppress(Exception):   # the context shut down under the executor
            self.executor.spin()

    def close(self) -> None:
        self.hot.stop()
        self.context.try_shutdown()
        self.thread.join(5.0)
        self.executor.shutdown()
        self.node.destroy_node()


def _publish(probe: Any, n: int, period: float = 0.0005) -> None:
    pub = probe.publisher(JointState, "/ns/renamed", DEEP)
    _wait(lambda: pub.get_subscription_count() > 0, 10.0, "the hot-path subscription to match")
    msg = JointState()
    msg.name = ["a"]
    for i in range(n):
        msg.header.stamp = seconds_to_stamp(1.0 + i * 1e-3)
        msg.position = [float(i)]
        pub.publish(msg)
        time.sleep(period)


def test_remapped_namespaced_samples_arrive_in_order_on_the_hot_thread(ros_domain: int, probe: Any) -> None:
    got: list[tuple[float, str]] = []

    def on_sample(data: bytes) -> None:
        position = read_joint_state_cdr(data, ["a"]).position
        assert position is not None                      # position is required: read_joint_state_cdr checks it
        got.append((float(position[0]), threading.current_thread().name))

    node = _Node(ros_domain, on_sample, raw=True)
    try:
        _publish(probe, 300)
        _wait(lambda: len(got) >= 300 or node.hot.error is not None, 10.0, f"300 samples (got {len(got)})")
        assert node.hot.error is None
        assert [v for v, _ in got] == [float(i) for i in range(300)]       # none lost, none reordered
        assert {name for _, name in got} == {"hot-test"}
        assert node.hot.taken == 300
    finally:
        node.close()


def test_locked_callbacks_never_overlap_the_hot_path(ros_domain: int, probe: Any) -> None:
    inside = threading.Event()
    overlaps = [0]
    counts = {"hot": 0, "timer": 0}

    def work(kind: str) -> None:
        if inside.is_set():
            overlaps[0] += 1
        inside.set()
        time.sleep(0.0002)          # long enough to be caught by the other thread if unlocked
        counts[kind] += 1
        inside.clear()

    node = _Node(ros_domain, lambda msg: work("hot"), timer=lambda: work("timer"))
    try:
        _publish(probe, 400, period=0.0003)
        _wait(lambda: counts["hot"] >= 400, 10.0, "400 samples")
        assert counts["timer"] > 20
        assert overlaps[0] == 0
    finally:
        node.close()


def test_a_raising_callback_stops_the_node_and_is_kept(ros_domain: int, probe: Any) -> None:
    def fail(data: bytes) -> None:
        if deserialize_message(data, JointState).position[0] >= 5.0:
            raise ValueError("sample 5 is bad")

    node = _Node(ros_domain, fail, raw=True)
    try:
        _publish(probe, 10)
        _wait(lambda: not node.context.ok(), 10.0, "the context to shut down")
        assert isinstance(node.hot.error, ValueError) and "sample 5" in str(node.hot.error)
        assert not node.hot.running
    finally:
        node.close()
