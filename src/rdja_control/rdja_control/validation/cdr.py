"""Lean CDR decoding of the JointState and WrenchStamped fields the validation reads.

rosbags' ``deserialize_cdr`` builds one Python object per message (about 1e5 messages/s), which alone
would take most of the time of a long bag. The validation needs only the stamps and the float64 arrays,
and the messages of one topic share their layout (frame id, joint names, array lengths): a block of
equally long messages is then one 2-D byte array and every field a strided numpy view of it.

Messages are grouped by length; the first message of a group not yet decoded is parsed by
:mod:`rdja_msgs_py.cdr` (little-endian CDR, as rclpy serialises on every supported platform) and
becomes the reference of a layout. A message is decoded with that layout only if all its structural
bytes (encapsulation header, string lengths and characters, sequence lengths) equal the reference's;
the padding bytes are skipped (rclpy leaves them uninitialised). A few layouts per length are tried.
Every other message (another layout, big-endian CDR) is decoded by rosbags' generated CDR deserialiser,
the reference (see :func:`deserialize`), so the result is always what rosbags gives. Malformed bytes
raise :class:`CdrError`.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from rosbags.typesys.store import Typestore

from rdja_msgs_py.bags.messages import deserialize as deserialize_message
from rdja_msgs_py.cdr import JOINT_FIELDS as _JOINT_FIELDS
from rdja_msgs_py.cdr import LE_HEADER as _LE_HEADER
from rdja_msgs_py.cdr import CdrError, Layout, joint_state_layout, wrench_layout

__all__ = [
    "JOINT_STATE",
    "WRENCH_STAMPED",
    "CdrError",
    "JointBlock",
    "WrenchBlock",
    "decode_joint_states",
    "decode_wrenches",
    "deserialize",
]

Vec = npt.NDArray[np.float64]
IVec = npt.NDArray[np.int64]

JOINT_STATE = "sensor_msgs/msg/JointState"
WRENCH_STAMPED = "geometry_msgs/msg/WrenchStamped"


@dataclass(frozen=True)
class JointBlock:
    """Decoded JointState messages, fields ordered as the caller's names; an absent field is None."""

    stamp_ns: IVec        # (n,) header.stamp, ns
    names: tuple[str, ...]
    position: Vec | None  # (n, k)
    velocity: Vec | None  # (n, k)
    effort: Vec | None    # (n, k)


@dataclass(frozen=True)
class WrenchBlock:
    """Decoded WrenchStamped messages."""

    stamp_ns: IVec      # (n,) header.stamp, ns
    frame_ids: tuple[str, ...]  # the distinct frame ids seen
    force: Vec          # (n, 3) N
    torque: Vec         # (n, 3) N m


def _stamps(buf: bytes, n: int, size: int) -> IVec:
    sec = np.ndarray((n,), dtype="<i4", buffer=buf, offset=4, strides=(size,)).astype(np.int64)
    nsec = np.ndarray((n,), dtype="<u4", buffer=buf, offset=8, strides=(size,)).astype(np.int64)
    return sec * 1_000_000_000 + nsec


def _array(buf: bytes, n: int, size: int, where: tuple[int, int]) -> Vec:
    offset, count = where
    return np.array(np.ndarray((n, count), dtype="<f8", buffer=buf, offset=offset, strides=(size, 8)),
                    dtype=np.float64)


@dataclass
class _Rows:
    """Decoded rows of one layout group: indices into the caller's list, stamps, strings, arrays."""

    index: IVec
    stamp_ns: IVec
    strings: tuple[str, ...]
    arrays: dict[str, Vec]


def _decode_lean(datas: Sequence[bytes], layout_of: Callable[[bytes], Layout], max_layouts: int = 8,
                 ) -> tuple[list[_Rows], list[int]]:
    """Groups of equally laid out messages decoded with numpy, and the indices left to the reference.

    Messages are grouped by length; within a length, each of up to ``max_layouts`` layouts takes the
    first message not yet decoded as its reference (one that is not little-endian or not parseable goes
    to the reference decoder)."""
    n = len(datas)
    sizes = np.fromiter(map(len, datas), dtype=np.int64, count=n)
    groups: list[_Rows] = []
    rest: list[int] = []
    for size in np.unique(sizes):
        index = np.flatnonzero(sizes == size)
        buf = b"".join(datas[int(i)] for i in index)
        rows = np.frombuffer(buf, dtype=np.uint8).reshape(len(index), int(size))
        left = np.ones(len(index), dtype=bool)
        for _ in range(max_layouts):
            todo = np.flatnonzero(left)
            if len(todo) == 0:
                break
            first = bytes(rows[todo[0]])
            try:
                if first[:2] != _LE_HEADER:
                    raise CdrError("not little-endian CDR")
                layout = layout_of(first)
            except CdrError:
                left[todo[0]] = False  # to the reference decoder, which decodes it or says what is wrong
                rest.append(int(index[todo[0]]))
                continue
            ref = rows[todo[0]]
            same = left.copy()
            for a, b in layout.fixed:
                same[todo] &= np.all(rows[todo, a:b] == ref[a:b], axis=1)
            left &= ~same
            block = rows[same].tobytes()
            m = int(same.sum())
            groups.append(_Rows(index=index[same], stamp_ns=_stamps(block, m, int(size)), strings=layout.strings,
                                arrays={k: _array(block, m, int(size), v) for k, v in layout.arrays.items()}))
        rest.extend(int(i) for i in index[left])
    return groups, sorted(rest)


def deserialize(typestore: Typestore, data: bytes, msgtype: str) -> object:
    """rosbags' CDR deserialiser, tolerant of the bytes rclpy leaves after the fields
    (:func:`rdja_msgs_py.bags.messages.deserialize`)."""
    return deserialize_message(data, msgtype, typestore)


def _stamp_ns(msg: object) -> int:
    stamp = msg.header.stamp  # type: ignore[attr-defined]
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def _reorder(got: tuple[str, ...], names: tuple[str, ...]) -> list[int]:
    if got == names:
        return list(range(len(names)))
    if len(got) != len(names) or set(got) != set(names) or len(set(got)) != len(got):
        raise CdrError(f"joint names {list(got)} do not match the expected {list(names)}")
    return [got.index(n) for n in names]


def decode_joint_states(datas: Sequence[bytes], names: Sequence[str], typestore: Typestore) -> JointBlock:
    """JointState messages (CDR bytes) as arrays ordered by ``names``.

    Every message must name exactly ``names`` (any order). A field is returned if every message fills
    it (as many values as names), None if none does; anything else raises :class:`CdrError`.
    """
    want = tuple(names)
    k = len(want)
    n = len(datas)
    groups, rest = _decode_lean(datas, joint_state_layout)
    for i in rest:
        msg = deserialize(typestore, datas[i], JOINT_STATE)
        arrays = {f: np.asarray(getattr(msg, f), dtype=np.float64).reshape(1, -1) for f in _JOINT_FIELDS}
        groups.append(_Rows(index=np.array([i]), stamp_ns=np.array([_stamp_ns(msg)], dtype=np.int64),
                            strings=(msg.header.frame_id, *msg.name),  # type: ignore[attr-defined]
                            arrays=arrays))
    stamp = np.zeros(n, dtype=np.int64)
    out: dict[str, Vec | None] = {}
    filled: dict[str, int] = dict.fromkeys(_JOINT_FIELDS, 0)
    for f in _JOINT_FIELDS:
        out[f] = np.empty((n, k)) if n else None
    for g in groups:
        order = _reorder(tuple(g.strings[1:]), want)
        stamp[g.index] = g.stamp_ns
        for f in _JOINT_FIELDS:
            values = g.arrays[f]
            if values.shape[1] == 0:
                continue
            if values.shape[1] != k:
                raise CdrError(f"{f} has {values.shape[1]} values for the {k} names {list(want)}")
            target = out[f]
            assert target is not None
            target[g.index] = values[:, order]
            filled[f] += len(g.index)
    for f in _JOINT_FIELDS:
        if filled[f] == 0:
            out[f] = None
        elif filled[f] != n:
            raise CdrError(f"{f} is empty in {n - filled[f]} of {n} messages")
    return JointBlock(stamp_ns=stamp, names=want, position=out["position"], velocity=out["velocity"],
                      effort=out["effort"])


def decode_wrenches(datas: Sequence[bytes], typestore: Typestore) -> WrenchBlock:
    """WrenchStamped messages (CDR bytes) as arrays."""
    n = len(datas)
    groups, rest = _decode_lean(datas, wrench_layout)
    for i in rest:
        msg = deserialize(typestore, datas[i], WRENCH_STAMPED)
        w = msg.wrench  # type: ignore[attr-defined]
        groups.append(_Rows(index=np.array([i]), stamp_ns=np.array([_stamp_ns(msg)], dtype=np.int64),
                            strings=(msg.header.frame_id,),  # type: ignore[attr-defined]
                            arrays={"force": np.array([[w.force.x, w.force.y, w.force.z]]),
                                    "torque": np.array([[w.torque.x, w.torque.y, w.torque.z]])}))
    stamp = np.zeros(n, dtype=np.int64)
    force = np.empty((n, 3))
    torque = np.empty((n, 3))
    frames: list[str] = []
    for g in groups:
        stamp[g.index] = g.stamp_ns
        force[g.index] = g.arrays["force"]
        torque[g.index] = g.arrays["torque"]
        if g.strings[0] not in frames:
            frames.append(g.strings[0])
    return WrenchBlock(stamp_ns=stamp, frame_ids=tuple(frames), force=force, torque=torque)
