"""In-process: whole numbers for DOUBLE parameters (node_support) and one delivery per publication (inputs)."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import pytest
import rclpy
from rclpy.node import Node
from rclpy.parameter import Parameter

from rdja_msgs_py.inputs import REORDER_WINDOW, InputDeduplicator
from rdja_msgs_py.node_support import accept_whole_numbers, descriptor


@pytest.fixture
def context() -> Iterator[Any]:
    ctx = rclpy.Context()
    rclpy.init(context=ctx, args=["--ros-args", "-p", "Kd:=200", "-p", "count:=3", "-p", "flag:=true"])
    yield ctx
    rclpy.try_shutdown(context=ctx)


def test_whole_numbers_set_double_parameters_and_ranges_still_hold(context: Any) -> None:
    node = Node("whole", context=context)
    accept_whole_numbers(node)
    kd = node.declare_parameter("Kd", 50.0, descriptor("stiffness", low=50.0, high=500.0)).value
    count = node.declare_parameter("count", 1).value
    flag = node.declare_parameter("flag", False).value
    assert isinstance(kd, float) and kd == 200.0          # -p Kd:=200 at start-up
    assert isinstance(count, int) and count == 3          # an INTEGER parameter stays one
    assert flag is True
    assert node.set_parameters([Parameter("Kd", value=300)])[0].successful
    assert node.get_parameter("Kd").type_ == Parameter.Type.DOUBLE and node.get_parameter("Kd").value == 300.0
    refused = node.set_parameters([Parameter("Kd", value=600)])[0]   # the declared range still applies
    assert not refused.successful and node.get_parameter("Kd").value == 300.0
    assert not node.set_parameters([Parameter("count", value=2.5)])[0].successful
    assert not node.set_parameters([Parameter("Kd", value="300")])[0].successful
    node.destroy_node()


def test_a_publication_is_delivered_once_and_never_undoes_a_newer_one() -> None:
    got: list[str] = []
    once = InputDeduplicator(got.append)
    t = 1_700_000_000_000_000_000
    for msg, stamp, seq in (("a", t, 1), ("a", t, 1),           # the same publication through both readers
                            ("b", t + 10, 2), ("c", t + 20, 3),
                            ("b", t + 10, 2),                       # b's late copy after c
                            ("x", t + 5, 1),                        # another publisher's older one: newest wins
                            ("y", t + 20 - REORDER_WINDOW - 1, 9),  # beyond the window (a skewed clock): applied
                            ("c", t + 20, 3), ("d", t + 30, 4)):
        once(msg, {"source_timestamp": stamp, "publication_sequence_number": seq})
    assert got == ["a", "b", "c", "y", "d"]
    assert once.duplicates == 3 and once.reordered == 1
