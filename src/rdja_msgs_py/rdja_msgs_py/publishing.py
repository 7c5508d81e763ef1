"""Publishing helpers of the 1 kHz path: stamps, reused JointState / WrenchStamped messages, /diagnostics
and the per-sample step-time summary."""

from __future__ import annotations

from array import array
from collections.abc import Sequence
from typing import Any

import numpy as np
import numpy.typing as npt
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import WrenchStamped
from rclpy.node import Node
from sensor_msgs.msg import JointState

from rdja_msgs_py import qos
from rdja_msgs_py.conversions import diagnostic_array
from rdja_msgs_py.names import DIAGNOSTICS

__all__ = ["DiagnosticsPublisher", "JointStateOut", "StepTimes", "TorqueOut", "format_vector", "set_stamp"]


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


class JointStateOut:
    """A JointState publisher on the CONTROL QoS that reuses one message (the 1 kHz path allocates little)."""

    def __init__(self, node: Node, topic: str, names: Sequence[str]) -> None:
        self.pub = node.create_publisher(JointState, topic, qos.CONTROL)
        self.msg = JointState()
        self.msg.name = list(names)
        self.n = len(names)

    def publish(self, stamp: Time | int, position: Sequence[float] | None = None,
                velocity: Sequence[float] | None = None, effort: Sequence[float] | None = None) -> None:
        """Publish the fields given (each as long as the names; floats), stamped ``stamp`` (a Time, or ns)."""
        m = self.msg
        set_stamp(m.header, stamp)
        for name, values in (("position", position), ("velocity", velocity), ("effort", effort)):
            if values is not None:
                if len(values) != self.n:
                    raise ValueError(f"{name} has {len(values)} values for {self.n} names")
                setattr(m, name, array("d", values))
        self.pub.publish(m)


class TorqueOut:
    """A WrenchStamped publisher (CONTROL QoS) of a torque about z, reusing one message."""

    def __init__(self, node: Node, topic: str, frame_id: str) -> None:
        self.pub = node.create_publisher(WrenchStamped, topic, qos.CONTROL)
        self.msg = WrenchStamped()
        self.msg.header.frame_id = frame_id

    def publish(self, stamp: Time | int, torque_z: float) -> None:
        """Publish torque z, N m, stamped ``stamp`` (a Time, or ns)."""
        set_stamp(self.msg.header, stamp)
        self.msg.wrench.torque.z = float(torque_z)
        self.pub.publish(self.msg)


class DiagnosticsPublisher:
    """Publishes the statuses of one node on /diagnostics."""

    def __init__(self, node: Node) -> None:
        self.node = node
        self.pub = node.create_publisher(DiagnosticArray, DIAGNOSTICS, qos.DIAGNOSTICS)

    def publish(self, statuses: Sequence[DiagnosticStatus]) -> None:
        self.pub.publish(diagnostic_array(self.node.get_clock().now().to_msg(), statuses))
