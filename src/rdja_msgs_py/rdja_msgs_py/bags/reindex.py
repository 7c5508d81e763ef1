"""``rdja-bag reindex``: a bag whose writer never closed it (SIGKILL, a crash, a full disk) made readable
again, as ``ros2 bag reindex`` does.

A killed writer leaves its MCAP file without the summary section, the chunk indexes and the footer, and
the bag without ``metadata.yaml``; the chunks it had written are whole. :func:`reindex` reads each MCAP
file of the bag strictly (:class:`~rdja_msgs_py.bags.mcapfile.McapScan`), writes the file anew with the
``mcap`` library (every schema, channel, message, attachment and metadata record in its order, each message
with its bytes, times and sequence, the summary, indexes and footer), and ``metadata.yaml`` from what the
files hold: the message counts, the topics with their types, offered QoS profiles and serialization
format, the start time and duration, and the ``custom_data`` the writer kept in the file (the rosbag2
metadata record of a closed file, else the recorder's :data:`~rdja_msgs_py.bags.writing.CUSTOM_DATA_RECORD`
with the parameter changes taken again from the recorded ``/parameter_events``).

A record cut by the end of a file (the chunk being written when the writer died) is dropped and counted
in the report. Anything else that does not parse is an error (:class:`BagError`) and changes nothing:
every file is written to a temporary file beside it and renamed over the original only once all of them
were written. A complete bag is left as it is (only a missing or inconsistent ``metadata.yaml`` is
written), so reindexing twice changes nothing the second time.
"""

from __future__ import annotations

import json
import os
import re
from collections.abc import Iterable, Mapping
from contextlib import suppress
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import IO, Any

import yaml
from mcap.writer import CompressionType
from mcap.writer import Writer as McapWriter
from rosbags.rosbag2.metadata import dump_qos_v9, parse_qos

from rdja_msgs_py.bags.events import PARAMETER_EVENTS, decode_parameter_event
from rdja_msgs_py.bags.mcapfile import Attachment, Channel, Cut, McapScan, Message, Metadata, Schema, looks_complete
from rdja_msgs_py.bags.parameters import CHANGES_KEY, PARAMETERS_KEY, ParameterChange
from rdja_msgs_py.bags.reading import BagError, describe_error
from rdja_msgs_py.bags.writing import CUSTOM_DATA_RECORD, ROS_DISTRO
from rdja_msgs_py.typestore import jazzy_typestore

__all__ = ["FileResult", "ReindexReport", "reindex"]

_METADATA = "metadata.yaml"
_ROSBAG2 = "rosbag2"           # the metadata record rosbag2 and rosbags keep the bag's metadata in
_INFO = "rosbag2_bagfile_information"
_NEVER = 2**63 - 1             # rosbag2's start time of a bag without messages
_COMPRESSION = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4}


@dataclass
class _Census:
    """What one MCAP file holds, record by record."""

    schemas: dict[int, Schema] = field(default_factory=dict)
    channels: dict[int, Channel] = field(default_factory=dict)
    counts: dict[int, int] = field(default_factory=dict)
    start: int = _NEVER
    end: int = 0
    messages: int = 0
    embedded: dict[str, Any] | None = None       # the file's own rosbag2 metadata (a closed file)
    kept: dict[str, str] = field(default_factory=dict)   # the recorder's custom_data record
    events: list[tuple[int, bytes]] = field(default_factory=list)   # /parameter_events (receive ns, CDR)

    def add(self, record: Schema | Channel | Message | Metadata | Attachment) -> None:
        if isinstance(record, Message):
            self.messages += 1
            self.counts[record.channel_id] = self.counts.get(record.channel_id, 0) + 1
            self.start = min(self.start, record.log_time)
            self.end = max(self.end, record.log_time)
            if self.channels[record.channel_id].topic == PARAMETER_EVENTS:
                self.events.append((record.log_time, record.data))
        elif isinstance(record, Schema):
            self.schemas[record.id] = record
        elif isinstance(record, Channel):
            self.channels.setdefault(record.id, record)
            self.counts.setdefault(record.id, 0)
        elif isinstance(record, Metadata) and record.name == _ROSBAG2:
            with suppress(yaml.YAMLError, AttributeError):
                info = yaml.safe_load(record.metadata.get("serialized_metadata", ""))
                self.embedded = info if isinstance(info, dict) else None
        elif isinstance(record, Metadata) and record.name == CUSTOM_DATA_RECORD:
            self.kept = dict(record.metadata)

    def msgtype(self, channel: Channel) -> str:
        schema = self.schemas.get(channel.schema_id)
        return schema.name if schema is not None else ""


@dataclass(frozen=True)
class FileResult:
    """What reindex did to one MCAP file."""

    name: str
    messages: int
    chunks: int
    rewritten: bool           # written anew (False: it was complete, left as it was)
    cut: Cut | None           # the record the end of the file cut off, dropped
    summary_only: bool        # the data section was whole: only the summary was missing

    def text(self) -> str:
        head = f"{self.name}: {self.messages} messages in {self.chunks} chunk{'' if self.chunks == 1 else 's'}"
        if not self.rewritten:
            return f"{head}: complete, left as it was"
        what = "the summary was missing" if self.summary_only else "no summary, index or footer"
        out = f"{head}: {what}; written anew with them"
        if self.cut is not None and self.cut.kind != "zeros":
            lost = f", {self.cut.messages} whole messages in it" if self.cut.messages else ""
            out += (f"; dropped a {self.cut.kind} cut by the end of the file at byte {self.cut.offset} "
                    f"({self.cut.size} bytes{lost})")
        elif self.cut is not None:
            out += f"; dropped {self.cut.size} zero bytes at its end"
        return out


@dataclass(frozen=True)
class ReindexReport:
    """What :func:`reindex` found and wrote."""

    path: Path
    files: tuple[FileResult, ...]
    metadata_written: bool
    message_count: int
    topics: int
    start_ns: int
    duration_ns: int
    custom_data: tuple[str, ...]    # keys of the custom_data written (restored from the files)

    @property
    def changed(self) -> bool:
        return self.metadata_written or any(f.rewritten for f in self.files)

    def to_dict(self) -> dict[str, Any]:
        return {"path": str(self.path), "changed": self.changed, "metadata_written": self.metadata_written,
                "messages": self.message_count, "topics": self.topics, "start_ns": self.start_ns,
                "duration": self.duration_ns * 1e-9, "custom_data": list(self.custom_data),
                "files": [{"name": f.name, "messages": f.messages, "chunks": f.chunks, "rewritten": f.rewritten,
                           "dropped": None if f.cut is None else {"offset": f.cut.offset, "record": f.cut.kind,
                                                                  "bytes": f.cut.size,
                                                                  "messages": f.cut.messages}}
                          for f in self.files]}

    def text(self) -> str:
        lines = [f.text() for f in self.files]
        if self.metadata_written:
            start = (datetime.fromtimestamp(self.start_ns * 1e-9, tz=UTC).isoformat(timespec="milliseconds")
                     if self.message_count else "-")
            kept = f"; custom_data restored: {', '.join(self.custom_data)}" if self.custom_data else ""
            lines.append(f"{_METADATA}: written: {self.topics} topics, {self.message_count} messages, "
                         f"{self.duration_ns * 1e-9:.3f} s from {start}{kept}")
        elif self.path.is_dir():
            lines.append(f"{_METADATA}: consistent with the files, left as it was")
        lines.append(f"{self.path}: " + ("reindexed" if self.changed else "complete, nothing to do"))
        return "\n".join(lines)


def _natural(path: Path) -> list[Any]:
    """bag_2.mcap before bag_10.mcap."""
    return [int(t) if t.isdigit() else t for t in re.split(r"(\d+)", path.name)]


def _mcap_files(path: Path) -> list[Path]:
    if not path.exists():
        raise BagError(f"{path}: no such bag")
    if path.is_file():
        return [path]
    files = sorted(path.glob("*.mcap"), key=_natural)
    if not files:
        found = "a sqlite3 bag: rdja-bag reindex rebuilds MCAP bags" if any(path.glob("*.db3")) else \
            "no .mcap file in it"
        raise BagError(f"{path}: not a rosbag2 MCAP bag ({found})")
    return files


def _old_metadata(path: Path) -> dict[str, Any] | None:
    try:
        info = yaml.safe_load((path / _METADATA).read_text(encoding="utf8"))[_INFO]
    except (OSError, yaml.YAMLError, TypeError, KeyError):
        return None
    return info if isinstance(info, dict) else None


def reindex(path: str | Path) -> ReindexReport:
    """Make the bag at ``path`` (a rosbag2 directory or a bare ``.mcap`` file) readable (module docstring)."""
    bag = Path(path)
    files = _mcap_files(bag)
    censuses: list[_Census] = []
    results: list[FileResult] = []
    written: list[tuple[Path, Path]] = []       # (temporary file, the file it replaces)
    try:
        for f in files:
            census, result, tmp = _file(f)
            censuses.append(census)
            results.append(result)
            if tmp is not None:
                written.append((tmp, f))
        info = _bag_info(files, censuses) if bag.is_dir() else None
        old = _old_metadata(bag) if bag.is_dir() else None
        meta_tmp = None
        if info is not None and (written or not _consistent(old, info)):
            meta_tmp = bag / f".{_METADATA}.reindex"
            _write_durably(meta_tmp, yaml.safe_dump({_INFO: info}, default_flow_style=False, sort_keys=False))
    except BaseException:
        for tmp, _ in written:
            tmp.unlink(missing_ok=True)
        raise
    for tmp, f in written:
        os.replace(tmp, f)
    if meta_tmp is not None:
        os.replace(meta_tmp, bag / _METADATA)
    if written or meta_tmp is not None:
        _sync_dir(bag if bag.is_dir() else bag.parent)
    total = sum(c.messages for c in censuses)
    start = min((c.start for c in censuses), default=_NEVER)
    end = max((c.end for c in censuses), default=0)
    custom = info.get("custom_data") if info is not None else None
    return ReindexReport(path=bag, files=tuple(results), metadata_written=meta_tmp is not None, message_count=total,
                         topics=len({ch.topic for c in censuses for ch in c.channels.values()}), start_ns=start,
                         duration_ns=max(0, end - start) if total else 0,
                         custom_data=tuple(sorted(custom)) if isinstance(custom, dict) else ())


def _file(path: Path) -> tuple[_Census, FileResult, Path | None]:
    """One MCAP file read (and written anew into a temporary file, unless it is complete)."""
    census = _Census()
    scan = McapScan(path)
    if looks_complete(path):
        for record in scan.records():
            census.add(record)
        if scan.complete:
            return census, FileResult(path.name, census.messages, scan.chunks, False, None, False), None
        census = _Census()
        scan = McapScan(path)
    tmp = path.with_name(f".{path.name}.reindex")
    try:
        with tmp.open("wb") as out:
            _rewrite(scan, census, out)
            out.flush()
            os.fsync(out.fileno())
    except BaseException as exc:
        tmp.unlink(missing_ok=True)
        if isinstance(exc, OSError):
            raise BagError(f"{tmp}: cannot write: {describe_error(exc)}") from None
        raise
    summary_only = scan.data_end and (scan.cut is None or scan.cut.kind not in ("Chunk", "Message"))
    return census, FileResult(path.name, census.messages, scan.chunks, True, scan.cut, summary_only), tmp


def _rewrite(scan: McapScan, census: _Census, out: IO[bytes]) -> None:
    """Every record of ``scan`` into a new MCAP file on ``out``, then its rosbag2 metadata and summary."""
    writer: McapWriter | None = None
    schema_ids: dict[int, int] = {0: 0}
    channel_ids: dict[int, int] = {}
    for record in scan.records():
        census.add(record)
        if writer is None:      # the first record: the header (and the compression of the first chunk) known
            writer = McapWriter(out, compression=_COMPRESSION.get(next(iter(scan.compressions), ""),
                                                                  CompressionType.NONE))
            writer.start(profile=scan.profile, library=f"{scan.library}; rdja-bag reindex".lstrip("; "))
        _copy(writer, record, schema_ids, channel_ids)
    if writer is None:
        writer = McapWriter(out, compression=CompressionType.NONE)
        writer.start(profile=scan.profile, library=f"{scan.library}; rdja-bag reindex".lstrip("; "))
    info = _info([(scan.path.name, census)], [census])
    writer.add_metadata(_ROSBAG2, {"serialized_metadata": yaml.safe_dump(info, default_flow_style=False,
                                                                         sort_keys=False)})
    writer.finish()


def _copy(writer: McapWriter, record: Schema | Channel | Message | Metadata | Attachment,
          schema_ids: dict[int, int], channel_ids: dict[int, int]) -> None:
    if isinstance(record, Message):
        writer.add_message(channel_ids[record.channel_id], record.log_time, record.data, record.publish_time,
                           record.sequence)
    elif isinstance(record, Schema):
        if record.id not in schema_ids:
            schema_ids[record.id] = writer.register_schema(record.name, record.encoding, record.data)
    elif isinstance(record, Channel):
        if record.id not in channel_ids:
            channel_ids[record.id] = writer.register_channel(record.topic, record.message_encoding,
                                                             schema_ids[record.schema_id], record.metadata)
    elif isinstance(record, Metadata):
        if record.name != _ROSBAG2:       # (written anew at the end)
            writer.add_metadata(record.name, record.metadata)
    else:
        writer.add_attachment(record.create_time, record.log_time, record.name, record.media_type, record.data)


def _type_hash(census: _Census, channel: Channel, embedded: Mapping[str, str]) -> str:
    """The topic's RIHS01 type hash: the file's own metadata, the channel's, else the Jazzy typestore's when
    the schema is its definition of the type."""
    name = census.msgtype(channel)
    if channel.topic in embedded:
        return embedded[channel.topic]
    if channel.metadata.get("topic_type_hash"):
        return channel.metadata["topic_type_hash"]
    store = jazzy_typestore()
    schema = census.schemas.get(channel.schema_id)
    if name in store.fielddefs and schema is not None:
        with suppress(Exception):
            if store.generate_msgdef(name, ros_version=2)[0] == schema.data.decode():
                return str(store.hash_rihs01(name))
    return ""


def _info(files: list[tuple[str, _Census]], censuses: Iterable[_Census]) -> dict[str, Any]:
    """rosbag2's ``rosbag2_bagfile_information`` (metadata version 9) of the files, in rosbags' layout."""
    censuses = list(censuses)
    embedded = next((c.embedded for c in reversed(censuses) if c.embedded), None) or {}
    hashes = {t["topic_metadata"]["name"]: t["topic_metadata"].get("type_description_hash", "")
              for t in embedded.get("topics_with_message_count", []) if isinstance(t, dict)}
    topics: dict[tuple[str, str], dict[str, Any]] = {}
    for census in censuses:
        for cid, channel in census.channels.items():
            key = (channel.topic, census.msgtype(channel))
            entry = topics.setdefault(key, {"topic_metadata": {
                "name": channel.topic, "type": key[1], "serialization_format": channel.message_encoding,
                "offered_qos_profiles": _qos(channel), "type_description_hash": _type_hash(census, channel, hashes)},
                "message_count": 0})
            entry["message_count"] += census.counts.get(cid, 0)
    count = sum(c.messages for c in censuses)
    start = min((c.start for c in censuses), default=_NEVER)
    duration = max(0, max((c.end for c in censuses), default=0) - start)
    return {
        "version": int(embedded.get("version", 9)),
        "storage_identifier": "mcap",
        "relative_file_paths": [name for name, _ in files],
        "duration": {"nanoseconds": duration},
        "starting_time": {"nanoseconds_since_epoch": start},
        "message_count": count,
        "topics_with_message_count": list(topics.values()),
        "compression_format": "",
        "compression_mode": "",
        "files": [{"path": name, "starting_time": {"nanoseconds_since_epoch": c.start},
                   "duration": {"nanoseconds": max(0, c.end - c.start)}, "message_count": c.messages}
                  for name, c in files],
        "custom_data": _custom_data(censuses, embedded),
        "ros_distro": str(embedded.get("ros_distro") or ROS_DISTRO),
    }


def _bag_info(files: list[Path], censuses: list[_Census]) -> dict[str, Any]:
    return _info([(f.name, c) for f, c in zip(files, censuses, strict=True)], censuses)


def _qos(channel: Channel) -> list[Any]:
    try:
        return list(dump_qos_v9(parse_qos(channel.metadata.get("offered_qos_profiles", ""))))
    except Exception:  # rosbags raises ReaderError, KeyError ... on profiles it cannot read: none then
        return []


def _custom_data(censuses: list[_Census], embedded: Mapping[str, Any]) -> dict[str, str] | None:
    """The custom_data of a closed file, else the recorder's record with the parameter changes the recorded
    ``/parameter_events`` announced after it (the recorder keeps those of the nodes whose parameters it has)."""
    if isinstance(embedded.get("custom_data"), dict):
        return {str(k): str(v) for k, v in embedded["custom_data"].items()}
    kept = next((c.kept for c in reversed(censuses) if c.kept), None)
    if kept is None:
        return None
    out = dict(kept)
    try:
        nodes = set(json.loads(out.get(PARAMETERS_KEY, "{}")))
        changes = [list(c) for c in json.loads(out.get(CHANGES_KEY, "[]"))]
    except (ValueError, TypeError):
        return out
    since = max((int(c[0]) for c in changes), default=-1)
    for census in censuses:
        for t_ns, data in census.events:
            for change in _changes(t_ns, data):
                if change.node in nodes and change.t_ns > since:
                    changes.append([change.t_ns, change.node, change.name, change.value])
    out[CHANGES_KEY] = json.dumps(changes)
    return out


def _changes(t_ns: int, data: bytes) -> list[ParameterChange]:
    try:
        return decode_parameter_event(t_ns, data)
    except BagError:
        return []


def _consistent(old: Mapping[str, Any] | None, info: Mapping[str, Any]) -> bool:
    """``metadata.yaml`` says what the files hold: their names, the message count, each topic's count."""
    if old is None:
        return False
    try:
        counts = {(t["topic_metadata"]["name"], t["topic_metadata"]["type"]): int(t["message_count"])
                  for t in old["topics_with_message_count"]}
        return (list(old["relative_file_paths"]) == info["relative_file_paths"]
                and int(old["message_count"]) == info["message_count"]
                and counts == {(t["topic_metadata"]["name"], t["topic_metadata"]["type"]): t["message_count"]
                               for t in info["topics_with_message_count"]})
    except (KeyError, TypeError, ValueError):
        return False


def _write_durably(path: Path, text: str) -> None:
    try:
        with path.open("w", encoding="utf8") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
    except OSError as exc:
        path.unlink(missing_ok=True)
        raise BagError(f"{path}: cannot write: {describe_error(exc)}") from None


def _sync_dir(path: Path) -> None:
    with suppress(OSError):
        fd = os.open(path, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)
