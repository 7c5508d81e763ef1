"""Message checks and the serialized (CDR) readers, against messages rclpy serialises."""

from __future__ import annotations

import math
from typing import TypedDict, Unpack

import numpy as np
import pytest
from geometry_msgs.msg import WrenchStamped
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState

from rdja_msgs_py.cdr import CdrError, LayoutCache, joint_state_layout, wrench_layout
from rdja_msgs_py.conversions import (
    JointArrays,
    MessageError,
    joint_state,
    read_joint_state,
    read_joint_state_cdr,
    read_joint_values,
    read_stamp_ns_cdr,
    read_wrench,
    read_wrench_cdr,
    seconds_to_stamp,
    stamp_from_ns,
    wrench_stamped,
)

NAMES = ("output", "q1", "q2", "spring")


class Fields(TypedDict, total=False):
    """The vector fields of a JointState, each as long as the names."""

    position: list[float]
    velocity: list[float]
    effort: list[float]


def _js(names: tuple[str, ...] = NAMES, frame: str = "", t: float = 12.345678901,
        **fields: Unpack[Fields]) -> JointState:
    return joint_state(seconds_to_stamp(t), names, frame_id=frame, **fields)


def _same(a: JointArrays, b: JointArrays) -> None:
    for f in ("position", "velocity", "effort"):
        x, y = getattr(a, f), getattr(b, f)
        assert (x is None) == (y is None), f
        if x is not None:
            np.testing.assert_array_equal(x, y)
    assert a.stamp == b.stamp and a.stamp_ns == b.stamp_ns


CASES = [
    Fields(position=[0.1, -0.2, 0.3, 1e-9], velocity=[1.0, 2.0, 3.0, 4.0], effort=[-5.0, 6.0, 7.5, 0.0]),
    Fields(effort=[1.0, 2.0, 3.0, 4.0]),                     # Fast DDS pads the empty sequences
    Fields(position=[1.0, 2.0, 3.0, 4.0], effort=[0.5, 0.5, 0.5, 0.5]),
]


@pytest.mark.parametrize("fields", CASES)
@pytest.mark.parametrize("frame", ["", "b", "base_link"])
def test_cdr_reader_equals_the_message_reader(fields: Fields, frame: str) -> None:
    msg = _js(frame=frame, **fields)
    data = serialize_message(msg)
    got = read_joint_state_cdr(data, NAMES, require=())
    _same(got, read_joint_state(msg, NAMES, require=()))
    assert got.stamp_ns == 12_345_678_901
    again = read_joint_state_cdr(data, NAMES, require=())   # from the cached layout
    _same(again, got)


def test_stamp_only_read_of_a_serialized_message() -> None:
    assert read_joint_state_cdr(serialize_message(_js()), NAMES, require=()).stamp_ns == 12_345_678_901
    assert read_stamp_ns_cdr(serialize_message(_js())) == 12_345_678_901
    assert read_stamp_ns_cdr(serialize_message(wrench_stamped(stamp_from_ns(7_000_000_001), "output"))) == 7_000_000_001
    good = serialize_message(_js())
    for bad, needle in ((good[:11], "11 bytes"), (b"\x00\x00" + good[2:], "little-endian"),
                        (good[:8] + (2_000_000_000).to_bytes(4, "little") + good[12:], "nanosec")):
        with pytest.raises(MessageError, match=needle):
            read_stamp_ns_cdr(bad)


def test_cdr_reader_reorders_names_and_keeps_layouts_apart() -> None:
    shuffled = ("spring", "output", "q2", "q1")
    a = serialize_message(_js(position=[1.0, 2.0, 3.0, 4.0]))
    b = serialize_message(_js(shuffled, position=[1.0, 2.0, 3.0, 4.0]))
    assert len(a) == len(b)                                  # same length, another layout
    np.testing.assert_array_equal(read_joint_state_cdr(a, NAMES).position, [1.0, 2.0, 3.0, 4.0])
    np.testing.assert_array_equal(read_joint_state_cdr(b, NAMES).position, [2.0, 4.0, 3.0, 1.0])
    np.testing.assert_array_equal(read_joint_state_cdr(a, NAMES).position, [1.0, 2.0, 3.0, 4.0])


@pytest.mark.parametrize(("msg", "needle"), [
    (_js(position=[1.0, math.nan, 0.0, 0.0]), "NaN or infinite"),
    (_js(velocity=[1.0, 0.0, math.inf, 0.0], position=[0.0] * 4), "NaN or infinite"),
    (_js(("output", "q1", "q2", "wrong"), position=[0.0] * 4), "do not match"),
    (_js(("output", "q1", "q2", "q2"), position=[0.0] * 4), "do not match"),
    (_js(("output", "q1", "q2"), position=[0.0] * 3), "do not match"),
    (_js(velocity=[0.0] * 4), "position is empty"),
])
def test_cdr_reader_refuses_what_the_message_reader_refuses(msg: JointState, needle: str) -> None:
    with pytest.raises(MessageError, match=needle):
        read_joint_state(msg, NAMES)
    with pytest.raises(MessageError, match=needle):
        read_joint_state_cdr(serialize_message(msg), NAMES)


@pytest.mark.parametrize("fields", CASES)
def test_the_float_reader_gives_the_arrays_values(fields: Fields) -> None:
    for msg in (_js(**fields), _js(("q2", "output", "spring", "q1"), **fields)):
        arrays = read_joint_state_cdr(serialize_message(msg), NAMES, require=())
        for data in (serialize_message(msg),):
            values = read_joint_values(data, NAMES, require=())
            assert values.stamp_ns == arrays.stamp_ns and values.stamp == arrays.stamp
            for f in ("position", "velocity", "effort"):
                a, v = getattr(arrays, f), getattr(values, f)
                assert (a is None) == (v is None), f
                if a is not None:
                    assert list(v) == a.tolist()


@pytest.mark.parametrize(("msg", "needle"), [
    (_js(position=[1.0, math.nan, 0.0, 0.0]), "NaN or infinite"),
    (_js(("output", "q1", "q2", "wrong"), position=[0.0] * 4), "do not match"),
    (_js(velocity=[0.0] * 4), "position is empty"),
])
def test_the_float_reader_refuses_what_the_array_reader_refuses(msg: JointState, needle: str) -> None:
    with pytest.raises(MessageError, match=needle):
        read_joint_values(serialize_message(msg), NAMES)
    with pytest.raises(MessageError, match="not a serialized JointState"):
        read_joint_values(serialize_message(msg)[:20], NAMES)


def test_wrong_field_length_is_refused() -> None:
    msg = _js(position=[0.0] * 4)
    msg.effort = [1.0, 2.0]
    with pytest.raises(MessageError, match="effort has 2 values for 4 names"):
        read_joint_state_cdr(serialize_message(msg), NAMES)


def test_every_truncation_is_read_as_rclpy_reads_it_or_refused() -> None:
    """Cut a message anywhere: where rclpy's deserialiser still reads it the reader agrees, else refuses."""
    data = serialize_message(_js(position=[1.0, 2.0, 3.0, 4.0], velocity=[0.5] * 4))
    refused = 0
    for cut in range(len(data)):
        part = data[:cut]
        try:
            reference = read_joint_state(deserialize_message(part, JointState), NAMES, require=())
        except Exception:
            with pytest.raises(MessageError, match="not a serialized JointState"):
                read_joint_state_cdr(part, NAMES, require=())
            refused += 1
            continue
        _same(read_joint_state_cdr(part, NAMES, require=()), reference)
    assert refused > len(data) - 8          # only trailing padding may go


def test_garbled_lengths_are_a_clear_error() -> None:
    data = bytearray(serialize_message(_js(position=[1.0, 2.0, 3.0, 4.0])))
    data[12:16] = (10_000).to_bytes(4, "little")             # a frame id longer than the message
    with pytest.raises(MessageError, match="not a serialized JointState"):
        read_joint_state_cdr(bytes(data), NAMES)
    with pytest.raises(MessageError, match="not a serialized WrenchStamped"):
        read_wrench_cdr(b"\x00\x01\x00\x00" + bytes(8), "output")


def test_layout_marks_every_structural_byte() -> None:
    data = serialize_message(_js(frame="x", position=[1.0, 2.0, 3.0, 4.0]))
    layout = joint_state_layout(data)
    assert layout.strings == ("x", *NAMES)
    assert layout.arrays["position"][1] == 4 and layout.arrays["velocity"] == (layout.arrays["velocity"][0], 0)
    changed = bytearray(data)
    changed[data.index(b"spring")] = ord("S")                # a name changed, same length
    assert not layout.matches(bytes(changed))
    cache = LayoutCache(joint_state_layout)
    assert cache.layout(data) is cache.layout(data)
    assert cache.layout(bytes(changed)).strings[-1] == "Spring"
    with pytest.raises(CdrError, match="little-endian"):
        joint_state_layout(b"\x00\x00" + data[2:])            # big-endian: not read here


@pytest.mark.parametrize("frame", ["", "output", "tool0_long_frame"])
def test_wrench_cdr_reader_equals_the_message_reader(frame: str) -> None:
    msg = wrench_stamped(seconds_to_stamp(3.25), frame, force=(1.0, -2.0, 3.0), torque=(0.5, 0.25, -4.75))
    data = serialize_message(msg)
    ns, force, torque = read_wrench_cdr(data)
    t, force_m, torque_m = read_wrench(msg)
    assert ns == 3_250_000_000 and t == 3.25
    np.testing.assert_array_equal(force, force_m)
    np.testing.assert_array_equal(torque, torque_m)
    assert wrench_layout(data).strings == (frame,)


def test_wrench_checks_frame_and_finiteness() -> None:
    bad_frame = serialize_message(wrench_stamped(seconds_to_stamp(1.0), "elsewhere", torque=(0.0, 0.0, 1.0)))
    with pytest.raises(MessageError, match="frame 'elsewhere'"):
        read_wrench_cdr(bad_frame, "output")
    nan = WrenchStamped()
    nan.wrench.torque.z = math.nan
    with pytest.raises(MessageError, match="torque holds a NaN"):
        read_wrench_cdr(serialize_message(nan), "output")


def test_stamp_from_ns_round_trips() -> None:
    s = stamp_from_ns(1_234_567_890_123)
    assert (s.sec, s.nanosec) == (1234, 567_890_123)


def test_a_stamp_with_nanosec_beyond_a_second_is_refused() -> None:
    msg = _js(position=[0.0] * 4)
    msg.header.stamp.nanosec = 1_500_000_000              # (1 s, 1.5e9 ns) would equal (2 s, 0.5e9 ns)
    for read in (lambda: read_joint_state(msg, NAMES), lambda: read_joint_state_cdr(serialize_message(msg), NAMES)):
        with pytest.raises(MessageError, match="nanosec"):
            read()
    w = wrench_stamped(seconds_to_stamp(1.0), "output")
    w.header.stamp.nanosec = 1_000_000_000
    with pytest.raises(MessageError, match="nanosec"):
        read_wrench_cdr(serialize_message(w))
    with pytest.raises(MessageError, match="nanosec"):
        read_wrench(w)
