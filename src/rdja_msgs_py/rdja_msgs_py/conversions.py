"""Conversions between rdja messages and numpy arrays, with the checks every node applies.

A message that cannot be trusted (wrong or duplicate names, wrong lengths, NaN or infinite values, a
wrong frame) raises :class:`MessageError` with a sentence that says what is wrong; nothing downstream
sees it.

The 1 kHz subscriptions take their messages serialized (rclpy ``raw=True``): building the message
objects costs more than the rest of a sample's work. :func:`read_joint_state_cdr` and
:func:`read_wrench_cdr` read the fields straight from the little-endian CDR that rclpy and Fast DDS
write (their places from :mod:`rdja_msgs_py.cdr`, parsed once per layout), with the checks and results
of :func:`read_joint_state` and :func:`read_wrench`; any other encoding (big-endian, XCDR2) and any
malformed bytes go to rclpy's deserialiser, so the result never depends on the path.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PointStamped, WrenchStamped
from sensor_msgs.msg import JointState

from rdja_msgs_py.cdr import JOINT_FIELDS, LE_HEADER, CdrError, LayoutCache, joint_state_layout, wrench_layout
from rdja_msgs_py.stamps import stamp_seconds

__all__ = [
    "JointArrays",
    "JointValues",
    "MessageError",
    "diagnostic_array",
    "diagnostic_status",
    "joint_state",
    "point_stamped",
    "read_joint_state",
    "read_joint_state_cdr",
    "read_joint_values",
    "read_point",
    "read_stamp_ns_cdr",
    "read_wrench",
    "read_wrench_cdr",
    "seconds_to_stamp",
    "stamp_from_ns",
    "stamp_seconds",
    "stamp_to_seconds",
    "wrench_stamped",
]

Vec = npt.NDArray[np.float64]


class MessageError(ValueError):
    """A message that is malformed for the rdja contract."""


@dataclass(slots=True)
class JointArrays:
    """The fields of a JointState ordered as the caller's names; an absent field is None. Read-only by
    convention (not frozen: a frozen dataclass costs 3 µs more to build here, three times a sample)."""

    stamp: float          # s
    position: Vec | None
    velocity: Vec | None
    effort: Vec | None
    stamp_ns: int = 0     # the stamp exactly, ns (sec * 1e9 + nanosec)


@dataclass(slots=True)
class JointValues:
    """The fields of a JointState ordered as the caller's names, as float sequences (an absent field is
    None): what :func:`read_joint_values` gives the 1 kHz consumers that compute on floats, without the
    arrays of :class:`JointArrays`. Read-only by convention."""

    stamp: float          # s, as in JointArrays
    stamp_ns: int
    position: Sequence[float] | None
    velocity: Sequence[float] | None
    effort: Sequence[float] | None


def stamp_to_seconds(stamp: Time) -> float:
    """A ``builtin_interfaces/Time`` as seconds."""
    return stamp_seconds(stamp.sec, stamp.nanosec)


def seconds_to_stamp(t: float) -> Time:
    """Seconds as a ``builtin_interfaces/Time`` (t >= 0)."""
    if not math.isfinite(t) or t < 0.0:
        raise ValueError(f"time must be finite and >= 0, got {t}")
    ns = round(t * 1e9)
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def stamp_from_ns(ns: int) -> Time:
    """A stamp of ``ns`` nanoseconds as a ``builtin_interfaces/Time``."""
    sec, nanosec = divmod(int(ns), 1_000_000_000)
    return Time(sec=sec, nanosec=nanosec)


def _finite(values: Vec, what: str) -> Vec:
    if not np.all(np.isfinite(values)):
        raise MessageError(f"{what} holds a NaN or infinite value: {values.tolist()}")
    return values


def read_joint_state(msg: JointState, names: Sequence[str],
                     require: Sequence[str] = ("position",)) -> JointArrays:
    """Arrays of a JointState in the order of ``names``.

    The message must name exactly ``names`` (any order, no duplicates). Each field is either empty or
    as long as the names, and finite; the fields in ``require`` must be present.
    """
    stamp = msg.header.stamp
    return _joint_arrays(list(msg.name), names, (msg.position, msg.velocity, msg.effort), require,
                         int(stamp.sec), int(stamp.nanosec))


def _check_stamp(sec: int, nanosec: int) -> None:
    if not 0 <= nanosec < 1_000_000_000:
        raise MessageError(f"stamp nanosec {nanosec} is outside [0, 1e9) (sec {sec})")


def _joint_fields(got: list[str], names: Sequence[str], fields: tuple[Sequence[float], ...],
                  require: Sequence[str], sec: int, nanosec: int) -> list[Sequence[float] | None]:
    """The checks of :func:`read_joint_state` on the names and fields of a JointState; its fields in the
    order of ``names`` (None for an empty one).

    Written for the 1 kHz path (three of these a sample in a composed process): a finite sum stands for
    all values finite (a NaN or infinity makes the sum so; only then are the values looked at one by one)."""
    if not 0 <= nanosec < 1_000_000_000:
        _check_stamp(sec, nanosec)
    expected = names if type(names) is list else list(names)
    if got == expected:
        order: list[int] | None = None
    else:
        if len(got) != len(expected) or set(got) != set(expected) or len(set(got)) != len(got):
            raise MessageError(f"joint names {got} do not match the expected {expected}")
        order = [got.index(n) for n in expected]
    n = len(expected)
    isfinite = math.isfinite
    out: list[Sequence[float] | None] = [None, None, None]
    for i, raw in enumerate(fields):
        if not raw:
            field = JOINT_FIELDS[i]
            if field in require:
                raise MessageError(f"{field} is empty; it is required with names {expected}")
            continue
        if len(raw) != n:
            raise MessageError(f"{JOINT_FIELDS[i]} has {len(raw)} values for {n} names {got}")
        if not isfinite(sum(raw)) and not all(map(isfinite, raw)):
            raise MessageError(f"{JOINT_FIELDS[i]} holds a NaN or infinite value: {list(map(float, raw))}")
        out[i] = raw if order is None else [raw[k] for k in order]
    return out


def _joint_arrays(got: list[str], names: Sequence[str], fields: tuple[Sequence[float], ...],
                  require: Sequence[str], sec: int, nanosec: int) -> JointArrays:
    """:func:`_joint_fields` as a :class:`JointArrays` (float64 arrays; no dtype asked when the values are
    floats, which is cheaper and gives float64 either way)."""
    array = np.array
    out = [None if f is None else array(f) if type(f[0]) is float else array(f, dtype=float)
           for f in _joint_fields(got, names, fields, require, sec, nanosec)]
    return JointArrays(stamp_seconds(sec, nanosec), out[0], out[1], out[2], sec * 1_000_000_000 + nanosec)


# ------------------------------------------------------------------------------------- serialized (CDR)

_STAMP = struct.Struct("<iI")
_JOINT_LAYOUTS = LayoutCache(joint_state_layout)
_WRENCH_LAYOUTS = LayoutCache(wrench_layout)


def _deserialize(data: bytes, msg_type: Any, why: CdrError) -> Any:
    """rclpy's deserialiser for the encodings :mod:`rdja_msgs_py.cdr` does not read; little-endian CDR
    that it could not read is malformed (``why``), not handed on (rclpy would print for every message)."""
    from rclpy.serialization import deserialize_message

    if data[:2] == LE_HEADER:
        raise MessageError(f"not a serialized {msg_type.__name__} ({len(data)} bytes): {why}")
    try:
        return deserialize_message(data, msg_type)
    except Exception as exc:
        raise MessageError(f"not a serialized {msg_type.__name__} ({len(data)} bytes): {exc}") from None


def _joint_source(data: bytes) -> tuple[list[str], tuple[Sequence[float], ...], int, int]:
    """(names, (position, velocity, effort), sec, nanosec) of a serialized JointState: little-endian CDR read
    in place, any other encoding through rclpy's deserialiser."""
    assert isinstance(data, bytes | bytearray | memoryview)
    try:
        layout = _JOINT_LAYOUTS.layout(data)
    except CdrError as exc:
        msg = _deserialize(data, JointState, exc)
        return (list(msg.name), (msg.position, msg.velocity, msg.effort), int(msg.header.stamp.sec),
                int(msg.header.stamp.nanosec))
    sec, nanosec = _STAMP.unpack_from(data, 4)
    return list(layout.strings[1:]), _cdr_fields(data, layout.arrays), sec, nanosec


def read_stamp_ns_cdr(data: bytes) -> int:
    """The header stamp of a serialized stamped message (little-endian CDR, its header first), ns; a pacing
    read that checks nothing else of the message."""
    if len(data) < 12 or data[:2] != LE_HEADER:
        raise MessageError(f"not a little-endian CDR message with a header ({len(data)} bytes)")
    sec, nanosec = _STAMP.unpack_from(data, 4)
    _check_stamp(sec, nanosec)
    return sec * 1_000_000_000 + nanosec


def read_joint_state_cdr(data: bytes, names: Sequence[str],
                         require: Sequence[str] = ("position",)) -> JointArrays:
    """:func:`read_joint_state` of a serialized JointState (rclpy ``raw=True``): the same checks and arrays."""
    got, fields, sec, nanosec = _joint_source(data)
    return _joint_arrays(got, names, fields, require, sec, nanosec)


def read_joint_values(data: bytes, names: Sequence[str],
                      require: Sequence[str] = ("position",)) -> JointValues:
    """:func:`read_joint_state_cdr` with the fields as float sequences (:class:`JointValues`): the same checks."""
    got, fields, sec, nanosec = _joint_source(data)
    out = _joint_fields(got, names, fields, require, sec, nanosec)
    return JointValues(stamp_seconds(sec, nanosec), sec * 1_000_000_000 + nanosec, out[0], out[1], out[2])


def _cdr_fields(data: bytes, arrays: dict[str, tuple[int, int]]) -> tuple[tuple[float, ...], ...]:
    return tuple(struct.unpack_from(f"<{n}d", data, offset) if n else ()
                 for offset, n in (arrays[f] for f in JOINT_FIELDS))


def joint_state(stamp: Time, names: Sequence[str], position: Sequence[float] | Vec | None = None,
                velocity: Sequence[float] | Vec | None = None,
                effort: Sequence[float] | Vec | None = None, frame_id: str = "") -> JointState:
    """A JointState with the given fields (each as long as ``names``, or omitted)."""
    msg = JointState()
    msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    msg.name = list(names)
    n = len(msg.name)
    for field, values in (("position", position), ("velocity", velocity), ("effort", effort)):
        if values is None:
            continue
        vals = [float(v) for v in values]
        if len(vals) != n:
            raise ValueError(f"{field} has {len(vals)} values for {n} names")
        setattr(msg, field, vals)
    return msg


def read_wrench(msg: WrenchStamped, frame_id: str | None = None) -> tuple[float, Vec, Vec]:
    """(stamp, force, torque) of a WrenchStamped, checked finite and, if given, in ``frame_id``."""
    f, t = msg.wrench.force, msg.wrench.torque
    _check_stamp(int(msg.header.stamp.sec), int(msg.header.stamp.nanosec))
    force, torque = _wrench_arrays(msg.header.frame_id, (f.x, f.y, f.z, t.x, t.y, t.z), frame_id)
    return stamp_to_seconds(msg.header.stamp), force, torque


def _wrench_arrays(frame: str, values: Sequence[float], frame_id: str | None) -> tuple[Vec, Vec]:
    """The checks of :func:`read_wrench` on a frame id and (force x, y, z, torque x, y, z); the two vectors."""
    if frame_id is not None and frame not in ("", frame_id):
        raise MessageError(f"wrench is in frame {frame!r}, expected {frame_id!r}")
    force = np.array(values[:3], dtype=float)
    torque = np.array(values[3:], dtype=float)
    if not all(map(math.isfinite, values[:3])):
        raise MessageError(f"wrench force holds a NaN or infinite value: {force.tolist()}")
    if not all(map(math.isfinite, values[3:])):
        raise MessageError(f"wrench torque holds a NaN or infinite value: {torque.tolist()}")
    return force, torque


def read_wrench_cdr(data: bytes, frame_id: str | None = None) -> tuple[int, Vec, Vec]:
    """(stamp in ns, force, torque) of a serialized WrenchStamped, with the checks of :func:`read_wrench`."""
    values: Sequence[float]
    assert isinstance(data, bytes | bytearray | memoryview)
    try:
        layout = _WRENCH_LAYOUTS.layout(data)
    except CdrError as exc:
        msg = _deserialize(data, WrenchStamped, exc)
        f, t = msg.wrench.force, msg.wrench.torque
        frame, values = msg.header.frame_id, (f.x, f.y, f.z, t.x, t.y, t.z)
        sec, nanosec = int(msg.header.stamp.sec), int(msg.header.stamp.nanosec)
    else:
        frame = layout.strings[0]
        sec, nanosec = _STAMP.unpack_from(data, 4)
        values = struct.unpack_from("<6d", data, layout.arrays["force"][0])
    _check_stamp(sec, nanosec)
    force, torque = _wrench_arrays(frame, values, frame_id)
    return sec * 1_000_000_000 + nanosec, force, torque


def wrench_stamped(stamp: Time, frame_id: str, force: Sequence[float] = (0.0, 0.0, 0.0),
                   torque: Sequence[float] = (0.0, 0.0, 0.0)) -> WrenchStamped:
    """A WrenchStamped (force in N, torque in N m)."""
    msg = WrenchStamped()
    msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    msg.wrench.force.x, msg.wrench.force.y, msg.wrench.force.z = (float(v) for v in force)
    msg.wrench.torque.x, msg.wrench.torque.y, msg.wrench.torque.z = (float(v) for v in torque)
    return msg


def read_point(msg: PointStamped, frame_id: str | None = None) -> Vec:
    """(x, y, z) of a PointStamped, checked finite and, if given, in ``frame_id``."""
    if frame_id is not None and msg.header.frame_id not in ("", frame_id):
        raise MessageError(f"point is in frame {msg.header.frame_id!r}, expected {frame_id!r}")
    p = msg.point
    return _finite(np.array([p.x, p.y, p.z], dtype=float), "point")


def point_stamped(stamp: Time, frame_id: str, xyz: Sequence[float]) -> PointStamped:
    """A PointStamped (m)."""
    msg = PointStamped()
    msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    msg.point.x, msg.point.y, msg.point.z = (float(v) for v in xyz)
    return msg


_LEVELS = {"ok": DiagnosticStatus.OK, "warn": DiagnosticStatus.WARN, "error": DiagnosticStatus.ERROR,
           "stale": DiagnosticStatus.STALE}


def diagnostic_status(name: str, hardware_id: str, level: str, message: str,
                      values: dict[str, object] | None = None) -> DiagnosticStatus:
    """A DiagnosticStatus; ``level`` is ok, warn, error or stale; values are formatted with str()."""
    status = DiagnosticStatus()
    status.level = _LEVELS[level]
    status.name = name
    status.hardware_id = hardware_id
    status.message = message
    status.values = [KeyValue(key=str(k), value=_fmt(v)) for k, v in (values or {}).items()]
    return status


def _fmt(value: object) -> str:
    if isinstance(value, float):
        return f"{value:.6g}"
    return str(value)


def diagnostic_array(stamp: Time, statuses: Sequence[DiagnosticStatus]) -> DiagnosticArray:
    """A DiagnosticArray for ``/diagnostics``."""
    msg = DiagnosticArray()
    msg.header.stamp = stamp
    msg.status = list(statuses)
    return msg
