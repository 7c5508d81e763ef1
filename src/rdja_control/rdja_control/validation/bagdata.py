"""Time series of the rdja topics read from a rosbag2 bag, and the parameters recorded with it (the
bag's custom_data and a recorded ``/parameter_events``).

Bags are read with rosbags (MCAP or SQLite 3 storage, a bag directory or a bare ``.mcap`` file). The
message bytes of the topics asked for are decoded block-wise by :mod:`.cdr`; times are the messages'
``header.stamp`` when every message read has one, otherwise the bag's receive times, and are given in
seconds from the earliest of them.

Opening bags and the recorded parameters are :mod:`rdja_msgs_py.bags`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Protocol

import numpy as np
import numpy.typing as npt
from rosbags.typesys.store import Typestore

from rdja_control.validation.cdr import (
    JOINT_STATE,
    WRENCH_STAMPED,
    CdrError,
    JointBlock,
    WrenchBlock,
    decode_joint_states,
    decode_wrenches,
)
from rdja_msgs_py.bags.events import read_parameter_events
from rdja_msgs_py.bags.parameters import ParameterChange, RecordedParameters, decode_parameters
from rdja_msgs_py.bags.reading import BagError, custom_data, open_bag, raw_messages

__all__ = ["BagSeries", "JointSeries", "Progress", "WrenchSeries", "read_series"]

Vec = npt.NDArray[np.float64]

#: Messages of one topic decoded together (bounds the memory held as bytes).
BLOCK = 65536


class Progress(Protocol):
    """Where reading reports its progress (a ``tqdm`` bar is one): the total, then increments."""

    def reset(self, total: int | None = None) -> object: ...

    def update(self, n: int = 1) -> object: ...


# ------------------------------------------------------------------------------------------ parameters


# --------------------------------------------------------------------------------------------- reading


@dataclass(frozen=True)
class JointSeries:
    """A JointState topic: times (s) and fields ordered as ``names``; an absent field is None."""

    topic: str
    t: Vec
    names: tuple[str, ...]
    position: Vec | None
    velocity: Vec | None
    effort: Vec | None
    recv_ns: npt.NDArray[np.int64] | None = None    # the bag's receive times, ns, in the order of t

    def column(self, field_name: str, name: str) -> Vec | None:
        """One joint's values of a field, or None when the field is absent."""
        values = getattr(self, field_name)
        return None if values is None else values[:, self.names.index(name)]


@dataclass(frozen=True)
class WrenchSeries:
    """A WrenchStamped topic: times (s), force (N) and torque (N m)."""

    topic: str
    t: Vec
    frame_ids: tuple[str, ...]
    force: Vec
    torque: Vec


@dataclass(frozen=True)
class BagSeries:
    """The series read from one bag, on one time axis."""

    path: Path
    t0_ns: int        # origin of every t, ns in the time base
    time_base: str    # "header.stamp" or "receive time"
    joints: dict[str, JointSeries]
    wrenches: dict[str, WrenchSeries]
    parameters: RecordedParameters
    topics: dict[str, str]   # every topic of the bag -> message type
    message_count: int       # messages in the bag
    read_count: int          # messages decoded here
    duration: float          # s between the bag's first and last message (receive time)
    events: tuple[ParameterChange, ...] = ()   # parameters declared or changed on a recorded /parameter_events


@dataclass
class _Pending:
    """Messages of one topic collected for block decoding."""

    msgtype: str
    names: tuple[str, ...] = ()
    datas: list[bytes] = field(default_factory=list)
    recv: list[int] = field(default_factory=list)
    blocks: list[JointBlock | WrenchBlock] = field(default_factory=list)
    recv_blocks: list[npt.NDArray[np.int64]] = field(default_factory=list)


def _flush(topic: str, pending: _Pending, typestore: Typestore, source: str) -> None:
    if not pending.datas:
        return
    try:
        if pending.msgtype == JOINT_STATE:
            block: JointBlock | WrenchBlock = decode_joint_states(pending.datas, pending.names, typestore)
        else:
            block = decode_wrenches(pending.datas, typestore)
    except CdrError as exc:
        raise BagError(f"{source}: {topic}: {exc}") from None
    pending.blocks.append(block)
    pending.recv_blocks.append(np.asarray(pending.recv, dtype=np.int64))
    pending.datas = []
    pending.recv = []


def _check_finite(topic: str, t: Vec, arrays: dict[str, Vec | None], source: str) -> None:
    for name, values in arrays.items():
        if values is None:
            continue
        bad = ~np.all(np.isfinite(values), axis=1)
        if np.any(bad):
            first = int(np.flatnonzero(bad)[0])
            raise BagError(f"{source}: {topic}: {int(bad.sum())} messages hold NaN or infinite {name} values "
                           f"(the first at t = {t[first]:.6g} s)")


def read_series(path: str | Path, typestore: Typestore, joints: Mapping[str, Sequence[str]],
                wrenches: Sequence[str] = (), progress: Progress | None = None,
                aside: Mapping[str, Sequence[str]] | None = None) -> BagSeries:
    """Read JointState topics (topic -> joint names, in the order wanted) and WrenchStamped topics.

    Topics the bag lacks are absent from the result (the caller says which it needs); a topic of another
    type, messages that do not name the joints, NaN or infinite values raise :class:`BagError`.
    ``progress`` is reset to the number of messages to read, then updated as they are read. ``aside``: more
    JointState topics read in the same pass (one pass over a long bag instead of two) that do not choose
    the time axis: its origin and base are those of ``joints`` and ``wrenches`` alone, as if read without them.
    """
    source = str(path)
    wanted: dict[str, tuple[str, tuple[str, ...]]] = {t: (JOINT_STATE, tuple(n)) for t, n in joints.items()}
    wanted.update({t: (WRENCH_STAMPED, ()) for t in wrenches})
    extra = {t: (JOINT_STATE, tuple(n)) for t, n in (aside or {}).items() if t not in wanted}
    wanted.update(extra)
    with open_bag(path) as reader:
        topics = {c.topic: c.msgtype for c in reader.connections}
        parameters = decode_parameters(custom_data(reader), source)
        events = read_parameter_events(reader, source)
        message_count = int(reader.message_count)
        duration = max(0, int(reader.duration) - 1) * 1e-9 if message_count else 0.0
        selected = []
        pending: dict[str, _Pending] = {}
        for c in reader.connections:
            if c.topic not in wanted:
                continue
            msgtype, names = wanted[c.topic]
            if c.msgtype != msgtype:
                raise BagError(f"{source}: topic {c.topic} has type {c.msgtype}, expected {msgtype}")
            selected.append(c)
            pending.setdefault(c.topic, _Pending(msgtype=msgtype, names=names))
        by_id = {c.id: pending[c.topic] for c in selected}
        if progress is not None:
            progress.reset(total=sum(c.msgcount for c in selected))
        topic_of = {c.id: c.topic for c in selected}
        count = 0
        for conn, t_ns, data in raw_messages(reader, selected, source):
            p = by_id[conn.id]
            p.datas.append(data)
            p.recv.append(t_ns)
            if len(p.datas) >= BLOCK:
                _flush(topic_of[conn.id], p, typestore, source)
            count += 1
            if progress is not None and not count & 8191:
                progress.update(8192)
        for topic, p in pending.items():
            _flush(topic, p, typestore, source)
        if progress is not None and count & 8191:
            progress.update(count & 8191)

    stamps = {t: np.concatenate([b.stamp_ns for b in p.blocks]) for t, p in pending.items() if p.blocks}
    recvs = {t: np.concatenate(p.recv_blocks) for t, p in pending.items() if p.blocks}
    primary = [t for t in stamps if t not in extra]
    use_stamps = bool(primary) and all(np.all(stamps[t] > 0) for t in primary)
    times = stamps if use_stamps else recvs
    t0 = min((int(times[t].min()) for t in primary), default=0)
    joint_out: dict[str, JointSeries] = {}
    wrench_out: dict[str, WrenchSeries] = {}
    for topic, p in pending.items():
        if not p.blocks:
            continue
        t_all = (times[topic] - t0).astype(np.float64) * 1e-9
        order = np.argsort(t_all, kind="stable")
        t_sorted = t_all[order]
        if p.msgtype == JOINT_STATE:
            jb = [b for b in p.blocks if isinstance(b, JointBlock)]
            arrays: dict[str, Vec | None] = {}
            for f in ("position", "velocity", "effort"):
                parts = [getattr(b, f) for b in jb]
                if all(x is None for x in parts):
                    arrays[f] = None
                elif any(x is None for x in parts):
                    raise BagError(f"{source}: {topic}: {f} is empty in some messages and filled in others")
                else:
                    arrays[f] = np.concatenate(parts)[order]
            _check_finite(topic, t_sorted, arrays, source)
            joint_out[topic] = JointSeries(topic=topic, t=t_sorted, names=p.names, position=arrays["position"],
                                           velocity=arrays["velocity"], effort=arrays["effort"],
                                           recv_ns=recvs[topic][order])
        else:
            wb = [b for b in p.blocks if isinstance(b, WrenchBlock)]
            force = np.concatenate([b.force for b in wb])[order]
            torque = np.concatenate([b.torque for b in wb])[order]
            _check_finite(topic, t_sorted, {"force": force, "torque": torque}, source)
            frames = tuple(dict.fromkeys(f for b in wb for f in b.frame_ids))
            wrench_out[topic] = WrenchSeries(topic=topic, t=t_sorted, frame_ids=frames, force=force, torque=torque)
    return BagSeries(path=Path(path), t0_ns=t0, time_base="header.stamp" if use_stamps else "receive time",
                     joints=joint_out, wrenches=wrench_out, parameters=parameters, topics=topics,
                     message_count=message_count, read_count=count,
                     duration=duration if math.isfinite(duration) else 0.0, events=events)
