"""What every rdja node shares: parameter descriptors, value checks and ``main()``.

A node that cannot start (a parameter out of range, a parameter set that does not load, ``alpha`` that
does not match the hardware) raises :class:`StartupError` (or a ``ValueError``); :func:`run_node` prints
its message on stderr and exits with status 2, so ``ros2 run`` and ``rdja-stack`` show why.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Callable, Sequence
from typing import Any

import rclpy
from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor, SetParametersResult
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.executors import Executor, ExternalShutdownException
from rclpy.node import Node
from rclpy.parameter import Parameter

from rdja_msgs_py.hotpath import HotPath

__all__ = ["StartupError", "descriptor", "float_reason", "raise_hot_path_error", "refuse", "run_node", "spin",
           "values_of"]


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


def refuse(reason: str) -> SetParametersResult:
    """An unsuccessful SetParametersResult that says why."""
    return SetParametersResult(successful=False, reason=reason)


def values_of(params: Sequence[Parameter]) -> dict[str, Any]:
    """{name: python value} of a list of parameters."""
    return {p.name: p.value for p in params}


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
    except (StartupError, InvalidParameterValueException, ValueError) as exc:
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


def spin(executor: Executor) -> None:
    """Spin ``executor`` until SIGINT or the context's shutdown (a take that raced the shutdown is not an error)."""
    try:
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except RuntimeError:
        if rclpy.ok():
            raise


def raise_hot_path_error(node: Node) -> None:
    """Re-raise what stopped a node's hot path (:mod:`rdja_msgs_py.hotpath`), if anything did."""
    hot = getattr(node, "hot_path", None)
    if isinstance(hot, HotPath) and hot.error is not None:
        raise hot.error
