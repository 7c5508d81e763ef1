"""What every rdja node shares: parameter descriptors, value checks and ``main()``.

A node that cannot start (a parameter out of range, a parameter set that does not load, ``alpha`` that
does not match the hardware) raises :class:`StartupError` (or a ``ValueError``); :func:`run_node` prints
its message on stderr and exits with status 2, so ``ros2 run`` and ``rdja-stack`` show why. So does a
parameter name the node does not have (``Kdd: 100``) and a ``--params-file`` that is not valid YAML
(:mod:`rdja_msgs_py.parameter_names`): one line, no traceback.

:func:`accept_whole_numbers` (one call right after ``Node.__init__``) lets every floating-point parameter
of a node take a whole number too (``ros2 param set /impedance_controller Kd 200``, ``-p Kd:=200``,
``Kd: 200`` in a params file): stored as a float, the declared range and the node's checks still applied.
"""

from __future__ import annotations

import contextlib
import faulthandler
import gc
import math
import sys
import time
from collections.abc import Callable, Iterator, Sequence
from typing import Any

import rclpy
from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor, ParameterType, SetParametersResult
from rclpy.clock import ROSClock
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.executors import Executor, ExternalShutdownException
from rclpy.node import Node
from rclpy.parameter import Parameter

from rdja_msgs_py.hotpath import HotPath
from rdja_msgs_py.parameter_names import check_parameter_names, params_file_error, params_files

__all__ = ["DISCOVERY_WAIT", "STAMP_MAX_NS", "NodeClock", "StartupError", "accept_whole_numbers",
           "check_node_parameters", "descriptor", "float_reason", "freeze_heap", "init_or_reason",
           "raise_hot_path_error", "refuse", "refuse_duplicate", "run_node", "shutdown_watch", "spin", "stamp_reason",
           "values_of"]

#: First stamp that is absurd, ns: 2^31 - 1 s (2038-01-19), where a 32-bit seconds counter saturates or wraps.
STAMP_MAX_NS = (2**31 - 1) * 1_000_000_000


class NodeClock:
    """A node's ROS time in ns, cheaply: the system clock, read directly, unless ``/clock`` drives the node
    (use_sim_time). rclpy's ``Clock.now()`` costs 10 µs here and ``ros_time_is_active`` 3 µs: the latter is
    looked up every ``RECHECK`` calls, so a use_sim_time change takes effect within 0.1 s at 1 kHz."""

    RECHECK = 100

    def __init__(self, node: Node) -> None:
        self._clock = node.get_clock()
        self._sim = False
        self._left = 0

    def now_ns(self) -> int:
        self._left -= 1
        if self._left <= 0:
            clock = self._clock
            self._sim = isinstance(clock, ROSClock) and clock.ros_time_is_active
            self._left = self.RECHECK
        return self._clock.now().nanoseconds if self._sim else time.time_ns()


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


def stamp_reason(stamp_ns: int) -> str | None:
    """Why a command's or set-point's stamp (ns) is absurd (None when it is not).

    Zero is an unset header (1970-01-01); 2^31 - 1 s and beyond is a saturated or wrapped 32-bit clock.
    Simulated time starts near zero, so any other stamp may be right; staleness against the stream is the
    reader's check (later than the last one accepted).
    """
    if stamp_ns == 0:
        return "stamp 0 s (an unset header, 1970-01-01)"
    if stamp_ns < 0 or stamp_ns >= STAMP_MAX_NS:
        return f"stamp {stamp_ns * 1e-9:.9g} s is outside (0, 2^31 - 1) s (a wrapped or saturated clock)"
    return None


def _as_double(param: Parameter) -> Parameter:
    """An INTEGER parameter as the DOUBLE of the same value (anything else as it is)."""
    if param.type_ == Parameter.Type.INTEGER:
        return Parameter(param.name, Parameter.Type.DOUBLE, float(param.value))
    return param


def _declares_double(entry: tuple[Any, ...]) -> bool:
    """Whether a ``declare_parameters`` entry (name, default, descriptor) declares a DOUBLE parameter."""
    if len(entry) < 2:
        return False
    default = entry[1]
    if isinstance(default, Parameter.Type):
        return default == Parameter.Type.DOUBLE
    return isinstance(default, float) and not (len(entry) > 2 and entry[2].dynamic_typing)


def accept_whole_numbers(node: Node) -> None:
    """Let every DOUBLE parameter of ``node`` also take an integer value, stored as a float.

    Values set at run time are rewritten by a pre-set callback (rclpy runs it before the type and range
    checks); start-up overrides (``-p``, params files) are rewritten as each parameter is declared."""
    declare = node.declare_parameters

    def declare_parameters(namespace: str, parameters: Any, ignore_override: bool = False) -> Any:
        overrides = node._parameter_overrides
        for entry in parameters:
            name = f"{namespace}.{entry[0]}" if namespace else entry[0]
            if name in overrides and _declares_double(entry):
                overrides[name] = _as_double(overrides[name])
        return declare(namespace, parameters, ignore_override)

    def whole_to_float(params: list[Parameter]) -> list[Parameter]:
        out = []
        for p in params:
            if (p.type_ == Parameter.Type.INTEGER and node.has_parameter(p.name)
                    and node.describe_parameter(p.name).type == ParameterType.PARAMETER_DOUBLE):
                p = _as_double(p)
            out.append(p)
        return out

    node.declare_parameters = declare_parameters  # type: ignore[method-assign]
    node.add_pre_set_parameters_callback(whole_to_float)


#: Seconds from rclpy's init in which a node looks for another node of its name in the graph. A new process
#: saw a running composed stack's nodes 0.7-3.1 s after its init on a two-core host with a load average of
#: 7-10, both sides at once: Fast DDS announces a participant every 3 s, and the two may find each other
#: only at the next announcement. Four seconds cover one announcement period and the host's delays.
DISCOVERY_WAIT = 4.0


def refuse_duplicate(node: Node, since: float, wait: float = DISCOVERY_WAIT) -> None:
    """StartupError when the graph shows another node of ``node``'s name and namespace before ``since +
    wait`` (time.monotonic() s; ``since``: before rclpy's init, when discovery began): a second one of it on
    this domain."""
    key = (node.get_name(), node.get_namespace())
    deadline = since + wait
    while True:
        if node.get_node_names_and_namespaces().count(key) > 1:
            raise StartupError(
                f"another node named {node.get_fully_qualified_name()} is in the graph (ROS_DOMAIN_ID "
                f"{node.context.get_domain_id()}): a second stack on this domain; stop the other, or start this one "
                "in a namespace of its own (--ros-args -r __ns:=/name) or on another ROS_DOMAIN_ID")
        if time.monotonic() >= deadline:
            return
        time.sleep(0.02)


def refuse(reason: str) -> SetParametersResult:
    """An unsuccessful SetParametersResult that says why."""
    return SetParametersResult(successful=False, reason=reason)


def values_of(params: Sequence[Parameter]) -> dict[str, Any]:
    """{name: python value} of a list of parameters."""
    return {p.name: p.value for p in params}


def init_or_reason(args: Sequence[str] | None) -> str | None:
    """``rclpy.init(args)``, or why it cannot start (a parameter file that does not read as YAML, an rcl error)."""
    argv = list(args) if args is not None else sys.argv
    for path in params_files(argv):
        why = params_file_error(path)
        if why:
            return why
    try:
        rclpy.init(args=list(args) if args is not None else None)
    except RuntimeError as exc:   # rclpy's RCLError
        return str(exc).splitlines()[0] if str(exc) else type(exc).__name__
    return None


def check_node_parameters(node: Node, args: Sequence[str] | None) -> None:
    """Raise :class:`StartupError` if ``node`` was given a parameter it does not declare."""
    check_parameter_names(node, list(args) if args is not None else sys.argv, StartupError)


def freeze_heap(collect: bool = True) -> None:
    """Move every object that exists now (modules, nodes, models: they live as long as the process) out of
    the garbage collector's generations (``gc.freeze``), after one collection of the start-up garbage
    (``collect``: 40 ms; skip it once a 1 kHz thread runs, and freeze its garbage with the rest).

    A full collection walks every tracked object: in a node process (rclpy, numpy, Pinocchio, a node) about
    55,000 of them, 40 ms, 40 SYNCs of a 1 kHz loop, whenever enough survivors pile up to trigger one.
    Frozen, it walks only what came since (0.01 ms)."""
    if collect:
        gc.collect()
    gc.freeze()


def run_node(factory: Callable[[], Node], name: str, args: Sequence[str] | None = None) -> int:
    """``main()`` of a node: init, build, spin until SIGINT or shutdown, clean up; the exit status."""
    why = init_or_reason(args)
    if why:
        print(f"[{name}] cannot start: {why}", file=sys.stderr, flush=True)
        return 2
    try:
        node = factory()
        try:
            check_node_parameters(node, args)
        except StartupError:
            node.destroy_node()
            raise
    except InvalidParameterTypeException as exc:
        print(f"[{name}] cannot start: {exc}", file=sys.stderr, flush=True)
        rclpy.try_shutdown()
        return 2
    except (StartupError, InvalidParameterValueException, ValueError) as exc:
        print(f"[{name}] cannot start: {exc}", file=sys.stderr, flush=True)
        rclpy.try_shutdown()
        return 2
    except KeyboardInterrupt:
        rclpy.try_shutdown()
        return 0
    freeze_heap()
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except RuntimeError:
        if rclpy.ok():            # not a wait or take that raced the shutdown of the context (SIGINT)
            raise
    finally:
        with shutdown_watch():
            node.destroy_node()
            rclpy.try_shutdown()
    raise_hot_path_error(node)
    return 0


#: Seconds a node's clean-up may take before :func:`shutdown_watch` prints its threads' stacks.
SHUTDOWN_WATCH = 5.0


@contextlib.contextmanager
def shutdown_watch() -> Iterator[None]:
    """Around a node's clean-up after SIGINT: should it take longer than ``SHUTDOWN_WATCH`` s, every thread's
    Python stack goes to stderr (the node's log), once, from faulthandler's own thread (it needs no GIL),
    so that a node that does not exit shows where it waits. (No watch where stderr is no file.)"""
    with contextlib.suppress(ValueError, OSError, AttributeError):
        faulthandler.dump_traceback_later(SHUTDOWN_WATCH, repeat=False, file=sys.stderr, exit=False)
    try:
        yield
    finally:
        faulthandler.cancel_dump_traceback_later()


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
