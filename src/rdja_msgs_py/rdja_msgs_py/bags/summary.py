"""Summaries of rosbag2 bags (what ``rdja-bag info`` prints): topics, counts, duration, storage, parameters.

Reading goes through :func:`rdja_msgs_py.bags.reading.open_bag`, so every bad bag raises the one
:class:`~rdja_msgs_py.bags.reading.BagError`.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import yaml
from rosbags.interfaces import ConnectionExtRosbag2, Qos

from rdja_msgs_py.bags.parameters import RECORDER_KEY, RecordedParameters, decode_parameters
from rdja_msgs_py.bags.reading import BagError, custom_data, open_bag

__all__ = ["BagSummary", "TopicSummary", "summarize"]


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
