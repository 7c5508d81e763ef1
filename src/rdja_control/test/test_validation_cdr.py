"""The lean CDR decoder against rclpy and rosbags on messages serialised by rclpy."""

from __future__ import annotations

import numpy as np
import pytest
from geometry_msgs.msg import WrenchStamped
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState

from rdja_control.validation.cdr import (
    JOINT_STATE,
    WRENCH_STAMPED,
    CdrError,
    _decode_lean,
    decode_joint_states,
    decode_wrenches,
    deserialize,
)
from rdja_msgs_py.cdr import joint_state_layout
from rdja_msgs_py.conversions import joint_state, seconds_to_stamp, wrench_stamped
from rdja_msgs_py.typestore import jazzy_typestore

NAMES = ("output", "q1", "q2", "spring")


def _mixed_joint_states() -> list[JointState]:
    """Layouts a recording can hold: frame ids of several lengths, shuffled names, an effort-only field set."""
    msgs = []
    rng = np.random.default_rng(7)
    for k in range(40):
        names = list(NAMES) if k % 3 else ["spring", "q2", "output", "q1"]
        frame = "" if k % 5 else "base_link" * (k % 3)
        values = rng.normal(size=(3, 4))
        msgs.append(joint_state(seconds_to_stamp(1.5 + k * 1e-3), names, values[0], values[1], values[2],
                                frame_id=frame))
    return msgs


def test_lean_decode_equals_rclpy_and_rosbags() -> None:
    store = jazzy_typestore()
    msgs = _mixed_joint_states()
    datas = [serialize_message(m) for m in msgs]
    groups, rest = _decode_lean(datas, joint_state_layout)
    assert rest == [] and len(groups) >= 4  # every layout of the mix decoded by the numpy path
    block = decode_joint_states(datas, NAMES, store)
    for i, (m, data) in enumerate(zip(msgs, datas, strict=True)):
        back = deserialize_message(data, JointState)
        assert back == m
        ref = deserialize(store, data, JOINT_STATE)
        order = [list(m.name).index(n) for n in NAMES]
        for field in ("position", "velocity", "effort"):
            np.testing.assert_array_equal(getattr(block, field)[i], np.asarray(getattr(ref, field))[order])
            np.testing.assert_array_equal(getattr(block, field)[i], np.asarray(getattr(m, field))[order])
        assert block.stamp_ns[i] == m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec


def test_effort_only_messages_decode_although_rosbags_strict_check_refuses_them() -> None:
    # rmw_fastrtps pads a JointState with empty float64 sequences by 8 bytes after the payload; rosbags'
    # Typestore.deserialize_cdr refuses more than 3, deserialize() (the same generated code) does not.
    store = jazzy_typestore()
    m = joint_state(seconds_to_stamp(2.0), ("actuator1", "actuator2"), effort=[0.25, -1.5])
    data = serialize_message(m)
    with pytest.raises(Exception, match="size mismatch"):
        store.deserialize_cdr(data, JOINT_STATE)
    assert list(deserialize(store, data, JOINT_STATE).effort) == [0.25, -1.5]  # type: ignore[attr-defined]
    block = decode_joint_states([data] * 3, ("actuator2", "actuator1"), store)
    assert block.position is None and block.velocity is None
    np.testing.assert_array_equal(block.effort, [[-1.5, 0.25]] * 3)


def test_big_endian_messages_take_the_reference_path() -> None:
    store = jazzy_typestore()
    Wrench = store.types[WRENCH_STAMPED]
    Header, Time = store.types["std_msgs/msg/Header"], store.types["builtin_interfaces/msg/Time"]
    Vector3 = store.types["geometry_msgs/msg/Vector3"]
    big = bytes(store.serialize_cdr(
        Wrench(header=Header(stamp=Time(sec=3, nanosec=5), frame_id="output"),
               wrench=store.types["geometry_msgs/msg/Wrench"](force=Vector3(x=1.0, y=2.0, z=3.0),
                                                              torque=Vector3(x=4.0, y=5.0, z=6.0))),
        WRENCH_STAMPED, little_endian=False))
    little = serialize_message(wrench_stamped(seconds_to_stamp(4.0), "output", (0.0, 0.0, 1.0), (0.0, 0.0, -2.5)))
    block = decode_wrenches([little, big, little], store)
    np.testing.assert_array_equal(block.stamp_ns, [4_000_000_000, 3_000_000_005, 4_000_000_000])
    np.testing.assert_array_equal(block.force[1], [1.0, 2.0, 3.0])
    np.testing.assert_array_equal(block.torque[:, 2], [-2.5, 6.0, -2.5])
    assert deserialize_message(little, WrenchStamped).wrench.torque.z == -2.5


def test_wrong_names_and_damaged_bytes_raise() -> None:
    store = jazzy_typestore()
    good = serialize_message(joint_state(seconds_to_stamp(1.0), NAMES, [1.0, 2.0, 3.0, 4.0]))
    with pytest.raises(CdrError, match="do not match"):
        decode_joint_states([good], ("output", "q1", "q2", "elbow"), store)
    with pytest.raises(CdrError, match="JointState"):
        decode_joint_states([good, good[:30]], NAMES, store)
    partial = serialize_message(joint_state(seconds_to_stamp(1.0), NAMES, [1.0, 2.0, 3.0, 4.0], [1.0] * 4))
    with pytest.raises(CdrError, match="velocity is empty in 1 of 2"):
        decode_joint_states([good, partial], NAMES, store)
