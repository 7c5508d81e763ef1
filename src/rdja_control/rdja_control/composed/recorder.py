"""``rdja_bag_recorder`` inside a composed process: the graph's bag written where its messages are made.

rosbag2's composable recorder pattern: the recorder is a node of the container, so the 1 kHz topics need
not cross a process boundary to reach a bag. A separate ``rdja-bag record`` costs the composed process a
DDS write for each message of every recorded 1 kHz topic (about 100 µs a SYNC for five of them, 28 % of
the time the process held the GIL in a lockstep demo) and takes half a core of its own.

:class:`InProcessRecorder` is :class:`~rdja_control.tools.bag_record.BagRecorder` (same node name,
topic discovery, offered QoS in the bag, parameters and their changes in the metadata, /diagnostics
status) with four differences:

* a topic whose publishers are all publishing helpers of this process (the driver's, estimator's and
  controller's 1 kHz topics, the plant's ground truth) is *tapped* (:meth:`rdja_msgs_py.taps.TapRegistry.tap`):
  each message's CDR bytes reach the recorder in the publisher's thread, stamped then with the wall clock
  (the receive time a DDS reader would give), and the publisher makes no DDS write for it. Topics with a
  publisher elsewhere (``sim/external_wrench`` from a user, ``/diagnostics``, ``/parameter_events``) are
  subscribed over DDS as ``rdja-bag record`` does; a tapped topic that gains a publisher in another process
  moves to DDS at the next discovery (0.1 s; the messages of the move are lost until the publishers here
  match the new reader, 46 ms of a 1 kHz topic in the test, as a new topic's first messages are; none twice). The
  control loop's own topics (``loop_topics``: actuator_states, joint_states, the estimator's wrench,
  actuator_commands) stay tapped whatever else publishes on them: the bag holds the loop's messages and no
  other's. A publisher of another process on one of them (an outside command stream, a second stack's
  node) is named in a WARN on the recorder's /diagnostics status and on stderr, and its messages are not
  recorded;
* messages are queued and written to the MCAP file by a thread of their own
  (:class:`~rdja_msgs_py.bags.writing.QueuedWriter`), every 20 ms: the cycle only appends. In wall clock
  the writer pauses 20 µs after every 8 messages, so that the cycle thread waking meanwhile gets the GIL
  at once (without the pauses the composed loop's period p99 was 1.21-1.26 ms against 1.10 ms with the
  writer idle);
* topic discovery (every 0.1 s) and the /diagnostics status (every 1 s) run in a thread of their own
  (:class:`~rdja_msgs_py.hotpath.Ticker`), not as timers of the executor: each executor wake-up rebuilds
  its wait set over every entity of the process's nodes, and a 10 Hz timer there cost 11 % of the time the
  lockstep process held the GIL; a tapped topic's publishers are looked at again only when their count
  changes;
* parameters are read from the nodes of this process directly (their services are served by the
  executor this node runs on); ``--record-params-from`` names a node of this process.

Recording starts when the container has started its nodes, or, with ``on_request``, when
``~/record`` (std_srvs/Trigger) is called; ``~/stop`` closes the bag (the process goes on). Both answer
with the recording's state: ``recording N topics to BAG`` and, while some named topics have no publisher
yet, ``; not yet published: ...``. At the container's shutdown the bag is closed after the drives are
released, so it holds the last samples, and before the nodes are destroyed.

No error of the recording takes the process down (a callback here that raised would shut the process's
one context down, and with it the driver, estimator and controller): the writer thread keeps a full disk's
error and stops writing; ``~/record`` and ``~/stop`` answer ``success: false`` with the error (``~/stop``:
the bag could not be closed; its chunks are in the file for ``rdja-bag reindex``); closing at shutdown
prints it; and /diagnostics shows the recorder ERROR with the error text, every second, also after a
failed ``~/stop``.
"""

from __future__ import annotations

import sys
import threading
import time
from collections.abc import Callable, Sequence
from functools import partial
from typing import Any

from rclpy.node import Node
from rclpy.parameter import Parameter
from std_srvs.srv import Trigger

from rdja_control.tools.bag_record import BagRecorder, RecordOptions, parameter_json
from rdja_msgs_py.bags.reading import BagError
from rdja_msgs_py.bags.writing import BagWriter, QueuedWriter
from rdja_msgs_py.hotpath import Ticker
from rdja_msgs_py.names import qualified_node_name
from rdja_msgs_py.taps import TAPS

__all__ = ["InProcessRecorder"]


class InProcessRecorder(BagRecorder):
    """The bag recorder of a composed process (see the module)."""

    #: Wall clock: the writer's pause after every few messages, s (:class:`QueuedWriter`'s ``pace``).
    PACE = 2e-5
    TOOL = "composed_stack --record"

    def __init__(self, options: RecordOptions, nodes: Sequence[Node], on_request: bool = False,
                 realtime: bool = True, loop_topics: Sequence[str] = ()) -> None:
        """``realtime``: the process runs a loop with deadlines (wall clock): the writer paces itself;
        ``loop_topics``: the control loop's topics (fully resolved names), recorded from this process only."""
        super().__init__(options)
        self.loop_topics = frozenset(loop_topics)
        self.foreign: dict[str, str] = {}      # loop topic -> its publishers in no node of this process
        self.nodes = {n.get_fully_qualified_name(): n for n in nodes}
        self.on_request = on_request
        self.realtime = realtime
        self.tapped: dict[str, tuple[Any, Any, Sequence[Any]]] = {}   # topic -> (class, connection, offered)
        self._tapped_count: dict[str, int] = {}    # topic -> publishers the graph showed when last looked at
        self._last_tapped: dict[str, bytes] = {}   # topic -> the CDR of its newest tapped message
        self._moved: set[str] = set()              # topics moved to DDS, their first DDS message not yet seen
        self.summary = ""                 # what was written, once closed
        self._closed = False
        self._discovery = threading.Lock()          # the tickers' thread against ~/record's
        self._tickers: list[Ticker] = []
        self.create_service(Trigger, "~/record", self._answer(self._srv_record))
        self.create_service(Trigger, "~/stop", self._answer(self._srv_stop))

    # ------------------------------------------------------------------------------- life cycle

    def compose_start(self) -> None:
        """Begin recording now, unless only on request."""
        if not self.on_request:
            self.begin()

    def release(self) -> None:
        """Close the bag (the container calls this once the drives are released)."""
        self.finish()

    def begin(self) -> None:
        """Create the bag, read the parameters and take the topics (idempotent; BagError if it cannot)."""
        if self.writer is not None or self._closed:
            return
        bag = BagWriter(self.options.output)
        bag.open()
        self.read_local_parameters(self.options.params_from, required=self.options.params_explicit)
        self.start(QueuedWriter(bag, pace=self.PACE if self.realtime else 0.0))
        self.keep_parameters(self.TOOL)
        print(f"rdja-bag: recording to {self.options.output} in this process", file=sys.stderr)

    def _every(self, period: float, fn: Callable[[], None], locked: bool) -> None:
        """``fn`` every ``period`` s on a :class:`Ticker` thread, not the executor (see the module), and never
        under the hot path's lock: the queued writer has a lock of its own, and the taps wait on that one."""
        ticker = Ticker(self.hot, period, fn, f"recorder{fn.__name__}", locked=False)
        self._tickers.append(ticker)
        ticker.start()

    def finish(self) -> str:
        """Stop taking messages, write the queued ones and close the bag; what was written (idempotent)."""
        if self._closed or self.writer is None:
            return self.summary
        with self._discovery:
            self._closed = True
        for ticker in self._tickers:
            ticker.stop()
        TAPS.untap(self.hot)
        self.tapped.clear()
        self.hot.stop()
        try:
            self.summary = self.close_bag(self.TOOL)
        except BagError as exc:        # (printed by close_bag): reported from now on, the process goes on
            self.summary = str(exc)
            self._every(1.0, self.guarded("publishing diagnostics", self._publish_diagnostics), locked=True)
        return self.summary

    def state(self) -> str:
        """``recording N topics to BAG[; not yet published: ...]``, or what was written, or what failed."""
        if self._closed:
            return self.summary
        if self.writer is None:
            return f"not recording yet ({self.options.output} on ~/record)"
        if self.problem():
            return f"{self.problem()} (recording to {self.writer.path} stopped; ~/stop closes what it can)"
        missing = self.missing()
        return (f"recording {len(self._connections)} topics to {self.writer.path}"
                + (f"; not yet published: {', '.join(missing)}" if missing else ""))

    def _answer(self, fn: Callable[[Trigger.Response], Trigger.Response]
                ) -> Callable[[Trigger.Request, Trigger.Response], Trigger.Response]:
        """A Trigger service of ``fn``: any error it raises is the answer (success false, the error)."""
        def serve(request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
            try:
                return fn(response)
            except Exception as exc:
                self.fault(f"{fn.__name__.removeprefix('_srv_')}", exc)
                response.success, response.message = False, str(exc) or type(exc).__name__
                return response
        return serve

    def _srv_record(self, response: Trigger.Response) -> Trigger.Response:
        if self._closed:
            response.success, response.message = False, f"the bag is closed ({self.summary})"
            return response
        try:
            self.begin()
            self._discover()
        except BagError as exc:
            response.success, response.message = False, str(exc)
            return response
        response.success, response.message = not self.problem(), self.state()
        return response

    def _srv_stop(self, response: Trigger.Response) -> Trigger.Response:
        if self.writer is None:
            response.success, response.message = False, "not recording"
            return response
        response.message = self.finish()
        response.success = not self.problem()
        return response

    # ------------------------------------------------------------------------------- parameters

    def read_local_parameters(self, nodes: Sequence[str], required: bool) -> None:
        """Every parameter of ``nodes`` (nodes of this process), and their changes from now on. One that is
        not in this process is an error if ``required``, else a warning."""
        for name in nodes:
            fqn = qualified_node_name(self.get_namespace(), name)
            node = self.nodes.get(fqn)
            if node is None:
                why = f"node {fqn} is not in this process (its nodes: {', '.join(sorted(self.nodes))})"
                if required:
                    raise BagError(why)
                print(f"rdja-bag: {why}: its parameters are not recorded", file=sys.stderr)
                continue
            self.watch_parameters(fqn)
            self.recorded.nodes[fqn] = {n: parameter_json(p.value if isinstance(p, Parameter) else p)
                                        for n, p in sorted(node.get_parameters_by_prefix("").items())}
            print(f"rdja-bag: recorded the {len(self.recorded.nodes[fqn])} parameters of {fqn}", file=sys.stderr)

    # ------------------------------------------------------------------------------- topics

    def _publisher_nodes(self, name: str) -> list[tuple[str, str]]:
        return [(i.node_namespace, i.node_name) for i in self.get_publishers_info_by_topic(name)]

    def _take(self, name: str, cls: Any, conn: Any, offered: Sequence[Any]) -> str:
        publishers = self._publisher_nodes(name)
        loop = name in self.loop_topics and TAPS.has_source(name)
        if loop or TAPS.local_only(name, publishers):
            self.tapped[name] = (cls, conn, offered)
            self._tapped_count[name] = len(publishers)
            TAPS.tap(name, self.hot, partial(self._on_tapped, name, conn))
            if loop:
                self._note_foreign(name, publishers)
            return ", in-process"
        return super()._take(name, cls, conn, offered) + ", DDS"

    def _note_foreign(self, name: str, publishers: Sequence[tuple[str, str]]) -> None:
        """The publishers of the loop's topic ``name`` in no node of this process: warned about, not recorded."""
        foreign = ", ".join(qualified_node_name(ns, n) for ns, n in TAPS.foreign(name, publishers))
        if foreign == self.foreign.get(name, ""):
            return
        if foreign:
            self.foreign[name] = foreign
            print(f"rdja-bag: {name} has a publisher that is not the control loop's: {foreign}: its messages are "
                  "not recorded (the bag holds the loop's)", file=sys.stderr)
        else:
            self.foreign.pop(name, None)

    def _discover(self) -> None:
        with self._discovery:
            if self._closed:
                return
            super()._discover()
            for name, (cls, conn, offered) in list(self.tapped.items()):
                if self.count_publishers(name) == self._tapped_count[name]:
                    continue                        # (the count is cheap, the endpoints' info is not)
                publishers = self._publisher_nodes(name)
                self._tapped_count[name] = len(publishers)
                if name in self.loop_topics:
                    self._note_foreign(name, publishers)
                elif not TAPS.local_only(name, publishers):
                    print(f"rdja-bag: {name} has a publisher in another process: recorded over DDS from now on",
                          file=sys.stderr)
                    del self.tapped[name]
                    self._moved.add(name)
                    TAPS.untap(self.hot, name)           # (first: the messages of the move are lost, ...
                    super()._take(name, cls, conn, offered)

    def _on_message(self, topic: str, conn: Any, data: bytes, info: dict[str, Any]) -> None:
        """A DDS message into the bag (the base's); the first one of a topic moved to DDS is dropped if it is
        its last tapped message (... and none doubled: a publisher that handed it to the tap before the move
        can write it to DDS after the new reader has matched)."""
        if topic in self._moved:
            self._moved.discard(topic)
            if data == self._last_tapped.pop(topic, None):
                return
        super()._on_message(topic, conn, data, info)

    def _on_tapped(self, topic: str, conn: Any, data: bytes) -> None:
        writer = self.writer
        if writer is None:
            return
        try:
            t = self.get_clock().now().nanoseconds if self.options.use_sim_time else time.time_ns()
            writer.write(conn, t, data)        # (only queues: never waits for the disk, never raises)
            self.counts[topic] += 1
            self._last_tapped[topic] = data
        except Exception as exc:               # (nothing may reach the publisher's thread: the cycle)
            self.fault(f"recording {topic}", exc)

    def _publish_diagnostics(self) -> None:
        if self._closed and not self.problem():
            return                              # (the bag is closed: nothing more to report)
        super()._publish_diagnostics()

    def notes(self) -> list[str]:
        """The base's, and the loop's topics' publishers that are not the loop's (not recorded)."""
        foreign = self._foreign_text()
        return [*super().notes(), *([f"a publisher that is not the control loop's, not recorded: {foreign}"]
                                    if foreign else [])]

    def extra_values(self) -> dict[str, object]:
        return {"foreign_publishers": self._foreign_text() or "none"}

    def _foreign_text(self) -> str:
        return "; ".join(f"{t}: {names}" for t, names in sorted(self.foreign.items()))
