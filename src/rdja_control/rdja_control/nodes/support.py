"""What the rdja_control nodes share: parameter descriptors, value checks, diagnostics and ``main()``.

A node that cannot start (a parameter out of range, a parameter set that does not load, ``alpha`` that
does not match the hardware) raises :class:`StartupError`; :func:`run_node` prints its message on stderr
and exits with status 2, so ``ros2 run`` and ``rdja-stack`` show why.
"""

from __future__ import annotations

import math
import sys
from array import array
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import numpy.typing as npt
import rclpy
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import WrenchStamped
from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor, SetParametersResult
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState

from rdja_control.nodes.hotpath import HotPath
from rdja_description.params import ParameterError
from rdja_msgs_py import qos
from rdja_msgs_py.conversions import diagnostic_array
from rdja_msgs_py.names import DIAGNOSTICS

__all__ = [
    "DiagnosticsPublisher",
    "JointStateOut",
    "StartupError",
    "StepTimes",
    "TorqueOut",
    "descriptor",
    "float_reason",
    "format_vector",
    "raise_hot_path_error",
    "refuse",
    "run_node",
    "set_stamp",
]


class StartupError(RuntimeError):
    """A node that cannot start with the parameters it was given; the message says why."""


def descriptor(description: str, *, low: float | None = None, high: float | None = None,
               read_only: bool = False, constraints: str = "") -> ParameterDescriptor:
    """A ParameterDescriptor with an optional floating-point range [low, high] (both or neither)."""
    d = ParameterDescriptor(description=description, read_only=read_only,
                            additional_constraints=constraints)
    if low is not None and high is not None:
        d.floating_point_range = [FloatingPointRange(from_value=float(low), to_value=float(high), step=0.0)]
    return d


def float_reason(name: str, value: Any, *, low: float | None = None, high: float | None = None,
                 low_open: bool = False, unit: str = "") -> str | None:
    """Why ``value`` is not an acceptable float for ``name`` (None when it is)."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        return f"{name} must be a number, got {value!r}"
    x = float(value)
    u = f" {unit}" if unit else ""
    if not math.isfinite(x):
        return f"{name} must be finite, got {x}"
    if low is not None and (x <= low if low_open else x < low):
        return f"{name} = {x:g}{u} must be {'>' if low_open else '>='} {low:g}{u}"
    if high is not None and x > high:
        return f"{name} = {x:g}{u} must be <= {high:g}{u}"
    return None


def format_vector(values: npt.ArrayLike) -> str:
    """Numbers as "[a, b, ...]" with six significant digits, for diagnostic values."""
    return "[" + ", ".join(f"{x:.6g}" for x in np.ravel(values)) + "]"


def refuse(reason: str) -> SetParametersResult:
    """An unsuccessful SetParametersResult that says why."""
    return SetParametersResult(successful=False, reason=reason)


def values_of(params: Sequence[Parameter]) -> dict[str, Any]:
    """{name: python value} of a list of parameters."""
    return {p.name: p.value for p in params}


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


def run_node(factory: Callable[[], Node], name: str, args: Sequence[str] | None = None) -> int:
    """``main()`` of a node: init, build, spin until SIGINT or shutdown, clean up; the exit status."""
    rclpy.init(args=list(args) if args is not None else None)
    try:
        node = factory()
    except InvalidParameterTypeException as exc:
        print(f"[{name}] cannot start: {exc} (write floating-point values with a decimal point, "
              "e.g. Kd:=200.0)", file=sys.stderr, flush=True)
        rclpy.try_shutdown()
        return 2
    except (StartupError, ParameterError, InvalidParameterValueException, ValueError) as exc:
        print(f"[{name}] cannot start: {exc}", file=sys.stderr, flush=True)
        rclpy.try_shutdown()
        return 2
    except KeyboardInterrupt:
        rclpy.try_shutdown()
        return 0
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except RuntimeError:
        if rclpy.ok():            # not a wait or take that raced the shutdown of the context (SIGINT)
            raise
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    raise_hot_path_error(node)
    return 0


def raise_hot_path_error(node: Node) -> None:
    """Re-raise what stopped a node's hot path (:mod:`rdja_control.nodes.hotpath`), if anything did."""
    hot = getattr(node, "hot_path", None)
    if isinstance(hot, HotPath) and hot.error is not None:
        raise hot.error
