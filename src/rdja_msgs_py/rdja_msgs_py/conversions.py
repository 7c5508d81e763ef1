"""Conversions between rdja messages and numpy arrays, with the checks every node applies.

A message that cannot be trusted (wrong or duplicate names, wrong lengths, NaN or infinite values, a
wrong frame) raises :class:`MessageError` with a sentence that says what is wrong; nothing downstream
sees it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PointStamped, WrenchStamped
from sensor_msgs.msg import JointState

__all__ = [
    "JointArrays",
    "MessageError",
    "diagnostic_array",
    "diagnostic_status",
    "joint_state",
    "point_stamped",
    "read_joint_state",
    "read_point",
    "read_wrench",
    "seconds_to_stamp",
    "stamp_to_seconds",
    "wrench_stamped",
]

Vec = npt.NDArray[np.float64]

_FIELDS = ("position", "velocity", "effort")


class MessageError(ValueError):
    """A message that is malformed for the rdja contract."""


@dataclass(frozen=True)
class JointArrays:
    """The fields of a JointState ordered as the caller's names; an absent field is None."""

    stamp: float          # s
    position: Vec | None
    velocity: Vec | None
    effort: Vec | None


def stamp_to_seconds(stamp: Time) -> float:
    """A ``builtin_interfaces/Time`` as seconds."""
    return float(stamp.sec) + 1e-9 * float(stamp.nanosec)


def seconds_to_stamp(t: float) -> Time:
    """Seconds as a ``builtin_interfaces/Time`` (t >= 0)."""
    if not math.isfinite(t) or t < 0.0:
        raise ValueError(f"time must be finite and >= 0, got {t}")
    ns = round(t * 1e9)
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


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
    got = list(msg.name)
    expected = list(names)
    if got == expected:
        order: list[int] | None = None
    else:
        if len(got) != len(expected) or set(got) != set(expected) or len(set(got)) != len(got):
            raise MessageError(f"joint names {got} do not match the expected {expected}")
        order = [got.index(n) for n in expected]
    out: dict[str, Vec | None] = {}
    n = len(expected)
    for field in _FIELDS:
        raw = getattr(msg, field)
        if len(raw) == 0:
            if field in require:
                raise MessageError(f"{field} is empty; it is required with names {expected}")
            out[field] = None
            continue
        if len(raw) != n:
            raise MessageError(f"{field} has {len(raw)} values for {n} names {got}")
        arr = np.array(raw, dtype=float)
        if order is not None:
            arr = arr[order]
        out[field] = _finite(arr, field)
    return JointArrays(stamp=stamp_to_seconds(msg.header.stamp), position=out["position"],
                       velocity=out["velocity"], effort=out["effort"])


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
    if frame_id is not None and msg.header.frame_id not in ("", frame_id):
        raise MessageError(f"wrench is in frame {msg.header.frame_id!r}, expected {frame_id!r}")
    f, t = msg.wrench.force, msg.wrench.torque
    force = _finite(np.array([f.x, f.y, f.z], dtype=float), "wrench force")
    torque = _finite(np.array([t.x, t.y, t.z], dtype=float), "wrench torque")
    return stamp_to_seconds(msg.header.stamp), force, torque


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
