"""Writing rosbag2 bags of rdja topics as rosbag2 Jazzy does.

A bag written here is a rosbag2 directory with ``metadata.yaml`` (version 9) and one MCAP file (the
rosbag2 default storage), written with rosbags: every topic's connection carries the message definition
and RIHS01 type hash of the ROS 2 Jazzy typestore and the QoS profiles its publishers offered, and the
messages are the CDR bytes exactly as rclpy serialised them. ``ros2 bag info`` / ``ros2 bag play`` read
it. Recorded controller parameters go into the metadata's ``custom_data``
(:mod:`rdja_msgs_py.bags.parameters` describes the keys). The metadata (``metadata.yaml`` and its copy in
the MCAP file) says ``ros_distro: jazzy``, the distribution whose message definitions the bag holds.

Crash safety: the messages go to the file in chunks (MCAP Chunk records with their message indexes),
one closed and written to the operating system at the latest :data:`CHUNK_PERIOD` s after its first
message (:meth:`BagWriter.flush_due`), so a writer killed with SIGKILL leaves every message it took up to
that long before, in whole chunks; ``rdja-bag reindex`` (:mod:`rdja_msgs_py.bags.reindex`) rebuilds the
summary, the indexes and ``metadata.yaml`` it never wrote. (The data is handed to the kernel, not synced
to the disk: a power cut can lose what the kernel had not written yet.) After an error of the file (a
full disk), nothing more is written to it, so what is there stays a readable prefix.
"""

from __future__ import annotations

import contextlib
import importlib
import os
import threading
import time
from collections import deque
from collections.abc import Mapping, Sequence
from pathlib import Path
from types import TracebackType
from typing import Any

from rosbags.interfaces import (
    Connection,
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)
from rosbags.rosbag2 import StoragePlugin, Writer, WriterError

from rdja_msgs_py.bags.mcapfile import metadata_record
from rdja_msgs_py.bags.reading import BagError, describe_error
from rdja_msgs_py.typestore import jazzy_typestore

__all__ = ["CHUNK_PERIOD", "CUSTOM_DATA_RECORD", "BagWriter", "QueuedWriter", "message_class", "new_bag",
           "qos_from_rclpy", "qos_to_rclpy"]

#: Longest time a message waits in the open chunk before the chunk goes to the file, s.
CHUNK_PERIOD = 0.1
#: Name of the MCAP Metadata record that keeps ``custom_data`` in the file while recording
#: (:meth:`BagWriter.keep_custom_data`), for a bag whose writer never closed it.
CUSTOM_DATA_RECORD = "rdja.custom_data"

#: ``ros_distro`` of the bags written here (rosbags would write its own name).
ROS_DISTRO = "jazzy"
_ROSBAGS_DISTRO = "ros_distro: rosbags"

_INFINITE = QosTime(2147483647, 4294967295)  # how rosbag2 writes an unset (infinite) duration


def _qos_time(ns: int) -> QosTime:
    if ns <= 0 or ns >= 2**63 - 1:
        return QosTime(0, 0) if ns <= 0 else _INFINITE
    sec, nsec = divmod(int(ns), 1_000_000_000)
    return _INFINITE if sec > 2147483647 else QosTime(sec, nsec)


def qos_from_rclpy(profile: Any) -> Qos:
    """A rosbags ``Qos`` of an ``rclpy.qos.QoSProfile`` (the enums share their values)."""
    return Qos(
        history=QosHistory(int(profile.history)),
        depth=int(profile.depth),
        reliability=QosReliability(int(profile.reliability)),
        durability=QosDurability(int(profile.durability)),
        deadline=_qos_time(profile.deadline.nanoseconds),
        lifespan=_qos_time(profile.lifespan.nanoseconds),
        liveliness=QosLiveliness(int(profile.liveliness)),
        liveliness_lease_duration=_qos_time(profile.liveliness_lease_duration.nanoseconds),
        avoid_ros_namespace_conventions=bool(profile.avoid_ros_namespace_conventions),
    )


def qos_to_rclpy(offered: Sequence[Qos], min_depth: int = 1) -> Any:
    """The rclpy profile to replay a topic with, from its recorded offered profiles: reliable unless every
    publisher was best effort, transient local only if every publisher was. The depth is the largest
    recorded one (discovery reports none, depth 0: then 1 for transient-local topics, 10 otherwise);
    volatile topics get at least ``min_depth``, so a replay does not drop what a slow reader has not
    taken yet, while a transient-local topic keeps its depth, so late joiners get what they would have got."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    best_effort = bool(offered) and all(q.reliability == QosReliability.BEST_EFFORT for q in offered)
    latched = bool(offered) and all(q.durability == QosDurability.TRANSIENT_LOCAL for q in offered)
    depth = max((q.depth for q in offered if q.depth > 0), default=1 if latched else 10)
    if not latched:
        depth = max(depth, min_depth)
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=ReliabilityPolicy.BEST_EFFORT if best_effort else ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)


def message_class(msgtype: str) -> Any:
    """The rclpy message class of a type name ``pkg/msg/Name``; BagError when it is not installed."""
    parts = msgtype.split("/")
    if len(parts) != 3 or parts[1] != "msg" or not all(parts):
        raise BagError(f"{msgtype!r} is not a message type name (pkg/msg/Name)")
    try:
        module = importlib.import_module(f"{parts[0]}.msg")
        return getattr(module, parts[2])
    except (ImportError, AttributeError):
        raise BagError(f"message type {msgtype} is not installed (no Python module {parts[0]}.msg with "
                       f"{parts[2]})") from None


def new_bag(path: str | Path) -> Path:
    """``path`` as a Path, if nothing exists there yet; BagError if something does."""
    p = Path(path)
    if p.exists():
        raise BagError(f"{p} exists already; rosbag2 bags are never overwritten")
    return p


class _Sink:
    """The MCAP file under rosbags' writer: what rosbags writes is kept until :meth:`flush`, then written
    whole with ``os.write``. After an error nothing more reaches the file, so a record a full disk cut
    stays its last one (a buffered file would write the rest of it, or the next records, once there is
    room again, and leave a damaged record in the middle)."""

    def __init__(self, fd: int, position: int) -> None:
        self._fd = fd
        self._position = position
        self._pending = bytearray()
        self.error: OSError | None = None

    def write(self, data: bytes | memoryview) -> int:
        self._pending += data
        self._position += len(data)
        return len(data)

    def tell(self) -> int:
        return self._position

    def flush(self) -> None:
        if self.error is not None:
            raise self.error
        view = memoryview(self._pending)
        try:
            while view:
                view = view[os.write(self._fd, view):]
        except OSError as exc:
            self.error = exc
            raise
        finally:
            view.release()
        self._pending.clear()

    def close(self) -> None:
        """Write what is pending, then close the file."""
        try:
            self.flush()
        finally:
            self.abort()

    def abort(self) -> None:
        """Close the file, writing nothing more (idempotent)."""
        fd, self._fd = self._fd, -1
        if fd >= 0:
            with contextlib.suppress(OSError):
                os.close(fd)


class BagWriter:
    """A new rosbag2 bag (MCAP, metadata version 9) of CDR messages; use as a context manager.

    ``path`` must not exist. On leaving the context the bag is closed (index, summary and
    ``metadata.yaml`` written), also after an exception in the caller, so what was recorded stays readable.
    Chunks go to the file at least every ``chunk_period`` s (the module says what a crash loses). An
    error of the file stops the writing for good: :attr:`error` keeps it, and :meth:`write`, :meth:`flush`
    and :meth:`close` raise :class:`BagError` with its text.
    """

    def __init__(self, path: str | Path, chunk_period: float = CHUNK_PERIOD) -> None:
        if not chunk_period > 0.0:
            raise ValueError(f"chunk_period must be > 0 s, got {chunk_period}")
        self.path = new_bag(path)
        self.chunk_period = chunk_period
        self._writer = Writer(self.path, version=9, storage_plugin=StoragePlugin.MCAP)
        self._open = False
        self._topics: dict[str, Connection] = {}
        self._sink: _Sink | None = None
        self._due: float | None = None     # monotonic s by which the open chunk goes to the file
        self.count = 0
        self.error: BaseException | None = None

    def __enter__(self) -> BagWriter:
        self.open()
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()

    def open(self) -> None:
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._writer.open()
            storage: Any = self._writer.storage
            storage.bio.flush()           # (the magic and the Header record)
            self._sink = _Sink(os.dup(storage.bio.fileno()), storage.bio.tell())
            storage.bio.close()
            storage.bio = self._sink
        except (OSError, WriterError) as exc:
            raise BagError(f"{self.path}: cannot create the bag: {exc}") from None
        self._open = True

    def add_topic(self, topic: str, msgtype: str, offered_qos: Sequence[Any] = ()) -> Connection:
        """A connection for ``topic``; ``offered_qos`` are rclpy QoSProfiles (or rosbags Qos) of its publishers."""
        if topic in self._topics:
            return self._topics[topic]
        store = jazzy_typestore()
        if msgtype not in store.fielddefs:
            raise BagError(f"{topic}: message type {msgtype} is not in the ROS 2 Jazzy typestore")
        profiles = [q if isinstance(q, Qos) else qos_from_rclpy(q) for q in offered_qos]
        conn = self._writer.add_connection(topic, msgtype, typestore=store, offered_qos_profiles=profiles)
        self._topics[topic] = conn
        return conn

    def write(self, connection: Connection, t_ns: int, data: bytes) -> None:
        """One message: receive time t_ns (ns) and its CDR bytes; the open chunk goes to the file when due."""
        self._check()
        self._writer.write(connection, int(t_ns), data)
        self.count += 1
        now = time.monotonic()
        if self._due is None:
            self._due = now + self.chunk_period
        elif now >= self._due:
            self.flush()

    def flush_due(self) -> None:
        """:meth:`flush` if the open chunk's first message is ``chunk_period`` s old (call it periodically
        while messages may stop coming)."""
        if self._open and self._due is not None and time.monotonic() >= self._due:
            self.flush()

    def flush(self) -> None:
        """Close the open chunk and write it, with its message indexes, to the file."""
        self._check()
        storage: Any = self._writer.storage
        try:
            if storage.chunk.bio.tell():
                storage.close_chunk()
            storage.bio.flush()
        except Exception as exc:
            raise self._failed("writing", exc) from None
        self._due = None

    def set_custom_data(self, entries: Mapping[str, str]) -> None:
        """Entries of the metadata's ``custom_data`` (string to string)."""
        for key, value in entries.items():
            self._writer.set_custom_data(str(key), str(value))

    def keep_custom_data(self, entries: Mapping[str, str]) -> None:
        """:meth:`set_custom_data`, and the entries written to the file now (a Metadata record
        :data:`CUSTOM_DATA_RECORD` between two chunks), so that a bag whose writer never closed it keeps
        them (``rdja-bag reindex`` restores them)."""
        self.set_custom_data(entries)
        self._check()
        self.flush()
        assert self._sink is not None
        self._sink.write(metadata_record(CUSTOM_DATA_RECORD, {str(k): str(v) for k, v in entries.items()}))
        self.flush()

    def _check(self) -> None:
        if self.error is not None:
            raise BagError(f"{self.path}: the bag failed earlier: {describe_error(self.error)}")
        if not self._open:
            raise BagError(f"{self.path}: the bag is not open")

    def _failed(self, doing: str, exc: BaseException) -> BagError:
        """Keep the file's error (nothing more is written to it); the BagError that says so."""
        if self.error is None:
            self.error = exc
        return BagError(f"{self.path}: {doing} the bag failed: {describe_error(exc)}")

    def close(self) -> None:
        """Write the rest, the summary and ``metadata.yaml`` (idempotent). After an error of the file, only
        close it (BagError): what it holds is whole chunks, which ``rdja-bag reindex`` makes a bag of."""
        if not self._open:
            return
        self._open = False
        storage: Any = self._writer.storage
        if self.error is not None:
            self._abort()
            raise BagError(f"{self.path}: not closed: writing the bag failed earlier: "
                           f"{describe_error(self.error)}")
        try:
            close_storage = storage.close  # the metadata copy inside the MCAP file, retagged
            storage.close = lambda version, metadata: close_storage(version, _retag(metadata))
            self._writer.close()
            meta = self.path / "metadata.yaml"
            meta.write_text(_retag(meta.read_text(encoding="utf8")), encoding="utf8")
        except Exception as exc:
            self._abort()
            raise self._failed("closing", exc) from None

    def _abort(self) -> None:
        if self._sink is not None:
            self._sink.abort()
        self._writer.storage = None


class QueuedWriter:
    """The messages of a :class:`BagWriter` written by a thread of its own, so that a 1 kHz cycle that
    records only appends to a queue (0.1 µs) and never waits for a chunk going to disk.

    The thread wakes every ``period`` s and writes what has queued since, in order, and the open chunk to
    the file when it is due (:meth:`BagWriter.flush_due`): a message is in the file at most ``period`` +
    the writer's ``chunk_period`` + one more ``period`` after it was queued (0.14 s by default), while the
    thread keeps up. :meth:`close` writes the rest. A queue that reaches ``limit`` messages (the disk
    cannot keep up) drops what comes, counted in :attr:`dropped`; an error of the writer (a full disk)
    stops the writing, kept in :attr:`error` (the file's own error, e.g. the OSError).
    """

    #: ``pace``: messages written between two pauses (about 2.5 µs each).
    SLICE = 8

    def __init__(self, writer: BagWriter, period: float = 0.02, limit: int = 2_000_000, pace: float = 0.0) -> None:
        """``pace`` > 0: pause that long (s) after every :data:`SLICE` messages, so that a thread with a
        deadline that wakes while the queue is written gets the GIL within about 20 µs. (Python hands it
        over only after a switch interval, and a thread that releases it and takes it again at once, as
        ``time.sleep(0)`` does, keeps it: a writer without pauses made a 1 kHz cycle's period p99 0.2 ms
        longer.) 0: no pauses, for a loop without deadlines."""
        self.writer = writer
        self.pace = pace
        self.period = period
        self.limit = limit
        self.dropped = 0
        self.error: BaseException | None = None
        self._queue: deque[tuple[Connection, int, bytes]] = deque()
        self._lock = threading.Lock()        # the writer's: the thread's writes, add_topic, close
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="bag-writer", daemon=True)
        self._thread.start()

    @property
    def path(self) -> Path:
        return self.writer.path

    @property
    def count(self) -> int:
        """Messages written so far."""
        return self.writer.count

    def add_topic(self, topic: str, msgtype: str, offered_qos: Sequence[Any] = ()) -> Connection:
        """:meth:`BagWriter.add_topic` (any thread)."""
        with self._lock:
            return self.writer.add_topic(topic, msgtype, offered_qos)

    def set_custom_data(self, entries: Mapping[str, str]) -> None:
        """:meth:`BagWriter.set_custom_data` (any thread)."""
        with self._lock:
            self.writer.set_custom_data(entries)

    def keep_custom_data(self, entries: Mapping[str, str]) -> None:
        """:meth:`BagWriter.keep_custom_data` (any thread; BagError if the bag failed)."""
        with self._lock:
            try:
                self.writer.keep_custom_data(entries)
            except BagError as exc:
                self._keep(exc)
                raise

    @property
    def queued(self) -> int:
        """Messages waiting to be written."""
        return len(self._queue)

    def write(self, connection: Connection, t_ns: int, data: bytes) -> None:
        """Queue one message: receive time t_ns (ns) and its CDR bytes (any thread)."""
        if len(self._queue) >= self.limit or self.error is not None:
            self.dropped += 1
            return
        self._queue.append((connection, t_ns, data))

    def _keep(self, exc: BaseException) -> None:
        """The first error: the file's own (the writer keeps it), else ``exc``."""
        if self.error is None:
            self.error = self.writer.error or exc

    def _drain(self, pace: float = 0.0) -> None:
        queue, write, left = self._queue, self.writer.write, self.SLICE
        with self._lock:
            while queue and self.error is None:
                connection, t_ns, data = queue.popleft()
                try:
                    write(connection, t_ns, data)
                except Exception as exc:     # (OSError of a full disk, among others)
                    self._keep(exc)
                left -= 1
                if not left and pace > 0.0:  # the GIL to a cycle thread that woke meanwhile
                    time.sleep(pace)
                    left = self.SLICE
            if self.error is None:
                try:
                    self.writer.flush_due()
                except Exception as exc:
                    self._keep(exc)

    def _run(self) -> None:
        while not self._stop.wait(self.period):
            self._drain(self.pace)

    def close(self) -> None:
        """Write what is queued, then close the bag (idempotent); BagError if the bag cannot be closed
        (:meth:`BagWriter.close`)."""
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join()
        self._drain()
        self.dropped += len(self._queue)
        self._queue.clear()
        with self._lock:
            try:
                self.writer.close()
            except BagError as exc:
                self._keep(exc)
                raise


def _retag(metadata: str) -> str:
    """rosbag2 metadata text with ``ros_distro`` set to :data:`ROS_DISTRO`."""
    return metadata.replace(_ROSBAGS_DISTRO, f"ros_distro: {ROS_DISTRO}")
