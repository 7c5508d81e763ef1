"""The impedance controller as a function of its input stream: a replayed stream gives the same commands.

The controller node runs in this process on a domain of its own, fed sample by sample over DDS by a test
node, the commands collected from ``rdja/actuator_commands``. Two fresh controllers get the same stream —
the second with every other pair in the opposite topic order, as DDS may deliver it — and a live Kd
change at the same sample: the commands agree bit for bit.
"""

from __future__ import annotations

import math
import time
from collections.abc import Iterator

import pytest
import rclpy
from geometry_msgs.msg import WrenchStamped
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rdja_testing import domain_lease
from sensor_msgs.msg import JointState

from rdja_control.nodes.impedance_controller import ImpedanceController
from rdja_description.params import load_rdja
from rdja_description.rdja.model import RdjaModel
from rdja_msgs_py import qos
from rdja_msgs_py.conversions import joint_state, read_joint_state, seconds_to_stamp, wrench_stamped
from rdja_msgs_py.names import OUTPUT_FRAME, RDJA, RDJA_ACTUATORS, RDJA_JOINTS

N_SAMPLES = 400
KD_CHANGE_AT = 100


@pytest.fixture
def context() -> Iterator[Context]:
    with domain_lease() as domain:
        ctx = Context()
        rclpy.init(context=ctx, domain_id=domain)
        try:
            yield ctx
        finally:
            ctx.try_shutdown()


def stream(model: RdjaModel) -> list[tuple[JointState, WrenchStamped]]:
    """A plausible estimator stream: the joint swinging under a slowly varying load, 1 kHz stamps."""
    J1, J2, K_r = model.J1, model.J2, model.K_r
    out = []
    for k in range(N_SAMPLES):
        t = 1000.0 + k * 1e-3
        q_A = (0.05 * math.sin(7.0 * t), 0.01 * math.sin(31.0 * t))
        v_A = (0.35 * math.cos(7.0 * t), 0.31 * math.cos(31.0 * t))
        q1, q2 = J1 * q_A[0], J2 * q_A[1]
        v1, v2 = J1 * v_A[0], J2 * v_A[1]
        tau_A2k = -K_r * q_A[1]
        tau_E = 1.5 * math.sin(3.0 * t)
        stamp = seconds_to_stamp(t)
        js = joint_state(stamp, RDJA_JOINTS, position=(q1 + q2, q1, q2, q_A[1]),
                         velocity=(v1 + v2, v1, v2, v_A[1]), effort=(tau_E, 0.0, 0.0, tau_A2k))
        out.append((js, wrench_stamped(stamp, OUTPUT_FRAME, torque=(0.0, 0.0, tau_E))))
    return out


def run(context: Context, samples: list[tuple[JointState, WrenchStamped]], swap_every: int,
        change_Kd: bool = True) -> list[tuple[float, float]]:
    """Commands of a fresh controller for ``samples``; every ``swap_every``-th pair joint_states first."""
    controller = ImpedanceController(context=context)
    feeder = rclpy.create_node("replay_feeder", context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(controller)
    executor.add_node(feeder)
    commands: list[JointState] = []
    feeder.create_subscription(JointState, RDJA.actuator_commands, commands.append, qos.CONTROL)
    pub_js = feeder.create_publisher(JointState, RDJA.joint_states, qos.CONTROL)
    pub_w = feeder.create_publisher(WrenchStamped, RDJA.external_wrench, qos.CONTROL)
    try:
        deadline = time.monotonic() + 10.0
        while controller.count_publishers(RDJA.joint_states) < 1 or feeder.count_subscribers(RDJA.joint_states) < 1 \
                or controller.count_subscribers(RDJA.actuator_commands) < 1:
            executor.spin_once(timeout_sec=0.01)
            assert time.monotonic() < deadline, "discovery did not complete"
        for k, (js, w) in enumerate(samples):
            if change_Kd and k == KD_CHANGE_AT:
                result = controller.set_parameters([Parameter("Kd", value=300.0)])[0]
                assert result.successful, result.reason
            if swap_every and k % swap_every == 0:
                pub_js.publish(js)
                pub_w.publish(w)
            else:
                pub_w.publish(w)
                pub_js.publish(js)
            deadline = time.monotonic() + 5.0
            while len(commands) < k + 1:
                executor.spin_once(timeout_sec=0.01)
                assert time.monotonic() < deadline, f"no command for sample {k}"
    finally:
        executor.shutdown()
        controller.destroy_node()
        feeder.destroy_node()
    out = []
    for c in commands:
        eff = read_joint_state(c, RDJA_ACTUATORS, require=("effort",)).effort
        assert eff is not None
        out.append((float(eff[0]), float(eff[1])))
    return out


def test_replayed_stream_gives_the_same_commands_bit_for_bit(context: Context) -> None:
    model = RdjaModel.from_params(load_rdja("nagai2011"))
    samples = stream(model)
    first = run(context, samples, swap_every=0)
    second = run(context, samples, swap_every=2)
    assert len(first) == len(second) == N_SAMPLES
    assert first == second
    # Without the change the commands agree up to it and differ after it: the change acted at that sample.
    unchanged = run(context, samples, swap_every=0, change_Kd=False)
    assert unchanged[:KD_CHANGE_AT + 1] == first[:KD_CHANGE_AT + 1]
    assert all(a != b for a, b in zip(unchanged[KD_CHANGE_AT + 2:], first[KD_CHANGE_AT + 2:], strict=True))
