"""Publishing helpers of the 1 kHz path: stamps, JointState / WrenchStamped / Clock publishers that write
their CDR themselves, /diagnostics and the per-sample step-time summary.

rclpy turns a message object into CDR through its C conversion of every field (about 0.13 ms for a
JointState with four names here, more than the whole estimator step). The messages of one 1 kHz topic
share their structure (frame id, names, which fields are set and how long), so :class:`CdrTemplate` has
rclpy serialize one message of that structure once and then writes only the stamp and the float64 values
of each message into a copy of those bytes, at the places :mod:`rdja_msgs_py.cdr` finds for them, and
publishes the bytes (rclpy's serialized publish). The bytes are rclpy's own but for padding. They are
written only while a DDS reader matches or an in-process recorder taps the topic
(:meth:`~rdja_msgs_py.taps.TapRegistry.tap`; writing and parsing them cost 40 µs a message here); each
publisher registers with :data:`~rdja_msgs_py.taps.TAPS` as a source of this process. Publishing delivers
to nobody else in the process: in a composed process the loop hands the values over
(``rdja_control.composed.loop``) and the publishers are its observers."""

from __future__ import annotations

import struct
from collections.abc import Sequence
from typing import Any

import numpy as np
import numpy.typing as npt
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import WrenchStamped
from rclpy.node import Node
from rclpy.publisher import Publisher
from rclpy.serialization import serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from rdja_msgs_py import qos
from rdja_msgs_py.cdr import JOINT_FIELDS, joint_state_layout, wrench_layout
from rdja_msgs_py.conversions import diagnostic_array
from rdja_msgs_py.hotpath import HotPathGroup
from rdja_msgs_py.names import DIAGNOSTICS
from rdja_msgs_py.taps import TAPS

__all__ = ["ClockOut", "DiagnosticsPublisher", "JointStateOut", "RawOut", "StepTimes", "TorqueOut",
           "format_vector", "set_stamp"]

_STAMP = struct.Struct("<iI")


def format_vector(values: npt.ArrayLike) -> str:
    """Numbers as "[a, b, ...]" with six significant digits, for diagnostic values."""
    return "[" + ", ".join(f"{x:.6g}" for x in np.ravel(values)) + "]"


class StepTimes:
    """Durations of the per-sample work (s), summarised per diagnostics period (p50, p99, max in µs)."""

    def __init__(self) -> None:
        self.samples: list[float] = []

    def add(self, seconds: float) -> None:
        if len(self.samples) < 100_000:
            self.samples.append(seconds)

    def summary(self) -> dict[str, object]:
        """{step_p50_us, step_p99_us, step_max_us} since the last call (empty if no step ran)."""
        if not self.samples:
            return {}
        x = np.sort(np.array(self.samples)) * 1e6
        self.samples.clear()
        return {"step_p50_us": float(x[len(x) // 2]), "step_p99_us": float(x[min(len(x) - 1, int(0.99 * len(x)))]),
                "step_max_us": float(x[-1])}


def set_stamp(header: Any, stamp: Time | int) -> None:
    """Set a message header's stamp to a Time, or to ``stamp`` ns (without building a Time)."""
    if isinstance(stamp, int):
        sec, nanosec = divmod(stamp, 1_000_000_000)
        header.stamp.sec = sec
        header.stamp.nanosec = nanosec
    else:
        header.stamp = stamp


class RawOut:
    """A publisher of serialized messages: to its topic's taps (an in-process recorder), then to DDS when a
    DDS subscription matches it (a publish no reader
    takes costs 25-100 µs of the 1 kHz cycle for nothing). The match count is looked up every ``RECOUNT``
    messages, so a subscriber that appears gets the messages from at most that many after its match on."""

    RECOUNT = 50

    def __init__(self, node: Node, msg_type: Any, topic: str, qos_profile: Any = qos.CONTROL) -> None:
        # In a group the executor never waits on: its QoS event handlers would be rebuilt into the
        # executor's wait set at every wake-up (as a hot path's subscriptions are kept out of it).
        self.pub: Publisher = node.create_publisher(msg_type, topic, qos_profile, callback_group=HotPathGroup())
        self.topic = self.pub.topic_name
        self.node_key = (node.get_namespace(), node.get_name())
        self._matched = 0
        self._until_recount = 0
        TAPS.add_source(self)

    def publish_bytes(self, data: bytes) -> None:
        self._send(data, TAPS.taps.get(self.topic), self.dds_readers())

    def _send(self, data: bytes, taps: Any, readers: int) -> None:
        """The CDR of a message to this topic's taps (``TAPS.taps[topic]``) and, with ``readers``, to DDS."""
        if taps:
            TAPS.deliver_to(taps, data)
        if readers:
            self.pub.publish(data)

    def dds_readers(self) -> int:
        """The DDS subscriptions matched (looked up every ``RECOUNT`` calls: call once per message)."""
        if self._until_recount <= 0:
            self._matched = self.pub.get_subscription_count()
            self._until_recount = self.RECOUNT
        self._until_recount -= 1
        return self._matched


def _sec_nanosec(stamp: Time | int) -> tuple[int, int]:
    if isinstance(stamp, int):
        return divmod(stamp, 1_000_000_000)
    return stamp.sec, stamp.nanosec


class _Template:
    """CDR bytes of one message structure, and where its stamp and float64 arrays go."""

    def __init__(self, data: bytes, arrays: dict[str, tuple[int, int]]) -> None:
        self.data = bytearray(data)
        self.writers = {name: (offset, struct.Struct(f"<{count}d")) for name, (offset, count) in arrays.items()
                        if count}

    def fill(self, sec: int, nanosec: int, values: dict[str, Sequence[float]]) -> bytes:
        buf = self.data
        _STAMP.pack_into(buf, 4, sec, nanosec)
        for name, vals in values.items():
            offset, packer = self.writers[name]
            packer.pack_into(buf, offset, *vals)
        return bytes(buf)


class JointStateOut(RawOut):
    """A JointState publisher on the CONTROL QoS writing its CDR itself (see the module)."""

    def __init__(self, node: Node, topic: str, names: Sequence[str]) -> None:
        super().__init__(node, JointState, topic)
        self.names = list(names)
        self.n = len(names)
        self._templates: dict[tuple[bool, bool, bool], _Template] = {}

    def _template(self, key: tuple[bool, bool, bool]) -> _Template:
        t = self._templates.get(key)
        if t is None:
            msg = JointState()
            msg.name = self.names
            for name, present in zip(JOINT_FIELDS, key, strict=True):
                if present:
                    setattr(msg, name, [0.0] * self.n)
            data = serialize_message(msg)
            t = self._templates[key] = _Template(data, joint_state_layout(data).arrays)
        return t

    def publish(self, stamp: Time | int, position: Sequence[float] | None = None,
                velocity: Sequence[float] | None = None, effort: Sequence[float] | None = None) -> None:
        """Publish the fields given (each as long as the names; floats), stamped ``stamp`` (a Time, or ns)."""
        n = self.n
        if ((position is not None and len(position) != n) or (velocity is not None and len(velocity) != n)
                or (effort is not None and len(effort) != n)):
            name, vals = next((k, v) for k, v in (("position", position), ("velocity", velocity), ("effort", effort))
                              if v is not None and len(v) != n)
            raise ValueError(f"{name} has {len(vals)} values for {n} names")
        taps = TAPS.taps.get(self.topic)
        readers = self.dds_readers()
        if taps or readers:
            sec, nanosec = _sec_nanosec(stamp)
            values = {k: v for k, v in (("position", position), ("velocity", velocity), ("effort", effort))
                      if v is not None}
            key = (position is not None, velocity is not None, effort is not None)
            self._send(self._template(key).fill(sec, nanosec, values), taps, readers)


class TorqueOut(RawOut):
    """A WrenchStamped publisher (CONTROL QoS unless told) of a force and a torque, writing its CDR itself."""

    def __init__(self, node: Node, topic: str, frame_id: str, qos_profile: Any = qos.CONTROL) -> None:
        super().__init__(node, WrenchStamped, topic, qos_profile)
        msg = WrenchStamped()
        msg.header.frame_id = self.frame_id = frame_id
        data = serialize_message(msg)
        self._template = _Template(data, wrench_layout(data).arrays)

    def publish(self, stamp: Time | int, torque_z: float) -> None:
        """Publish torque z, N m, stamped ``stamp`` (a Time, or ns)."""
        self._publish(stamp, (0.0, 0.0, 0.0, 0.0, 0.0, float(torque_z)))

    def publish_force(self, stamp: Time | int, fx: float, fy: float, fz: float = 0.0) -> None:
        """Publish a force, N, and no torque, stamped ``stamp`` (a Time, or ns)."""
        self._publish(stamp, (float(fx), float(fy), float(fz), 0.0, 0.0, 0.0))

    def _publish(self, stamp: Time | int, values: tuple[float, float, float, float, float, float]) -> None:
        taps = TAPS.taps.get(self.topic)
        readers = self.dds_readers()
        if taps or readers:
            sec, nanosec = _sec_nanosec(stamp)
            self._send(self._template.fill(sec, nanosec, {"force": values[:3], "torque": values[3:]}), taps, readers)


class ClockOut(RawOut):
    """``/clock`` (rosgraph_msgs/Clock), its 12 bytes of CDR written directly."""

    def __init__(self, node: Node, topic: str, qos_profile: Any) -> None:
        super().__init__(node, Clock, topic, qos_profile)
        self._buf = bytearray(serialize_message(Clock()))

    def publish(self, stamp_ns: int) -> None:
        _STAMP.pack_into(self._buf, 4, *divmod(stamp_ns, 1_000_000_000))
        self.publish_bytes(bytes(self._buf))


class DiagnosticsPublisher:
    """Publishes the statuses of one node on /diagnostics."""

    def __init__(self, node: Node) -> None:
        self.node = node
        self.pub = node.create_publisher(DiagnosticArray, DIAGNOSTICS, qos.DIAGNOSTICS)

    def publish(self, statuses: Sequence[DiagnosticStatus]) -> None:
        self.pub.publish(diagnostic_array(self.node.get_clock().now().to_msg(), statuses))
