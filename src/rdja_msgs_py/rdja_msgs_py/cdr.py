"""Where the fields of a serialized JointState or WrenchStamped lie: the one CDR layout parser of the project.

rclpy (``raw=True`` subscriptions) and rosbag2 hand over messages as little-endian CDR: a 4-byte
encapsulation header, then the fields, each aligned to its size counted from byte 4. Building message
objects costs more than the work a 1 kHz sample needs, and the messages of one topic share a layout (frame
id, joint names, array lengths). A :class:`Layout` records, for one message, the byte spans that fix the
structure (encapsulation header, string and sequence lengths, string characters) and where each float64
array lies; any message of the same length whose structural bytes equal those of the layout's reference
has its fields in the same places. Padding bytes are not structural (rclpy leaves them uninitialised).

Users: :func:`rdja_msgs_py.conversions.read_joint_state_cdr` (one message at a time, through a
:class:`LayoutCache`) and ``rdja_control.validation.cdr`` (whole recordings at once, with numpy). Bytes
this module does not read (big-endian, XCDR2, malformed) raise :class:`CdrError`; the callers then hand
them to a full deserialiser, so a result never depends on the path taken.
"""

from __future__ import annotations

import struct
from collections.abc import Callable
from dataclasses import dataclass

__all__ = [
    "JOINT_FIELDS",
    "LE_HEADER",
    "CdrError",
    "Cursor",
    "Layout",
    "LayoutCache",
    "joint_state_layout",
    "wrench_layout",
]

LE_HEADER = b"\x00\x01"          # CDR, little endian
JOINT_FIELDS = ("position", "velocity", "effort")
_U32 = struct.Struct("<I")


class CdrError(ValueError):
    """Bytes that are not a valid CDR message of the expected type, or fields the caller cannot use."""


@dataclass(frozen=True)
class Layout:
    """The layout of one message: structural byte spans, float64 arrays (offset, count), strings."""

    size: int
    fixed: tuple[tuple[int, int], ...]   # [start, end) spans that must equal the reference's
    arrays: dict[str, tuple[int, int]]   # field -> (byte offset, number of float64 values)
    strings: tuple[str, ...]             # frame_id, then the joint names of a JointState
    reference: bytes                     # the structural bytes of the message the layout was read from

    def matches(self, data: bytes) -> bool:
        """Whether ``data`` (of this layout's size) has the same structure."""
        ref = self.reference
        pos = 0
        for a, b in self.fixed:
            n = b - a
            if data[a:b] != ref[pos:pos + n]:
                return False
            pos += n
        return True


class Cursor:
    """Reads little-endian CDR after the 4-byte encapsulation header; alignment counts from byte 4."""

    def __init__(self, data: bytes) -> None:
        if len(data) < 4 or data[:2] != LE_HEADER:
            raise CdrError("not little-endian CDR")
        self.data = data
        self.pos = 4
        self.fixed: list[tuple[int, int]] = [(0, 4)]

    def align(self, n: int) -> None:
        self.pos = 4 + (self.pos - 4 + n - 1) // n * n

    def _need(self, n: int) -> None:
        if self.pos + n > len(self.data):
            raise CdrError(f"message ends after {len(self.data)} bytes, inside a field at byte {self.pos}")

    def u32(self, structural: bool = True) -> int:
        self.align(4)
        self._need(4)
        (value,) = _U32.unpack_from(self.data, self.pos)
        if structural:
            self._fix(self.pos, self.pos + 4)
        self.pos += 4
        return int(value)

    def string(self) -> str:
        n = self.u32()
        if n == 0:
            raise CdrError("string of length 0 (CDR strings carry their terminating NUL)")
        self._need(n)
        raw = self.data[self.pos:self.pos + n]
        if raw[-1] != 0:
            raise CdrError("string without its terminating NUL")
        self._fix(self.pos, self.pos + n)
        self.pos += n
        try:
            return raw[:-1].decode()
        except UnicodeDecodeError as exc:
            raise CdrError(f"string is not UTF-8: {exc}") from None

    def doubles(self, count: int) -> tuple[int, int]:
        if count:
            self.align(8)
        self._need(8 * count)
        offset = self.pos
        self.pos += 8 * count
        return offset, count

    def stamp(self) -> None:
        self._need(8)
        self.pos += 8

    def _fix(self, a: int, b: int) -> None:
        """Mark [a, b) structural, merged with the span before when they touch."""
        if self.fixed and self.fixed[-1][1] == a:
            self.fixed[-1] = (self.fixed[-1][0], b)
        else:
            self.fixed.append((a, b))

    def layout(self, arrays: dict[str, tuple[int, int]], strings: tuple[str, ...]) -> Layout:
        fixed = tuple(self.fixed)
        return Layout(size=len(self.data), fixed=fixed, arrays=arrays, strings=strings,
                      reference=b"".join(self.data[a:b] for a, b in fixed))


def joint_state_layout(data: bytes) -> Layout:
    """The layout of a serialized ``sensor_msgs/msg/JointState``; :class:`CdrError` if it has none."""
    c = Cursor(data)
    c.stamp()
    frame = c.string()
    count = c.u32()
    if count > len(data):
        raise CdrError(f"{count} joint names cannot fit in {len(data)} bytes")
    names = tuple(c.string() for _ in range(count))
    arrays = {}
    for field in JOINT_FIELDS:
        n = c.u32()
        if 8 * n > len(data):
            raise CdrError(f"{field}: {n} values cannot fit in {len(data)} bytes")
        arrays[field] = c.doubles(n)
    return c.layout(arrays, (frame, *names))


def wrench_layout(data: bytes) -> Layout:
    """The layout of a serialized ``geometry_msgs/msg/WrenchStamped``; :class:`CdrError` if it has none."""
    c = Cursor(data)
    c.stamp()
    frame = c.string()
    force = c.doubles(3)
    torque = c.doubles(3)
    return c.layout({"force": force, "torque": torque}, (frame,))


class LayoutCache:
    """The layouts of the messages read lately, a few per message length (one message at a time)."""

    def __init__(self, parse: Callable[[bytes], Layout], per_size: int = 4, max_sizes: int = 64) -> None:
        self.parse = parse
        self.per_size = per_size
        self.max_sizes = max_sizes
        self._by_size: dict[int, list[Layout]] = {}

    def layout(self, data: bytes) -> Layout:
        """The layout of ``data`` (a cached one whose structure it shares, else parsed); :class:`CdrError`."""
        known = self._by_size.get(len(data))
        if known is not None:
            for layout in known:
                if layout.matches(data):
                    return layout
        layout = self.parse(data)
        if known is None:
            if len(self._by_size) >= self.max_sizes:
                self._by_size.clear()
            self._by_size[len(data)] = [layout]
        else:
            self._by_size[len(data)] = [layout, *known[:self.per_size - 1]]
        return layout
