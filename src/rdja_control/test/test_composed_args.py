"""What the composed container reads from its command line before rclpy does: lockstep, the namespace."""

from __future__ import annotations

import pytest

from rdja_control.composed.container import in_process_topics, lockstep_requested


@pytest.mark.parametrize(("argv", "lockstep"), [
    (["composed_stack"], False),
    (["composed_stack", "--ros-args", "-p", "can_motor_driver:lockstep:=true"], True),
    (["composed_stack", "--ros-args", "-p", "can_motor_driver:lockstep:=True"], True),
    (["composed_stack", "--ros-args", "-p", "lockstep:=true"], True),
    (["composed_stack", "--ros-args", "--param", "can_motor_driver:lockstep:=true"], True),
    (["composed_stack", "--ros-args", "-p", "can_motor_driver:lockstep:=false"], False),
    (["composed_stack", "--ros-args", "-p", "can_motor_driver:lockstep:=true", "-p",
      "can_motor_driver:lockstep:=false"], False),                     # the last one counts, as in rclpy
    (["composed_stack", "--ros-args", "-p", "impedance_controller:lockstep:=true"], False),   # not the driver's
    (["composed_stack", "--ros-args", "-p", "can_motor_driver:lockstep_rate:=1.0"], False),
])
def test_lockstep_is_read_from_the_driver_parameter(argv: list[str], lockstep: bool) -> None:
    assert lockstep_requested(argv) is lockstep


def test_in_process_topics_follow_a_global_namespace() -> None:
    assert "/rdja/actuator_states" in in_process_topics("rdja")
    assert "/left/rdja/actuator_states" in in_process_topics("rdja", "/left")
