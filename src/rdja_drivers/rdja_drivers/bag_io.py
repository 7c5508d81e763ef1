"""rosbag2 bags of rdja topics: writing them as rosbag2 Jazzy does, and summarising them.

A bag written here is a rosbag2 directory with ``metadata.yaml`` (version 9) and one MCAP file (the
rosbag2 default storage), written with rosbags: every topic's connection carries the message definition
and RIHS01 type hash of the ROS 2 Jazzy typestore and the QoS profiles its publishers offered, and the
messages are the CDR bytes exactly as rclpy serialised them. ``ros2 bag info`` / ``ros2 bag play`` read
it. Recorded controller parameters go into the metadata's ``custom_data``
(:mod:`rdja_control.validation.bagdata` describes the keys).

Reading goes through :func:`rdja_control.validation.bagdata.open_bag`, so every bad bag raises the one
:class:`~rdja_control.validation.bagdata.BagError`.
"""

from __future__ import annotations

import importlib
import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from types import TracebackType
from typing import Any

import yaml
from rosbags.interfaces import (
    Connection,
    ConnectionExtRosbag2,
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)
from rosbags.rosbag2 import StoragePlugin, Writer, WriterError

from rdja_control.validation.bagdata import (
    RECORDER_KEY,
    BagError,
    RecordedParameters,
    custom_data,
    decode_parameters,
    open_bag,
)
from rdja_msgs_py.typestore import jazzy_typestore

__all__ = [
    "BagError",
    "BagSummary",
    "BagWriter",
    "TopicSummary",
    "message_class",
    "qos_from_rclpy",
    "qos_to_rclpy",
    "summarize",
]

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


class BagWriter:
    """A new rosbag2 bag (MCAP, metadata version 9) of CDR messages; use as a context manager.

    ``path`` must not exist. On leaving the context the bag is closed (index, summary and
    ``metadata.yaml`` written), also after an exception in the caller, so what was recorded stays readable.
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        if self.path.exists():
            raise BagError(f"{self.path} exists already; rosbag2 bags are never overwritten")
        self._writer = Writer(self.path, version=9, storage_plugin=StoragePlugin.MCAP)
        self._open = False
        self._topics: dict[str, Connection] = {}
        self.count = 0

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
        """One message: receive time t_ns (ns) and its CDR bytes."""
        self._writer.write(connection, int(t_ns), data)
        self.count += 1

    def set_custom_data(self, entries: Mapping[str, str]) -> None:
        """Entries of the metadata's ``custom_data`` (string to string)."""
        for key, value in entries.items():
            self._writer.set_custom_data(str(key), str(value))

    def close(self) -> None:
        if self._open:
            self._open = False
            self._writer.close()


@dataclass(frozen=True)
class TopicSummary:
    """One topic of a bag."""

    name: str
    msgtype: str
    count: int
    type_hash: str
    offered_qos: tuple[Qos, ...]


@dataclass(frozen=True)
class BagSummary:
    """What ``rdja-bag info`` shows."""

    path: Path
    storage: str
    files: tuple[str, ...]
    size: int               # bytes
    ros_distro: str
    message_count: int
    start_ns: int
    end_ns: int             # the last message's time, ns
    topics: tuple[TopicSummary, ...]
    parameters: RecordedParameters
    recorded_by: str

    @property
    def duration(self) -> float:
        """Seconds from the first to the last message."""
        return max(0, self.end_ns - self.start_ns) * 1e-9 if self.message_count else 0.0

    def to_dict(self) -> dict[str, Any]:
        return {
            "path": str(self.path), "storage": self.storage, "files": list(self.files), "size": self.size,
            "ros_distro": self.ros_distro, "messages": self.message_count, "duration": self.duration,
            "start_ns": self.start_ns, "end_ns": self.end_ns,
            "topics": [{"name": t.name, "type": t.msgtype, "count": t.count, "type_hash": t.type_hash}
                       for t in self.topics],
            "parameters": self.parameters.nodes,
            "parameter_changes": [[c.t_ns, c.node, c.name, c.value] for c in self.parameters.changes],
            "recorded_by": self.recorded_by,
        }

    def text(self) -> str:
        def stamp(ns: int) -> str:
            return f"{datetime.fromtimestamp(ns * 1e-9, tz=UTC).isoformat(timespec='milliseconds')} ({ns})"

        lines = [
            f"Files:             {', '.join(self.files)}",
            f"Bag size:          {_size(self.size)}",
            f"Storage id:        {self.storage}",
            f"ROS Distro:        {self.ros_distro}",
            f"Duration:          {self.duration:.9f}s",
        ]
        if self.message_count:
            lines += [f"Start:             {stamp(self.start_ns)}", f"End:               {stamp(self.end_ns)}"]
        lines.append(f"Messages:          {self.message_count}")
        width = max((len(t.name) for t in self.topics), default=0)
        tw = max((len(t.msgtype) for t in self.topics), default=0)
        for i, t in enumerate(self.topics):
            head = "Topic information: " if i == 0 else " " * 19
            lines.append(f"{head}Topic: {t.name:{width}s} | Type: {t.msgtype:{tw}s} | Count: {t.count} | "
                         "Serialization Format: cdr")
        if not self.topics:
            lines.append("Topic information: (none)")
        if self.recorded_by:
            lines.append(f"Recorded by:       {self.recorded_by}")
        if self.parameters.nodes:
            lines.append("Parameters:")
            for node in sorted(self.parameters.nodes):
                values = self.parameters.nodes[node]
                lines.append(f"  {node}:")
                lines.extend(f"    {k}: {json.dumps(values[k])}" for k in sorted(values))
        for c in self.parameters.changes:
            rel = (c.t_ns - self.start_ns) * 1e-9
            lines.append(f"Parameter change:  {c.node} {c.name} = {json.dumps(c.value)} at {rel:+.3f} s")
        return "\n".join(lines)


def _size(n: int) -> str:
    x = float(n)
    for unit in ("B", "KiB", "MiB", "GiB"):
        if x < 1024.0 or unit == "GiB":
            return f"{x:.1f} {unit}" if unit != "B" else f"{n} B"
        x /= 1024.0
    return f"{n} B"


def _storage_files(path: Path) -> tuple[str, tuple[str, ...], int]:
    if path.is_dir():
        try:
            info = yaml.safe_load((path / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
            storage = str(info.get("storage_identifier", ""))
            files = tuple(str(f) for f in info.get("relative_file_paths", []))
        except (OSError, yaml.YAMLError, KeyError, TypeError, AttributeError) as exc:
            raise BagError(f"{path}: unreadable metadata.yaml: {exc}") from None
        size = sum(f.stat().st_size for f in path.iterdir() if f.is_file())
        return storage, files, size
    suffix = path.suffix.lstrip(".")
    return {"db3": "sqlite3"}.get(suffix, suffix), (path.name,), path.stat().st_size


def summarize(path: str | Path) -> BagSummary:
    """Topics, types, counts, duration and recorded parameters of a bag (its storage is opened, so a
    truncated or unreadable file is reported here)."""
    p = Path(path)
    with open_bag(p) as reader:
        storage, files, size = _storage_files(p)
        custom = custom_data(reader)
        topics: dict[str, TopicSummary] = {}
        for c in reader.connections:
            prev = topics.get(c.topic)
            qos = tuple(c.ext.offered_qos_profiles) if isinstance(c.ext, ConnectionExtRosbag2) else ()
            count = c.msgcount + (prev.count if prev else 0)
            topics[c.topic] = TopicSummary(name=c.topic, msgtype=c.msgtype, count=count, type_hash=c.digest,
                                           offered_qos=qos)
        count = int(reader.message_count)
        start = int(reader.start_time) if count else 0
        end = int(reader.end_time) - 1 if count else 0
        distro = reader.ros_distro or ""
    return BagSummary(path=p, storage=storage, files=files, size=size, ros_distro=distro, message_count=count,
                      start_ns=start, end_ns=end, topics=tuple(sorted(topics.values(), key=lambda t: t.name)),
                      parameters=decode_parameters(custom, str(p)), recorded_by=custom.get(RECORDER_KEY, ""))
