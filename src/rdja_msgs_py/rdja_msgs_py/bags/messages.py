"""A bag's messages as objects, read with rosbags' own message classes, whoever serialised them.

rclpy on rmw_fastrtps sizes the buffer of a message that has an empty sequence of 8-byte values (a
JointState with efforts only, as ``/rdja/actuator_commands`` carries; every ``ParameterValue`` of a
``/parameter_events`` message) for alignment padding it then does not need: the fields lie where CDR puts
them, and the buffer ends 8 bytes (per such structure) after them. A JointState with two names and two
efforts is 92 bytes as rclpy serialises it, 84 as rosbags does, and ``Typestore.deserialize_cdr`` refuses
it: ``CDR message size mismatch for 'sensor_msgs/msg/JointState'`` (it allows 3 bytes of slack). The
stack records exactly rclpy's bytes (``ros2 bag record`` would too), so a script that reads its bags with
rosbags meets that on every such message.

:func:`deserialize` runs the same generated rosbags deserialiser and requires only that the fields fit in
the bytes; :func:`read_messages` reads a whole bag (a rosbag2 directory or a bare ``.mcap``) that way::

    from rdja_msgs_py.bags.messages import read_messages

    for m in read_messages("out/demo/bag", topics=["/rdja/actuator_commands"]):
        print(m.log_time_ns, m.message.effort)     # rosbags' sensor_msgs__msg__JointState
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rosbags.typesys.store import Typestore

from rdja_msgs_py.bags.reading import BagError, open_bag, raw_messages
from rdja_msgs_py.cdr import CdrError
from rdja_msgs_py.typestore import jazzy_typestore

__all__ = ["BagMessage", "CdrError", "deserialize", "read_messages"]

_ENCAPSULATIONS = (b"\x00\x00", b"\x00\x01")   # CDR big endian, little endian


def deserialize(data: bytes | memoryview, msgtype: str, typestore: Typestore | None = None) -> Any:
    """A message of type ``msgtype`` (e.g. ``sensor_msgs/msg/JointState``) from its CDR bytes, as an object
    of rosbags' class for it (default typestore: ROS 2 Jazzy's).

    The same as ``typestore.deserialize_cdr(data, msgtype)`` but for its size check: bytes after the fields
    (rclpy's padding, see the module) are allowed, a message shorter than its fields is not. Bytes that do
    not decode raise :class:`~rdja_msgs_py.cdr.CdrError` naming the type."""
    store = jazzy_typestore() if typestore is None else typestore
    if len(data) < 4 or bytes(data[:2]) not in _ENCAPSULATIONS:
        raise CdrError(f"cannot decode a {msgtype}: invalid or unsupported CDR encapsulation")
    try:
        msgdef = store.get_msgdef(msgtype)
        func = msgdef.deserialize_cdr_le if data[1] else msgdef.deserialize_cdr_be
        message, pos = func(data[4:], 0, msgdef.cls, store)
    except Exception as exc:  # rosbags raises assorted errors on bad bytes and unknown types
        raise CdrError(f"cannot decode a {msgtype}: {type(exc).__name__}: {exc}") from None
    if pos + 4 > len(data):
        raise CdrError(f"cannot decode a {msgtype}: the fields need {pos + 4} bytes, the message has {len(data)}")
    return message


@dataclass(frozen=True)
class BagMessage:
    """One message of a bag: its topic, type, the time the recorder received it (ns) and the object."""

    topic: str
    msgtype: str
    log_time_ns: int
    message: Any


def read_messages(bag: str | Path, topics: Sequence[str] | None = None,
                  typestore: Typestore | None = None) -> Iterator[BagMessage]:
    """Every message of ``bag`` (of ``topics``, default all), in receive-time order, decoded by
    :func:`deserialize`. A bag that cannot be read, a topic it does not have or a message that does not
    decode raises :class:`~rdja_msgs_py.bags.reading.BagError` saying which."""
    source = str(bag)
    with open_bag(bag) as reader:
        connections = list(reader.connections)
        if topics is not None:
            missing = sorted(set(topics) - {c.topic for c in connections})
            if missing:
                known = ", ".join(sorted({c.topic for c in connections})) or "none"
                raise BagError(f"{source}: no topic {', '.join(missing)} in the bag (it has: {known})")
            connections = [c for c in connections if c.topic in set(topics)]
        for conn, t_ns, data in raw_messages(reader, connections, source):
            try:
                message = deserialize(data, conn.msgtype, typestore)
            except CdrError as exc:
                raise BagError(f"{source}: {conn.topic}: the message received at {t_ns} ns: {exc}") from None
            yield BagMessage(conn.topic, conn.msgtype, int(t_ns), message)
