"""MCAP files record by record (the MCAP specification, version 0): the strict linear scan that
``rdja-bag reindex`` salvages a bag with, and the Metadata record this project writes itself.

:class:`McapScan` reads a file from its leading magic to its footer, or to where the file ends. Every
record must fit its declared length and parse exactly (chunks: their decompressed size, CRC when one is
given, and only Schema, Channel and Message records inside; a message of a channel not yet defined is
damage). A record cut by the end of the file is what a killed writer leaves: the scan stops before it and
says so (:attr:`McapScan.cut`); anything else that does not parse raises :class:`BagError` naming the
offset, so a file damaged in the middle is never taken for a short one.
"""

from __future__ import annotations

import mmap
import struct
import zlib
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path

from rdja_msgs_py.bags.reading import BagError

__all__ = ["MAGIC", "Attachment", "Channel", "Cut", "McapScan", "Message", "Metadata", "Schema",
           "looks_complete", "metadata_record"]

MAGIC = b"\x89MCAP0\r\n"
HEADER, FOOTER, SCHEMA, CHANNEL, MESSAGE, CHUNK, MESSAGE_INDEX, CHUNK_INDEX = range(1, 9)
ATTACHMENT, ATTACHMENT_INDEX, STATISTICS, METADATA, METADATA_INDEX, SUMMARY_OFFSET, DATA_END = range(9, 16)
_NAMES = {HEADER: "Header", FOOTER: "Footer", SCHEMA: "Schema", CHANNEL: "Channel", MESSAGE: "Message",
          CHUNK: "Chunk", MESSAGE_INDEX: "MessageIndex", CHUNK_INDEX: "ChunkIndex", ATTACHMENT: "Attachment",
          ATTACHMENT_INDEX: "AttachmentIndex", STATISTICS: "Statistics", METADATA: "Metadata",
          METADATA_INDEX: "MetadataIndex", SUMMARY_OFFSET: "SummaryOffset", DATA_END: "DataEnd"}
_PRIVATE = 0x80                       # opcodes from here on are private records: skipped, as the spec says
_MAX_RECORD = 2**32                   # a record this long (4 GiB) is no record of a bag writer: damage
_FOOTER_SIZE = 1 + 8 + 8 + 8 + 4      # opcode, length, summary start, summary offset start, summary crc
_COMPRESSIONS = ("", "zstd", "lz4")


@dataclass(frozen=True)
class Schema:
    id: int
    name: str
    encoding: str
    data: bytes


@dataclass(frozen=True)
class Channel:
    id: int
    schema_id: int
    topic: str
    message_encoding: str
    metadata: dict[str, str]


@dataclass(frozen=True)
class Message:
    channel_id: int
    sequence: int
    log_time: int       # ns
    publish_time: int   # ns
    data: bytes


@dataclass(frozen=True)
class Metadata:
    name: str
    metadata: dict[str, str]


@dataclass(frozen=True)
class Attachment:
    log_time: int
    create_time: int
    name: str
    media_type: str
    data: bytes


Record = Schema | Channel | Message | Metadata | Attachment
_Buffer = bytes | mmap.mmap           # (slices of both are bytes)


@dataclass(frozen=True)
class Cut:
    """A record the end of the file cut off: what a writer killed while writing it leaves."""

    offset: int         # where the record starts, bytes
    kind: str           # its record type ("Chunk", "MessageIndex", ...; "record header" if even that is cut)
    size: int           # bytes of it in the file (dropped)
    messages: int = 0   # complete messages in a cut uncompressed chunk (lost with it)


class _DamageError(Exception):
    """A record that does not parse (caught and re-raised as BagError with the file and offset)."""


class _Cursor:
    """Little-endian fields of one record's bytes, each checked against the record's end."""

    def __init__(self, buf: _Buffer, start: int, end: int) -> None:
        self.buf, self.pos, self.end = buf, start, end

    def take(self, n: int, what: str) -> bytes:
        if n < 0 or self.pos + n > self.end:
            raise _DamageError(f"{what} runs past the end of its record")
        out = self.buf[self.pos:self.pos + n]
        self.pos += n
        return out

    def u16(self, what: str) -> int:
        return int.from_bytes(self.take(2, what), "little")

    def u32(self, what: str) -> int:
        return int.from_bytes(self.take(4, what), "little")

    def u64(self, what: str) -> int:
        return int.from_bytes(self.take(8, what), "little")

    def string(self, what: str) -> str:
        raw = self.take(self.u32(what), what)
        try:
            return str(raw, "utf8")
        except UnicodeDecodeError:
            raise _DamageError(f"{what} is not UTF-8") from None

    def mapping(self, what: str) -> dict[str, str]:
        size = self.u32(what)
        inner = _Cursor(self.buf, self.pos, self.pos + size)
        self.take(size, what)
        out = {}
        while inner.pos < inner.end:
            key = inner.string(what)
            out[key] = inner.string(what)
        return out

    def done(self, what: str) -> None:
        if self.pos != self.end:
            raise _DamageError(f"{what} has {self.end - self.pos} bytes more than its fields")


def _string(text: str) -> bytes:
    raw = text.encode()
    return struct.pack("<I", len(raw)) + raw


def metadata_record(name: str, entries: Mapping[str, str]) -> bytes:
    """A Metadata record (opcode 0x0C): ``name`` and string-to-string ``entries``."""
    pairs = b"".join(_string(k) + _string(v) for k, v in entries.items())
    body = _string(name) + struct.pack("<I", len(pairs)) + pairs
    return struct.pack("<BQ", METADATA, len(body)) + body


def looks_complete(path: Path) -> bool:
    """The file ends with a Footer record and the closing magic (a writer that closed it)."""
    try:
        with path.open("rb") as f:
            size = f.seek(0, 2)
            if size < len(MAGIC) * 2 + _FOOTER_SIZE:
                return False
            f.seek(size - _FOOTER_SIZE - len(MAGIC))
            tail = f.read()
    except OSError:
        return False
    return tail[-len(MAGIC):] == MAGIC and tail[:9] == struct.pack("<BQ", FOOTER, _FOOTER_SIZE - 9)


@dataclass
class McapScan:
    """One MCAP file read strictly from start to end (see the module). Iterate :meth:`records`; then
    :attr:`complete`, :attr:`cut`, :attr:`chunks` and :attr:`profile`/:attr:`library` describe it."""

    path: Path
    profile: str = ""
    library: str = ""
    chunks: int = 0                   # complete chunks read
    compressions: set[str] = field(default_factory=set)
    data_end: bool = False            # the DataEnd record was read: the data section is whole
    complete: bool = False            # and the footer and closing magic
    cut: Cut | None = None
    _schemas: set[int] = field(default_factory=set)
    _channels: set[int] = field(default_factory=set)

    def records(self) -> Iterator[Record]:
        """Schema, Channel, Message, Metadata and Attachment records in file order (a chunk's once all of
        it parsed). BagError if the file is not an MCAP file or is damaged before its end."""
        try:
            with self.path.open("rb") as f:
                size = f.seek(0, 2)
                if size == 0:
                    raise BagError(f"{self.path}: an empty file, not an MCAP file")
                with mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ) as mm:
                    yield from self._file(mm, size)
        except OSError as exc:
            raise BagError(f"{self.path}: cannot read: {exc.strerror or exc}") from None

    def _file(self, buf: _Buffer, size: int) -> Iterator[Record]:
        if buf[:len(MAGIC)] != MAGIC:
            raise BagError(f"{self.path}: not an MCAP file (no MCAP magic at its start)")
        pos = len(MAGIC)
        first = True
        while pos < size:
            if size - pos < 9:
                if first:
                    raise BagError(f"{self.path}: the file ends before its Header record: nothing to salvage")
                self._cut(buf, pos, size, buf[pos])
                return
            op, length = struct.unpack_from("<BQ", buf, pos)
            end = pos + 9 + length
            if op == 0 and not any(buf[pos:size]):
                self.cut = Cut(pos, "zeros", size - pos)     # a file system's zero-filled tail
                return
            if op not in _NAMES and op < _PRIVATE:
                raise BagError(f"{self.path}: damaged at byte {pos}: 0x{op:02x} is no MCAP record")
            if length >= _MAX_RECORD:
                raise BagError(f"{self.path}: damaged at byte {pos}: a {_NAMES.get(op, 'private')} record of "
                               f"{length} bytes")
            if end > size:
                if first:
                    raise BagError(f"{self.path}: the file ends inside its Header record: nothing to salvage")
                self._cut(buf, pos, size, op)
                return
            try:
                if first:
                    if op != HEADER:
                        raise _DamageError("the first record is not a Header")
                    rec = _Cursor(buf, pos + 9, end)
                    self.profile, self.library = rec.string("profile"), rec.string("library")
                    first = False
                elif op == FOOTER:
                    rest = buf[end:size]
                    if rest == MAGIC:
                        self.complete = True
                    elif len(rest) < len(MAGIC) and MAGIC.startswith(rest):
                        self.cut = Cut(end, "closing magic", len(rest))
                    else:
                        raise _DamageError("the Footer is not followed by the closing magic at the end of the file")
                    return
                elif op == DATA_END:
                    self.data_end = True
                elif not self.data_end:
                    yield from self._data(buf, pos, op, end)
                # (after DataEnd: the summary, derived from the data section and rebuilt from it)
            except _DamageError as exc:
                raise BagError(f"{self.path}: damaged at byte {pos} ({_NAMES.get(op, 'private')} record): "
                               f"{exc}") from None
            pos = end

    def _data(self, buf: _Buffer, pos: int, op: int, end: int) -> Iterator[Record]:
        rec = _Cursor(buf, pos + 9, end)
        if op == CHUNK:
            records = list(self._chunk(rec))
            self.chunks += 1
            yield from records
        elif op in (SCHEMA, CHANNEL, MESSAGE):
            yield self._plain(op, rec)
        elif op == METADATA:
            name = rec.string("name")
            meta = rec.mapping("metadata")
            rec.done("the Metadata record")
            yield Metadata(name, meta)
        elif op == ATTACHMENT:
            log_time, create_time = rec.u64("log time"), rec.u64("create time")
            name, media = rec.string("name"), rec.string("media type")
            data = rec.take(rec.u64("data length"), "data")
            rec.u32("crc")
            rec.done("the Attachment record")
            yield Attachment(log_time, create_time, name, media, data)
        elif op == HEADER:
            raise _DamageError("a second Header")
        # MessageIndex (rebuilt), index records and private records: nothing to keep

    def _plain(self, op: int, rec: _Cursor) -> Record:
        """A Schema, Channel or Message record (in a chunk or not)."""
        out: Record
        if op == SCHEMA:
            sid = rec.u16("schema id")
            name, encoding = rec.string("name"), rec.string("encoding")
            out = Schema(sid, name, encoding, rec.take(rec.u32("data length"), "schema data"))
            self._schemas.add(sid)
        elif op == CHANNEL:
            cid, sid = rec.u16("channel id"), rec.u16("schema id")
            topic, encoding = rec.string("topic"), rec.string("message encoding")
            if sid and sid not in self._schemas:
                raise _DamageError(f"channel {cid} ({topic}) names schema {sid}, which no earlier record defines")
            out = Channel(cid, sid, topic, encoding, rec.mapping("metadata"))
            self._channels.add(cid)
        else:
            cid, seq = rec.u16("channel id"), rec.u32("sequence")
            log_time, publish_time = rec.u64("log time"), rec.u64("publish time")
            if cid not in self._channels:
                raise _DamageError(f"a message of channel {cid}, which no earlier record defines")
            out = Message(cid, seq, log_time, publish_time, rec.take(rec.end - rec.pos, "data"))
        rec.done(f"the {_NAMES[op]} record")
        return out

    def _chunk(self, rec: _Cursor) -> Iterator[Record]:
        start, end_time, size, crc = rec.u64("start"), rec.u64("end"), rec.u64("size"), rec.u32("crc")
        compression = rec.string("compression")
        data = rec.take(rec.u64("records length"), "records")
        rec.done("the Chunk record")
        if compression not in _COMPRESSIONS:
            raise _DamageError(f"unknown compression {compression!r}")
        self.compressions.add(compression)
        raw = _decompress(compression, data)
        if len(raw) != size:
            raise _DamageError(f"its records are {len(raw)} bytes, the chunk says {size}")
        if crc and zlib.crc32(raw) != crc:
            raise _DamageError("its records do not match its CRC")
        inner = 0
        while inner < size:
            if size - inner < 9:
                raise _DamageError("a record header cut by the chunk's end")
            op, length = struct.unpack_from("<BQ", raw, inner)
            stop = inner + 9 + length
            if stop > size:
                raise _DamageError(f"a record of {length} bytes runs past the chunk's end")
            if op in (SCHEMA, CHANNEL, MESSAGE):
                message = self._plain(op, _Cursor(raw, inner + 9, stop))
                if isinstance(message, Message) and not start <= message.log_time <= end_time:
                    raise _DamageError(f"a message at {message.log_time} ns outside the chunk's times")
                yield message
            elif op < _PRIVATE:
                raise _DamageError(f"a {_NAMES.get(op, f'0x{op:02x}')} record inside a chunk")
            inner = stop

    def _cut(self, buf: _Buffer, pos: int, size: int, op: int) -> None:
        """The record at ``pos`` runs past the end of the file: a cut if what is there is consistent."""
        kind = _NAMES.get(op, "record")
        messages = 0
        if op == CHUNK and size - pos >= 9 + 32:
            _start, _end, raw_size, _crc, clen = struct.unpack_from("<QQQII", buf, pos + 9)
            length = struct.unpack_from("<Q", buf, pos + 1)[0]
            head = 32 + clen + 8            # the fields before the records
            if size - pos >= 9 + head:
                compression = buf[pos + 41:pos + 41 + clen]
                records = struct.unpack_from("<Q", buf, pos + 41 + clen)[0]
                if (compression.decode(errors="replace") not in _COMPRESSIONS or records != length - head
                        or (not compression and records != raw_size)):
                    raise BagError(f"{self.path}: damaged at byte {pos}: a Chunk cut by the end of the file "
                                   "whose header does not hold together")
                if not compression:
                    messages = _whole_messages(buf, pos + 9 + head, size)
        self.cut = Cut(pos, kind, size - pos, messages)


def _whole_messages(buf: _Buffer, pos: int, size: int) -> int:
    """Message records complete before ``size`` in the records of an uncompressed chunk from ``pos``."""
    n = 0
    while size - pos >= 9:
        op, length = struct.unpack_from("<BQ", buf, pos)
        if pos + 9 + length > size:
            break
        n += op == MESSAGE
        pos += 9 + length
    return n


def _decompress(compression: str, data: bytes) -> bytes:
    try:
        if compression == "zstd":
            from backports import zstd  # rosbags' own dependency (the zstd of Python 3.14)

            return zstd.decompress(data)
        if compression == "lz4":
            import lz4.frame  # type: ignore[import-untyped]

            return bytes(lz4.frame.decompress(data))
    except Exception as exc:  # each library raises its own kind on bad bytes
        raise _DamageError(f"its {compression} data does not decompress: {exc}") from None
    return data
