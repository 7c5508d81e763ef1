"""The arm controller takes its equilibrium load on its hot path, as the simulated plant takes the force.

A load declares a force that acts on the arm at the same stamps (``sim/external_wrench``, which the driver
takes on its hot path). Taken by the controller's executor, a loaded host delivered loads after their
stamps while the plant's force acted on time, and the soft arm, held against no load, ran off at the start
of a yield ramp (rdja_control/test/test_arm_measure_loop.py reproduces that on the closed loop). Here a real
arm_4m_controller whose executor never spins (the executor's latency at its worst) still takes the load.
"""

from __future__ import annotations

import time
from typing import Any

import rclpy
from geometry_msgs.msg import WrenchStamped
from rclpy.context import Context

from rdja_control.nodes.arm_controller import Arm4mController
from rdja_msgs_py import qos
from rdja_msgs_py.conversions import stamp_from_ns, wrench_stamped
from rdja_msgs_py.names import ARM4M, BASE_FRAME


def test_the_load_is_taken_with_the_executor_standing_still(ros_domain: int, probe: Any) -> None:
    context = Context()
    rclpy.init(context=context, domain_id=ros_domain)
    node = Arm4mController(context=context)
    try:
        pub = probe.publisher(WrenchStamped, ARM4M.equilibrium_load, qos.SCHEDULED_INPUT)
        end = time.monotonic() + 10.0
        while pub.get_subscription_count() == 0:
            assert time.monotonic() < end, "the controller's load subscription did not match"
            time.sleep(0.01)
        pub.publish(wrench_stamped(stamp_from_ns(0), BASE_FRAME, force=(1.5, -0.5, 0.0)))
        end = time.monotonic() + 10.0
        while node.step.load != (1.5, -0.5):
            assert time.monotonic() < end, f"the load was not taken (held {node.step.load})"
            time.sleep(0.01)
    finally:
        node.destroy_node()
        context.try_shutdown()
