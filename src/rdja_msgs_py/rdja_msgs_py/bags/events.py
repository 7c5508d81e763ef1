"""``/parameter_events`` recorded in a bag: ROS's own record of the nodes' parameters as they change.

Every node publishes rcl_interfaces/msg/ParameterEvent on ``/parameter_events`` when it declares
(``new_parameters``), sets (``changed_parameters``) or undeclares parameters; ``ros2 bag record`` and
``rdja-bag record`` record the topic. :func:`read_parameter_events` turns the recorded events into
:class:`~rdja_msgs_py.bags.parameters.ParameterChange` entries (bag receive time, node, name, value).
"""

from __future__ import annotations

from typing import Any

from rosbags.rosbag2 import Reader

from rdja_msgs_py.bags.messages import deserialize
from rdja_msgs_py.bags.parameters import ParameterChange
from rdja_msgs_py.bags.reading import BagError, describe_error, raw_messages

__all__ = ["PARAMETER_EVENT", "PARAMETER_EVENTS", "decode_parameter_event", "parameter_value", "read_parameter_events"]

PARAMETER_EVENTS = "/parameter_events"
PARAMETER_EVENT = "rcl_interfaces/msg/ParameterEvent"

#: rcl_interfaces/msg/ParameterType -> the field of ParameterValue that holds the value.
_FIELDS = {1: "bool_value", 2: "integer_value", 3: "double_value", 4: "string_value", 5: "byte_array_value",
           6: "bool_array_value", 7: "integer_array_value", 8: "double_array_value", 9: "string_array_value"}


def parameter_value(value: Any) -> Any:
    """The Python value of a deserialised rcl_interfaces/msg/ParameterValue (None when not set)."""
    name = _FIELDS.get(int(value.type))
    if name is None:
        return None
    v = getattr(value, name)
    if hasattr(v, "tolist"):
        return v.tolist()
    return list(v) if isinstance(v, list | tuple) else v


def read_parameter_events(reader: Reader, source: str) -> tuple[ParameterChange, ...]:
    """Every declared or changed parameter on the bag's ``/parameter_events``, in receive-time order."""
    conns = [c for c in reader.connections if c.topic == PARAMETER_EVENTS]
    for c in conns:
        if c.msgtype != PARAMETER_EVENT:
            raise BagError(f"{source}: topic {PARAMETER_EVENTS} has type {c.msgtype}, expected {PARAMETER_EVENT}")
    out: list[ParameterChange] = []
    for _conn, t_ns, data in raw_messages(reader, conns, source):
        try:
            out.extend(decode_parameter_event(t_ns, data))
        except BagError as exc:
            raise BagError(f"{source}: {exc}") from None
    return tuple(out)


def decode_parameter_event(t_ns: int, data: bytes) -> list[ParameterChange]:
    """The parameters one recorded ParameterEvent (CDR, received at ``t_ns``) declares or changes.

    Bytes after the message are ignored, as rclpy and the DDS readers ignore them (rclpy's padding,
    :mod:`rdja_msgs_py.bags.messages`), which rosbags' ``deserialize_cdr`` refuses."""
    try:
        event: Any = deserialize(data, PARAMETER_EVENT)
    except ValueError as exc:  # CdrError: bytes that do not decode
        raise BagError(f"{PARAMETER_EVENTS}: a message does not decode: {describe_error(exc)}") from None
    return [ParameterChange(int(t_ns), str(event.node), str(p.name), parameter_value(p.value))
            for p in [*event.new_parameters, *event.changed_parameters]]
