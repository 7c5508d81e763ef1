"""Time series of the rdja topics read from a rosbag2 bag, and the parameters recorded with it.

Bags are read with rosbags (MCAP or SQLite 3 storage, a bag directory or a bare ``.mcap`` file). The
message bytes of the topics asked for are decoded block-wise by :mod:`.cdr`; times are the messages'
``header.stamp`` when every message read has one, otherwise the bag's receive times, and are given in
seconds from the earliest of them.

Recorded parameters (written by ``rdja-bag record``) live in the ``custom_data`` mapping of the bag's
``metadata.yaml`` (rosbag2 metadata version >= 6; ``ros2 bag info`` and every rosbag2 reader ignore keys
they do not know), each value a JSON text:

* ``rdja.parameters``: ``{"/impedance_controller": {"Kd": 50.0, "zeta": 0.7, ...}, ...}``: every
  parameter of each node read at the start of the recording (fully qualified node names);
* ``rdja.parameter_changes``: ``[[t_ns, node, name, value], ...]``: the changes the nodes announced on
  ``/parameter_events`` while recording (receive time, ns);
* ``rdja.recorded_by``: the tool and the topics it was asked for.

Every problem with a bag (missing, truncated, unknown or wrong message types, unreadable bytes) raises
:class:`BagError` with one sentence that names the bag and what is wrong.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import numpy as np
import numpy.typing as npt
from rosbags.interfaces import Connection
from rosbags.rosbag2 import Reader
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

__all__ = [
    "CHANGES_KEY",
    "PARAMETERS_KEY",
    "RECORDER_KEY",
    "BagError",
    "BagSeries",
    "JointSeries",
    "ParameterChange",
    "Progress",
    "RecordedParameters",
    "WrenchSeries",
    "custom_data",
    "decode_parameters",
    "encode_parameters",
    "open_bag",
    "raw_messages",
    "read_series",
]

Vec = npt.NDArray[np.float64]

PARAMETERS_KEY = "rdja.parameters"
CHANGES_KEY = "rdja.parameter_changes"
RECORDER_KEY = "rdja.recorded_by"

#: Messages of one topic decoded together (bounds the memory held as bytes).
BLOCK = 65536


class BagError(Exception):
    """A bag that cannot be read as asked; the message is one sentence for the user."""


class Progress(Protocol):
    """Where reading reports its progress (a ``tqdm`` bar is one): the total, then increments."""

    def reset(self, total: int | None = None) -> object: ...

    def update(self, n: int = 1) -> object: ...


# ------------------------------------------------------------------------------------------ parameters


@dataclass(frozen=True)
class ParameterChange:
    """A parameter a node changed while the bag was recorded."""

    t_ns: int      # receive time of the parameter event, ns
    node: str      # fully qualified node name
    name: str
    value: Any


@dataclass(frozen=True)
class RecordedParameters:
    """Parameters of the nodes read when the recording started, and their changes during it."""

    nodes: dict[str, dict[str, Any]] = field(default_factory=dict)
    changes: tuple[ParameterChange, ...] = ()

    def find(self, name: str, node: str | None = None) -> tuple[str, Any] | None:
        """(node, value) of a parameter: of ``node`` (its fully qualified or base name) if given, else of
        the first recorded node that has it; None if none has."""
        for fqn in sorted(self.nodes):
            if node is not None and node not in (fqn, fqn.rsplit("/", 1)[-1]):
                continue
            if name in self.nodes[fqn]:
                return fqn, self.nodes[fqn][name]
        return None

    def changed(self, node: str, name: str) -> list[ParameterChange]:
        """The recorded changes of one parameter of one node (fully qualified)."""
        return [c for c in self.changes if c.node == node and c.name == name]


def encode_parameters(nodes: Mapping[str, Mapping[str, Any]], changes: Sequence[ParameterChange] = (),
                      recorded_by: str | None = None) -> dict[str, str]:
    """The ``custom_data`` entries of recorded parameters (see the module docstring)."""
    out = {PARAMETERS_KEY: json.dumps({str(k): dict(v) for k, v in nodes.items()}, sort_keys=True),
           CHANGES_KEY: json.dumps([[c.t_ns, c.node, c.name, c.value] for c in changes])}
    if recorded_by is not None:
        out[RECORDER_KEY] = recorded_by
    return out


def decode_parameters(custom: Mapping[str, str] | None, source: str = "bag") -> RecordedParameters:
    """The parameters in a bag's ``custom_data`` (empty when it records none)."""
    if not custom or PARAMETERS_KEY not in custom:
        return RecordedParameters()
    try:
        nodes = json.loads(custom[PARAMETERS_KEY])
        raw_changes = json.loads(custom.get(CHANGES_KEY, "[]"))
        if not isinstance(nodes, dict) or not all(isinstance(v, dict) for v in nodes.values()):
            raise ValueError("expected a mapping of node names to parameter mappings")
        changes = tuple(ParameterChange(int(t), str(n), str(k), v) for t, n, k, v in raw_changes)
    except (ValueError, TypeError) as exc:
        raise BagError(f"{source}: the recorded parameters in metadata.yaml are malformed: {exc}") from None
    return RecordedParameters(nodes={str(k): dict(v) for k, v in nodes.items()}, changes=changes)


# --------------------------------------------------------------------------------------------- reading


def _describe(exc: BaseException) -> str:
    text = str(exc).strip().rstrip(".")
    return text or type(exc).__name__


@contextmanager
def open_bag(path: str | Path) -> Iterator[Reader]:
    """An open rosbags Reader of a bag directory or a bare ``.mcap``/``.db3`` file."""
    p = Path(path)
    if not p.exists():
        raise BagError(f"{p}: no such bag")
    if p.is_dir() and not (p / "metadata.yaml").is_file():
        raise BagError(f"{p}: not a rosbag2 bag (no metadata.yaml)")
    try:
        reader = Reader(p)
        reader.open()
    except Exception as exc:  # rosbags raises ReaderError, OSError, KeyError ... on bad bags
        raise BagError(f"{p}: cannot open the bag: {_describe(exc)}") from None
    try:
        yield reader
    finally:
        reader.close()


def raw_messages(reader: Reader, connections: Sequence[Connection], source: str,
                 start: int | None = None, stop: int | None = None) -> Iterator[tuple[Connection, int, bytes]]:
    """(connection, receive time ns, CDR bytes) in time order, read errors as :class:`BagError`."""
    if not connections:
        return
    try:
        yield from reader.messages(connections, start=start, stop=stop)
    except BagError:
        raise
    except Exception as exc:  # truncated or corrupt storage
        raise BagError(f"{source}: the bag is damaged: {_describe(exc)}") from None


def custom_data(reader: Reader) -> dict[str, str]:
    """The ``custom_data`` of an open bag's metadata (empty for a bare storage file)."""
    metadata = getattr(reader.storage, "metadata", None)
    custom = getattr(metadata, "custom", None)
    return dict(custom) if isinstance(custom, Mapping) else {}


@dataclass(frozen=True)
class JointSeries:
    """A JointState topic: times (s) and fields ordered as ``names``; an absent field is None."""

    topic: str
    t: Vec
    names: tuple[str, ...]
    position: Vec | None
    velocity: Vec | None
    effort: Vec | None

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
                wrenches: Sequence[str] = (), progress: Progress | None = None) -> BagSeries:
    """Read JointState topics (topic -> joint names, in the order wanted) and WrenchStamped topics.

    Topics the bag lacks are absent from the result (the caller says which it needs); a topic of another
    type, messages that do not name the joints, NaN or infinite values raise :class:`BagError`.
    ``progress`` is reset to the number of messages to read, then updated as they are read.
    """
    source = str(path)
    wanted: dict[str, tuple[str, tuple[str, ...]]] = {t: (JOINT_STATE, tuple(n)) for t, n in joints.items()}
    wanted.update({t: (WRENCH_STAMPED, ()) for t in wrenches})
    with open_bag(path) as reader:
        topics = {c.topic: c.msgtype for c in reader.connections}
        parameters = decode_parameters(custom_data(reader), source)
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
    use_stamps = bool(stamps) and all(np.all(s > 0) for s in stamps.values())
    times = stamps if use_stamps else recvs
    t0 = min((int(v.min()) for v in times.values()), default=0)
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
                                           velocity=arrays["velocity"], effort=arrays["effort"])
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
                     duration=duration if math.isfinite(duration) else 0.0)
