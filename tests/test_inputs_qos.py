"""User inputs reach the nodes from any publisher, and whole numbers set floating-point parameters.

A plain rclpy publisher (``create_publisher(T, topic, 10)``: reliable, volatile), what ``ros2 topic pub``
offers by default (reliable, transient local, depth 1) and, for the set-points, a best-effort publisher
each move the simulated joint or arm. Integers given at start-up (``-p Kd:=200``) and through
``/<node>/set_parameters`` are stored as floats, and the declared ranges still refuse what is outside.
Numbers: with no load the RDJ-DA output settles at q_d (eq. 42); the arm controller's set-points end at
the motor angles of the inverse problem for the equilibrium ([1m2b] eq. 13-21).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from typing import Any

import numpy as np
import pytest
from geometry_msgs.msg import PointStamped, WrenchStamped
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rdja_testing import Graph, Probe, Recorder
from sensor_msgs.msg import JointState

from rdja_description.arm.inverse import equilibrium_setpoints
from rdja_description.params import load_arm
from rdja_msgs_py.conversions import joint_state, point_stamped, read_joint_state, wrench_stamped
from rdja_msgs_py.names import ARM, ARM_ACTUATORS, BASE_FRAME, OUTPUT_FRAME, RDJA

pytestmark = pytest.mark.system

#: What ``ros2 topic pub`` offers by default.
TOPIC_PUB = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
BEST_EFFORT = QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT)
OUTPUT = 2                     # index of the output joint in rdja/sim/ground_truth


@pytest.fixture
def user(probe: Probe) -> Iterator[Any]:
    """A plain rclpy node of a user (in the probe's context; publishers need no spinning)."""
    import rclpy

    node = rclpy.create_node("plain_user", context=probe.node.context)
    yield node
    node.destroy_node()


def _publish_when_matched(probe: Probe, graph: Graph, pub: Any, msg: Any) -> None:
    probe.wait_matched(pub, 20.0, graph)
    pub.publish(msg)


def _settles(probe: Probe, graph: Graph, truth: Recorder, q_d: float, what: str,
             repeat: Callable[[], None] | None = None) -> None:
    """Wait for the output to settle at ``q_d``; ``repeat`` (a best-effort stream) is called every 0.1 s."""
    last = [0.0]

    def near() -> bool:
        if repeat is not None and time.monotonic() - last[0] > 0.1:
            last[0] = time.monotonic()
            repeat()
        recent = truth.messages[-50:]
        return len(recent) == 50 and all(abs(m.position[OUTPUT] - q_d) < 2e-3 for m in recent)
    probe.wait_for(near, 60.0, f"the output at q_d = {q_d} rad ({what}); last "
                   f"{truth.last().position[OUTPUT] if len(truth) else None}", graph)


def test_rdja_inputs_from_any_publisher_and_whole_number_gains(graph: Graph, probe: Probe, user: Any) -> None:
    truth = probe.subscribe(JointState, RDJA.sim_ground_truth)
    graph.start("rdja_drivers", "can_motor_driver", params={"simulate": True, "lockstep": True, "lockstep_wait": 2.0})
    graph.start("rdja_control", "spring_deflection_estimator")
    graph.start("rdja_control", "impedance_controller", params={"input_timeout": 2.0, "Kd": 200})   # -p Kd:=200
    commands = probe.subscribe(JointState, RDJA.actuator_commands)
    # Loads only once the controller commands: before its first command the torque-mode drives apply none.
    probe.wait_for(lambda: len(commands) > 200 and len(truth) > 200, 40.0, "the closed loop running", graph)
    got = probe.get_parameters("impedance_controller", ["Kd"])["Kd"]
    assert isinstance(got, float) and got == 200.0, f"Kd:=200 at start-up gave {got!r}"

    # sim/external_wrench from a plain publisher, then from ros2 topic pub's default QoS.
    for label, profile, tau in (("plain", 10, 1.0), ("transient local", TOPIC_PUB, 0.5)):
        pub = user.create_publisher(WrenchStamped, RDJA.sim_external_wrench, profile)
        _publish_when_matched(probe, graph, pub, wrench_stamped(probe.now(), OUTPUT_FRAME, torque=(0.0, 0.0, tau)))

        def applied(tau: float = tau) -> bool:
            return bool(truth.last().effort[OUTPUT] == tau)

        probe.wait_for(applied, 20.0, f"the {label} wrench applied", graph)
    zero = user.create_publisher(WrenchStamped, RDJA.sim_external_wrench, 10)
    _publish_when_matched(probe, graph, zero, wrench_stamped(probe.now(), OUTPUT_FRAME))
    probe.wait_for(lambda: truth.last().effort[OUTPUT] == 0.0, 20.0, "the load removed", graph)

    # reference from each kind of publisher: with no load the output settles at q_d.
    for label, profile, q_d in (("plain", 10, 0.04), ("transient local", TOPIC_PUB, -0.03),
                                ("best effort", BEST_EFFORT, 0.02)):
        pub = user.create_publisher(JointState, RDJA.reference, profile)
        _publish_when_matched(probe, graph, pub, joint_state(probe.now(), ("output",), position=(q_d,)))

        def again(pub: Any = pub, q_d: float = q_d) -> None:
            pub.publish(joint_state(probe.now(), ("output",), position=(q_d,)))

        # A best-effort sample may be lost by design (a stalled host drops it): the stream repeats it.
        _settles(probe, graph, truth, q_d, label, again if label == "best effort" else None)

    # Whole numbers through the parameter service: stored as floats; the range [Kd_min, Kd_max] still holds.
    ok = probe.set_parameters("impedance_controller", {"Kd": 150, "zeta": 1})
    assert all(r.successful for r in ok), [r.reason for r in ok]
    got = probe.get_parameters("impedance_controller", ["Kd", "zeta"])
    assert got == {"Kd": 150.0, "zeta": 1.0} and all(isinstance(v, float) for v in got.values()), got
    refused = probe.set_parameters("impedance_controller", {"Kd": 1000})[0]
    assert not refused.successful and refused.reason, refused
    assert probe.get_parameters("impedance_controller", ["Kd"])["Kd"] == 150.0


def test_arm_equilibrium_from_any_publisher(graph: Graph, probe: Probe, user: Any) -> None:
    p = load_arm("salvucci2013")
    commands = probe.subscribe(JointState, ARM.actuator_commands)
    graph.start("rdja_drivers", "can_motor_driver",
                params={"simulate": True, "hardware": "salvucci2013", "lockstep": True, "lockstep_wait": 2.0})
    graph.start("rdja_control", "arm_1m2b_controller", params={"co_contraction": 10})      # a whole number
    probe.wait_for(lambda: len(commands) > 100, 40.0, "the arm controller's set-points", graph)

    def commanded() -> np.ndarray:
        s = read_joint_state(commands.last(), ARM_ACTUATORS, require=("position",))
        assert s.position is not None
        return s.position

    for label, profile, xy in (("plain", 10, (1.02, 1.0)), ("transient local", TOPIC_PUB, (0.99, 1.01))):
        _, motors = equilibrium_setpoints(p, np.array(xy), 10.0)
        pub = user.create_publisher(PointStamped, ARM.equilibrium, profile)
        _publish_when_matched(probe, graph, pub, point_stamped(probe.now(), BASE_FRAME, (xy[0], xy[1], 0.0)))

        def at_set_points(motors: np.ndarray = motors) -> bool:
            return bool(np.allclose(commanded(), motors, atol=1e-9))

        probe.wait_for(at_set_points, 60.0,
                       f"set-points of the {label} equilibrium {xy} (motors {motors}, last {commanded()})", graph)
    ok = probe.set_parameters("arm_1m2b_controller", {"co_contraction": 20})[0]
    assert ok.successful, ok.reason
    assert probe.get_parameters("arm_1m2b_controller", ["co_contraction"]) == {"co_contraction": 20.0}
    assert not probe.set_parameters("arm_1m2b_controller", {"co_contraction": 1000})[0].successful
