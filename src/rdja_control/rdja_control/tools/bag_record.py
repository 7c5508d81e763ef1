"""``rdja-bag record``: topics of a running graph into a rosbag2 bag, with the controller parameters.

The recorder is an rclpy node (``rdja_bag_recorder`` in the joint's namespace, so relative topic names
resolve as the joint's nodes resolve them). It subscribes with raw subscriptions, so the bag holds the
CDR bytes exactly as the publishers' rclpy serialised them, each stamped with its receive time
(the middleware's, or the node clock's with ``--use-sim-time``). The recorded topics are taken by a
:class:`~rdja_msgs_py.hotpath.HotPath` of their own (a wait loop over them alone), not by the executor,
whose spin costs about half a millisecond of Python a message: it could not keep up with six topics at
1 kHz. The executor serves discovery, parameters and diagnostics. Topics are subscribed when they
appear (checked every 0.1 s), with the QoS their publishers offer (reliable unless a publisher is best
effort, transient local if all publishers are), and the offered profiles go into the bag.

Every parameter of the ``--params-from`` nodes is read with rclpy's AsyncParameterClient: before
recording starts for nodes named on the command line (one that does not answer is an error), just
after it started for the default ``impedance_controller`` (skipped with a warning when it does not
run). Their changes on ``/parameter_events`` during the recording are kept too. Both
go into the bag's metadata (see :mod:`rdja_msgs_py.bags.parameters`). ``/parameter_events`` itself
(rcl_interfaces/msg/ParameterEvent, ROS's own record of live parameter changes, which ``ros2 bag`` and
other tools read) is recorded as a topic too unless ``parameter_events`` is off. Recording stops on SIGINT or
SIGTERM or after ``--duration`` seconds; the messages already received are written and the bag is
always closed, so it stays readable.

Crash safety and errors: the messages go to the file in chunks at least every
:data:`~rdja_msgs_py.bags.writing.CHUNK_PERIOD` s (a timer flushes the open chunk while no message comes),
and the parameters read at the start are written to the file as soon as they are read
(:meth:`~rdja_msgs_py.bags.writing.BagWriter.keep_custom_data`), so ``rdja-bag reindex`` makes a bag of
what a killed recorder leaves. An error of the bag (a full disk, a file that cannot be written or closed)
never ends the process by itself: it is printed once, the recording stops (later messages are dropped,
counted), /diagnostics shows it as ERROR every second, and ``rdja-bag record`` exits with 1 at the end.
Every callback of the recorder keeps its errors (:meth:`BagRecorder.guarded`), so none reaches the
executor or the hot path, which would shut the node's context (in a composed process: every node) down.
"""

from __future__ import annotations

import array
import contextlib
import math
import signal
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from datetime import datetime
from functools import partial, wraps
from pathlib import Path
from typing import Any

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.msg import ParameterEvent
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter, parameter_value_to_python
from rclpy.parameter_client import AsyncParameterClient
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy, qos_profile_parameter_events
from rclpy.signals import SignalHandlerOptions

from rdja_msgs_py.bags.events import PARAMETER_EVENTS
from rdja_msgs_py.bags.parameters import ParameterChange, encode_parameters
from rdja_msgs_py.bags.reading import BagError, describe_error
from rdja_msgs_py.bags.writing import CHUNK_PERIOD, BagWriter, QueuedWriter, message_class, new_bag
from rdja_msgs_py.conversions import diagnostic_array, diagnostic_status
from rdja_msgs_py.hotpath import HotPath
from rdja_msgs_py.names import DIAGNOSTICS, all_topics, qualified_node_name
from rdja_msgs_py.qos import DIAGNOSTICS as DIAGNOSTICS_QOS

__all__ = ["DEFAULT_PARAMS_FROM", "DEFAULT_TOPICS", "BagRecorder", "RecordOptions", "parameter_json",
           "qualified_node_name", "record"]

#: Topics recorded when none are named: every topic of the RDJ-DA joint (relative names).
DEFAULT_TOPICS: tuple[str, ...] = all_topics("rdja")
#: The node whose parameters are recorded when none is named (skipped with a warning if not running).
DEFAULT_PARAMS_FROM = "impedance_controller"
_IGNORED = ("/rosout", PARAMETER_EVENTS)
_DEPTH = 1000  # subscription history: a busy recorder catches up instead of dropping


@dataclass(frozen=True)
class RecordOptions:
    """What ``rdja-bag record`` records (see the command's help)."""

    output: Path
    topics: tuple[str, ...] = ()
    all_topics: bool = False
    namespace: str = "/"
    params_from: tuple[str, ...] = ()
    params_explicit: bool = False
    params_timeout: float = 10.0
    duration: float | None = None
    use_sim_time: bool = False
    parameter_events: bool = True     # record /parameter_events as a topic


@dataclass
class _Recorded:
    """Parameters read at the start and their changes."""

    nodes: dict[str, dict[str, Any]] = field(default_factory=dict)
    changes: list[ParameterChange] = field(default_factory=list)


def parameter_json(value: Any) -> Any:
    """A parameter value as JSON takes it (arrays as lists, bytes as lists of ints, non-finite floats as text)."""
    if isinstance(value, array.array | tuple | list):
        return [parameter_json(v) for v in value]
    if isinstance(value, bytes):
        return list(value)
    if isinstance(value, float) and not math.isfinite(value):
        return repr(value)
    return value


def _subscription_qos(offered: Sequence[Any]) -> QoSProfile:
    best_effort = any(p.reliability == ReliabilityPolicy.BEST_EFFORT for p in offered)
    latched = bool(offered) and all(p.durability == DurabilityPolicy.TRANSIENT_LOCAL for p in offered)
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=_DEPTH,
                      reliability=ReliabilityPolicy.BEST_EFFORT if best_effort else ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)


class _StopError(Exception):
    """SIGINT or SIGTERM arrived while waiting for a node."""


class BagRecorder(Node):
    """Subscribes to the wanted topics as they appear and writes their raw messages to a bag."""

    def __init__(self, options: RecordOptions) -> None:
        super().__init__("rdja_bag_recorder", namespace="/" + options.namespace.strip("/"),
                         parameter_overrides=[Parameter("use_sim_time", value=options.use_sim_time)])
        self.options = options
        self.wanted = {self.resolve_topic_name(t) for t in options.topics}
        if options.parameter_events:
            self.wanted.add(PARAMETER_EVENTS)
        self.writer: BagWriter | QueuedWriter | None = None
        self.recorded = _Recorded()
        self._connections: dict[str, Any] = {}
        self._skipped: set[str] = set()
        self._watched: set[str] = set()
        self._events: Any = None
        self.counts: dict[str, int] = {}
        self.dropped = 0       # messages not written because the bag had failed
        self.failure = ""      # the first error of the recording (a writer's own error is also read there)
        self.stopping = False  # set by SIGINT / SIGTERM
        self._diagnostics: Any = None
        self.hot = HotPath(self, "recorder")  # takes the recorded topics (the writer under its lock)

    # ----------------------------------------------------------------------------------- parameters
    def _call(self, executor: SingleThreadedExecutor, request: Any, deadline: float) -> Any:
        """The result of a service call, sent again every 0.5 s until ``deadline`` (a request sent while
        the service's endpoints are still matching can be lost)."""
        while True:
            future = request()
            retry = time.monotonic() + 0.5
            while not future.done() and time.monotonic() < min(retry, deadline) and not self.stopping:
                executor.spin_once(timeout_sec=0.05)
            if future.done():
                return future.result()
            future.cancel()
            if self.stopping:
                raise _StopError
            if time.monotonic() >= deadline:
                raise TimeoutError

    def read_parameters(self, executor: SingleThreadedExecutor, nodes: Sequence[str], required: bool,
                        until: float | None = None) -> None:
        """Every parameter of ``nodes``, spinning ``executor`` meanwhile (so a recording goes on). A node
        that does not answer within ``params_timeout`` (or by ``until``, monotonic s) is an error if
        ``required``, else a warning."""
        timeout = self.options.params_timeout
        for name in nodes:
            fqn = qualified_node_name(self.get_namespace(), name)
            self.watch_parameters(fqn)
            client = AsyncParameterClient(self, fqn)
            deadline = time.monotonic() + timeout
            if until is not None:
                deadline = min(deadline, until)
            try:
                while not client.services_are_ready():
                    if self.stopping:
                        raise _StopError
                    if time.monotonic() >= deadline:
                        raise TimeoutError
                    executor.spin_once(timeout_sec=0.05)
                names = list(self._call(executor, client.list_parameters, deadline).result.names)
                values = self._call(executor, partial(client.get_parameters, names), deadline).values
            except TimeoutError:
                self._watched.discard(fqn)
                if required:
                    raise BagError(f"node {fqn} did not answer its parameter services within {timeout:g} s") from None
                print(f"rdja-bag: {fqn} is not running: its parameters are not recorded", file=sys.stderr)
                continue
            self.recorded.nodes[fqn] = {n: parameter_json(parameter_value_to_python(v))
                                        for n, v in zip(names, values, strict=True)}
            print(f"rdja-bag: recorded the {len(names)} parameters of {fqn}", file=sys.stderr)

    def watch_parameters(self, fqn: str) -> None:
        """Keep the parameter changes node ``fqn`` announces on /parameter_events from now on."""
        self._watched.add(fqn)
        if self._events is None:
            self._events = self.create_subscription(
                ParameterEvent, PARAMETER_EVENTS, self.guarded("keeping a parameter event", self._on_parameter_event),
                qos_profile_parameter_events)

    # --------------------------------------------------------------------------------------- errors
    def fault(self, where: str, exc: BaseException) -> None:
        """An error of the recording (``where``: what failed): the first is kept and printed; from now on
        /diagnostics shows it as ERROR."""
        if not self.failure:
            writer = self.writer
            if isinstance(exc, BagError) and writer is not None and writer.error is not None:
                exc = writer.error        # (the file's own error, not the sentence about it)
            self.failure = f"{where} failed: {describe_error(exc)}"
            print(f"rdja-bag: error: {self.failure}", file=sys.stderr)

    def problem(self) -> str:
        """What went wrong with the recording ("" while nothing did): its own error or its writer's."""
        writer = self.writer
        if not self.failure and writer is not None and writer.error is not None:
            self.fault(f"writing {writer.path}", writer.error)
        return self.failure

    def guarded(self, where: str, fn: Callable[..., None]) -> Callable[..., None]:
        """``fn``, its errors kept by :meth:`fault` (a callback of the recorder never raises)."""
        @wraps(fn)
        def run(*args: Any) -> None:
            try:
                fn(*args)
            except Exception as exc:
                self.fault(where, exc)
        return run

    def keep_parameters(self, tool: str) -> None:
        """The parameters read so far written into the bag now (``rdja-bag reindex`` restores them from a
        bag whose recorder never closed it)."""
        writer = self.writer
        if writer is None or self.problem():
            return
        lock = self.hot.lock if isinstance(writer, BagWriter) else contextlib.nullcontext()  # (the hot path's)
        try:
            with lock:
                writer.keep_custom_data(self._custom_data(tool))
        except BagError as exc:
            self.fault(f"writing {writer.path}", exc)

    def _custom_data(self, tool: str) -> dict[str, str]:
        return encode_parameters(
            self.recorded.nodes, self.recorded.changes,
            recorded_by=f"{tool} " + ("--all" if self.options.all_topics else " ".join(self.options.topics)))

    def _on_parameter_event(self, event: ParameterEvent) -> None:
        if event.node not in self._watched:
            return
        t = self.get_clock().now().nanoseconds
        for p in list(event.new_parameters) + list(event.changed_parameters):
            self.recorded.changes.append(
                ParameterChange(t, event.node, p.name, parameter_json(parameter_value_to_python(p.value))))

    # ------------------------------------------------------------------------------------- topics
    def start(self, writer: BagWriter | QueuedWriter) -> None:
        """Begin recording into ``writer``: discover topics now and every 0.1 s; report on /diagnostics."""
        self.writer = writer
        self._diagnostics = self.create_publisher(DiagnosticArray, DIAGNOSTICS, DIAGNOSTICS_QOS)
        self._discover()
        self._every(0.1, self.guarded("discovering topics", self._discover), locked=False)
        self._every(1.0, self.guarded("publishing diagnostics", self._publish_diagnostics), locked=True)
        if isinstance(writer, BagWriter):  # (a QueuedWriter's thread flushes its chunks itself)
            self._every(CHUNK_PERIOD / 2, self.guarded(f"writing {writer.path}", self._flush_due), locked=True)

    def _flush_due(self) -> None:
        writer = self.writer
        if isinstance(writer, BagWriter) and writer.error is None:
            writer.flush_due()

    def _every(self, period: float, fn: Callable[[], None], locked: bool) -> None:
        """``fn`` every ``period`` s from now on: a timer of the node's executor (holding the hot path's lock,
        under which the hot path writes, if ``locked``)."""
        self.create_timer(period, self.hot.locked(fn) if locked else fn)

    def close_bag(self, tool: str) -> str:
        """The recorded parameters into the bag's metadata (``recorded_by``: ``tool`` and the topics asked
        for), then the bag closed; what was written, also printed with the topics never published.
        BagError (printed too) if the bag failed: what it holds and how to salvage it."""
        writer = self.writer
        if writer is None:
            raise BagError("no bag is being recorded")
        self.problem()                # (an earlier error of the writer's thread is a writing error)
        try:
            writer.set_custom_data(self._custom_data(tool))
            writer.close()
        except Exception as exc:  # (BagError of a full disk or a closed file, or any other)
            self.fault(f"closing {writer.path}", exc)
        dropped = self.dropped + (writer.dropped if isinstance(writer, QueuedWriter) else 0)
        counts = ", ".join(f"{t}: {n}" for t, n in sorted(self.counts.items())) or "no topics"
        if self.problem():
            text = (f"{self.failure}; the chunks written before are in {writer.path}: rdja-bag reindex "
                    f"{writer.path} makes a readable bag of them"
                    + (f"; {dropped} messages dropped" if dropped else ""))
            print(f"rdja-bag: {text}", file=sys.stderr)
            raise BagError(text)
        summary = (f"wrote {writer.path}: {writer.count} messages ({counts})"
                   + (f"; {dropped} dropped" if dropped else ""))
        print(f"rdja-bag: {summary}", file=sys.stderr)
        for t in self.missing():
            print(f"rdja-bag: {t} was never published: not in the bag", file=sys.stderr)
        return summary

    def _publish_diagnostics(self) -> None:
        """The recording's state on /diagnostics: ERROR with the error of a failed bag or when messages are
        dropped, WARN while named topics are not yet published, else OK."""
        writer = self.writer
        if writer is None:
            return
        problem = self.problem()
        values: dict[str, object] = {"bag": writer.path, "messages": writer.count, **self.extra_values()}
        dropped = self.dropped
        if isinstance(writer, QueuedWriter):
            dropped += writer.dropped
            values["queued"] = writer.queued
        if dropped or problem:
            values["dropped"] = dropped
            level, message = "error", problem or f"{dropped} messages dropped: the bag's disk does not keep up"
        else:
            notes = self.notes()
            level = "warn" if notes else "ok"
            message = f"recording {writer.count} messages on {len(self._connections)} topics" + "".join(
                f"; {note}" for note in notes)
        status = diagnostic_status(self.get_fully_qualified_name(), str(writer.path), level, message,
                                   {**values, **self.counts})
        self._diagnostics.publish(diagnostic_array(self.get_clock().now().to_msg(), [status]))

    def notes(self) -> list[str]:
        """What the status warns of while the recording goes well: the named topics not yet published."""
        missing = self.missing()
        return [f"not yet published: {', '.join(missing)}"] if missing else []

    def extra_values(self) -> dict[str, object]:
        """More values of the status (none here)."""
        return {}

    def _discover(self) -> None:
        if self.writer is None:
            return
        for name, types in self.get_topic_names_and_types():
            if name in self._connections or name in self._skipped:
                continue
            if not (name in self.wanted or (self.options.all_topics and name not in _IGNORED)):
                continue
            if len(types) != 1:
                print(f"rdja-bag: {name} has several types ({', '.join(types)}): not recorded", file=sys.stderr)
                self._skipped.add(name)
                continue
            offered = [info.qos_profile for info in self.get_publishers_info_by_topic(name)]
            if not offered:
                continue  # only subscribers so far: wait for a publisher to learn the offered QoS
            try:
                cls = message_class(types[0])
                with self.hot.lock:           # (the hot path writes meanwhile)
                    conn = self.writer.add_topic(name, types[0], offered)
            except BagError as exc:
                print(f"rdja-bag: {name} not recorded: {exc}", file=sys.stderr)
                self._skipped.add(name)
                continue
            self._connections[name] = conn
            self.counts[name] = 0
            how = self._take(name, cls, conn, offered)
            print(f"rdja-bag: recording {name} ({types[0]}{how})", file=sys.stderr)

    def _take(self, name: str, cls: Any, conn: Any, offered: Sequence[Any]) -> str:
        """Start taking ``name``'s messages into ``conn``; how, for the log ("" here: over DDS)."""
        self.hot.subscribe(cls, name, self.guarded(f"recording {name}", partial(self._on_message, name, conn)),
                           _subscription_qos(offered), raw=True, info=True)
        self.hot.start()
        return ""

    def _on_message(self, topic: str, conn: Any, data: bytes, info: dict[str, Any]) -> None:
        writer = self.writer
        if writer is None:
            return
        if writer.error is not None or self.failure:
            self.dropped += 1
            return
        t = 0 if self.options.use_sim_time else int(info.get("received_timestamp") or 0)
        if t <= 0:
            t = self.get_clock().now().nanoseconds
        try:
            writer.write(conn, t, data)
        except BagError as exc:       # (a full disk, as the chunk went to the file)
            self.dropped += 1
            self.fault(f"writing {writer.path}", exc)
            return
        self.counts[topic] += 1

    def missing(self) -> list[str]:
        """Named topics never seen."""
        return sorted(self.wanted - set(self._connections) - self._skipped)


def default_output() -> Path:
    """``rosbag2_YYYY_MM_DD-HH_MM_SS`` in the working directory, as rosbag2 names its bags."""
    return Path(datetime.now().strftime("rosbag2_%Y_%m_%d-%H_%M_%S"))


def _drain(executor: SingleThreadedExecutor, node: BagRecorder, writer: BagWriter, limit: float = 1.0) -> None:
    """Write what the middleware has already received: spin (the hot path takes meanwhile) until a pass
    brings nothing new; then stop the hot path."""
    deadline = time.monotonic() + limit
    while time.monotonic() < deadline:
        before = writer.count
        for _ in range(50):
            executor.spin_once(timeout_sec=0.01)
        if writer.count == before:
            break
    node.hot.stop()


def record(options: RecordOptions, ros_args: Sequence[str] = ()) -> int:
    """Record until SIGINT, SIGTERM or ``options.duration``; 0 on success, 1 if the bag failed (printed:
    the error, and that ``rdja-bag reindex`` salvages what was written).

    The signals only set a flag (rclpy's own handlers are off), so no message is cut in half: the loop
    stops, the messages already received are written, and the bag is closed."""
    if options.duration is not None and not (math.isfinite(options.duration) and options.duration > 0.0):
        raise BagError(f"--duration must be finite and > 0 s, got {options.duration}")
    if not (math.isfinite(options.params_timeout) and options.params_timeout > 0.0):
        raise BagError(f"--params-timeout must be finite and > 0 s, got {options.params_timeout}")
    new_bag(options.output)

    rclpy.init(args=["rdja-bag", *ros_args], signal_handler_options=SignalHandlerOptions.NO)
    node: BagRecorder | None = None
    writer: BagWriter | None = None
    executor: SingleThreadedExecutor | None = None

    def on_signal(signum: int, frame: Any) -> None:
        if node is not None:
            node.stopping = True

    previous = {sig: signal.signal(sig, on_signal) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        node = BagRecorder(options)
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        if options.params_explicit:  # named nodes must answer before anything is recorded
            node.read_parameters(executor, options.params_from, required=True)
        writer = BagWriter(options.output)
        writer.open()
        print(f"rdja-bag: recording to {options.output} (Ctrl-C to stop)", file=sys.stderr)
        node.start(writer)
        deadline = None if options.duration is None else time.monotonic() + options.duration
        if not options.params_explicit:  # the default controller, if it runs: read while recording
            node.read_parameters(executor, options.params_from, required=False, until=deadline)
        node.keep_parameters("rdja-bag record")
        while rclpy.ok() and not node.stopping:
            if deadline is not None and time.monotonic() >= deadline:
                break
            executor.spin_once(timeout_sec=0.05)
    except (_StopError, ExternalShutdownException):
        pass
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        rc = 0
        if writer is not None and node is not None and executor is not None:
            node.stopping = False
            _drain(executor, node, writer)
            try:
                node.close_bag("rdja-bag record")
            except BagError:
                rc = 1                    # (printed by close_bag)
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return rc
