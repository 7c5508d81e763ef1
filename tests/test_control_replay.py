"""The impedance controller as a function of its input stream: a replayed stream gives the same commands.

The logic is checked in-process through the controller's step object
(:class:`rdja_control.rdja.controller_step.ImpedanceStep`), deterministic and without DDS: two fresh steps
given the same stream and a live Kd change at the same sample agree bit for bit, and the change acts from
that sample. One DDS-level check runs the node in this process on a domain of its own, fed sample by
sample by a test node (every other pair in the opposite topic order, as DDS may deliver it), and verifies
that every command that arrived is the step's command for the samples the node answered: a host stall
may delay or cost a sample, never change an answer.
"""

from __future__ import annotations

import math
import time
from collections.abc import Iterator

import pytest
import rclpy
from builtin_interfaces.msg import Time
from geometry_msgs.msg import WrenchStamped
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rdja_testing import domain_lease
from sensor_msgs.msg import JointState

from rdja_control.nodes.impedance_controller import ImpedanceController
from rdja_control.rdja.controller_step import Command, ImpedanceStep
from rdja_control.rdja.estimator_step import JointEstimate
from rdja_control.rdja.prediction import StatePredictor
from rdja_control.rdja.ramp import GainTargets
from rdja_description.params import load_rdja
from rdja_description.rdja.model import RdjaModel
from rdja_msgs_py import qos
from rdja_msgs_py.conversions import joint_state, read_joint_state, stamp_from_ns, wrench_stamped
from rdja_msgs_py.names import OUTPUT_FRAME, RDJA, RDJA_ACTUATORS, RDJA_JOINTS

N_SAMPLES = 400
KD_CHANGE_AT = 100
MODEL = RdjaModel.from_params(load_rdja("nagai2011"))
PARAMS = load_rdja("nagai2011")


def stamp_to_ns(stamp: Time) -> int:
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def estimates(model: RdjaModel = MODEL) -> list[JointEstimate]:
    """A plausible estimator stream: the joint swinging under a slowly varying load, 1 kHz stamps."""
    J1, J2, K_r = model.J1, model.J2, model.K_r
    out = []
    for k in range(N_SAMPLES):
        t = 1000.0 + k * 1e-3
        q_A = (0.05 * math.sin(7.0 * t), 0.01 * math.sin(31.0 * t))
        v_A = (0.35 * math.cos(7.0 * t), 0.31 * math.cos(31.0 * t))
        q1, q2 = J1 * q_A[0], J2 * q_A[1]
        v1, v2 = J1 * v_A[0], J2 * v_A[1]
        out.append(JointEstimate(stamp_ns=1_000_000_000_000 + k * 1_000_000, q=q1 + q2, q1=q1, q2=q2, q_A2e=q_A[1],
                                 q_dot=v1 + v2, q1_dot=v1, q2_dot=v2, q_A2_dot=v_A[1], tau_E=1.5 * math.sin(3.0 * t),
                                 tau_1=0.0, tau_2=0.0, tau_A2k=-K_r * q_A[1]))
    return out


def fresh_step() -> ImpedanceStep:
    """The step of a fresh ``impedance_controller`` with its default parameters."""
    return ImpedanceStep(MODEL, GainTargets(Kd=PARAMS.Kd_min, zeta=PARAMS.zeta, zeta1=PARAMS.zeta1),
                         predictor=StatePredictor(MODEL, 1e-3, 1.5))


def step_through(samples: list[JointEstimate], change_Kd: bool = True) -> dict[int, tuple[float, float]]:
    step = fresh_step()
    out: dict[int, tuple[float, float]] = {}
    for k, e in enumerate(samples):
        if change_Kd and k == KD_CHANGE_AT:
            step.retarget(GainTargets(Kd=300.0, zeta=step.targets.zeta, zeta1=step.targets.zeta1))
        cmd = step.step(e)
        assert isinstance(cmd, Command), cmd
        out[e.stamp_ns] = (float(cmd.tau_Am[0]), float(cmd.tau_Am[1]))
    return out


def test_replayed_stream_gives_the_same_commands_bit_for_bit() -> None:
    samples = estimates()
    first = list(step_through(samples).values())
    second = list(step_through(samples).values())
    assert len(first) == len(second) == N_SAMPLES
    assert first == second
    # Without the change the commands agree up to it and differ after it: the change acted at that sample.
    unchanged = list(step_through(samples, change_Kd=False).values())
    assert unchanged[:KD_CHANGE_AT + 1] == first[:KD_CHANGE_AT + 1]
    assert all(a != b for a, b in zip(unchanged[KD_CHANGE_AT + 2:], first[KD_CHANGE_AT + 2:], strict=True))


def test_a_retarget_is_taken_up_at_the_next_sample_and_a_bad_one_changes_nothing() -> None:
    step = fresh_step()
    samples = estimates()
    step.step(samples[0])
    with pytest.raises(ValueError, match="K2"):
        step.retarget(GainTargets(Kd=2.0 * MODEL.K2, zeta=0.7, zeta1=0.7))
    assert not step.ramping and step.targets.Kd == PARAMS.Kd_min
    step.retarget(GainTargets(Kd=300.0, zeta=0.7, zeta1=0.7), ramp_time=0.01)
    assert step.ramping and step.law.gains.Kd == PARAMS.Kd_min   # nothing moves between samples
    for e in samples[1:13]:
        step.step(e)
    assert not step.ramping and step.law.gains.Kd == pytest.approx(300.0)


@pytest.fixture
def context() -> Iterator[Context]:
    with domain_lease() as domain:
        ctx = Context()
        rclpy.init(context=ctx, domain_id=domain)
        try:
            yield ctx
        finally:
            ctx.try_shutdown()


def _messages(e: JointEstimate) -> tuple[JointState, WrenchStamped]:
    stamp = stamp_from_ns(e.stamp_ns)
    js = joint_state(stamp, RDJA_JOINTS, position=(e.q, e.q1, e.q2, e.q_A2e),
                     velocity=(e.q_dot, e.q1_dot, e.q2_dot, e.q_A2_dot), effort=(e.tau_E, 0.0, 0.0, e.tau_A2k))
    return js, wrench_stamped(stamp, OUTPUT_FRAME, torque=(0.0, 0.0, e.tau_E))


def test_the_node_answers_what_arrives_as_the_step_does(context: Context) -> None:
    """Over DDS, both topic orders, a live Kd change: each command that came back is the step's, bit for bit."""
    samples = estimates()
    assert all(stamp_to_ns(_messages(e)[0].header.stamp) == e.stamp_ns for e in samples)
    controller = ImpedanceController(context=context, parameter_overrides=[Parameter("input_timeout", value=10.0)])
    feeder = rclpy.create_node("replay_feeder", context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(controller)
    executor.add_node(feeder)
    commands: dict[int, tuple[float, float]] = {}

    def on_command(msg: JointState) -> None:
        eff = read_joint_state(msg, RDJA_ACTUATORS, require=("effort",)).effort
        assert eff is not None
        commands[stamp_to_ns(msg.header.stamp)] = (float(eff[0]), float(eff[1]))
    feeder.create_subscription(JointState, RDJA.actuator_commands, on_command, qos.CONTROL)
    pub_js = feeder.create_publisher(JointState, RDJA.joint_states, qos.CONTROL)
    pub_w = feeder.create_publisher(WrenchStamped, RDJA.external_wrench, qos.CONTROL)
    changed_at: int | None = None
    try:
        deadline = time.monotonic() + 10.0
        while controller.count_publishers(RDJA.joint_states) < 1 or feeder.count_subscribers(RDJA.joint_states) < 1 \
                or controller.count_subscribers(RDJA.actuator_commands) < 1:
            executor.spin_once(timeout_sec=0.01)
            assert time.monotonic() < deadline, "discovery did not complete"
        for k, e in enumerate(samples):
            if k == KD_CHANGE_AT:
                result = controller.set_parameters([Parameter("Kd", value=300.0)])[0]
                assert result.successful, result.reason
                changed_at = e.stamp_ns
            js, w = _messages(e)
            for msg, pub in ((js, pub_js), (w, pub_w)) if k % 2 == 0 else ((w, pub_w), (js, pub_js)):
                pub.publish(msg)
            deadline = time.monotonic() + 5.0   # lockstep; a lost answer is skipped, not failed
            while e.stamp_ns not in commands and time.monotonic() < deadline:
                executor.spin_once(timeout_sec=0.01)
    finally:
        executor.shutdown()
        controller.destroy_node()
        feeder.destroy_node()
    # The step over the samples the node answered, the change before the first answered one at or after it.
    answered = [e for e in samples if e.stamp_ns in commands]
    assert len(answered) >= N_SAMPLES // 2, f"only {len(answered)} of {N_SAMPLES} samples answered"
    assert changed_at is not None
    step = fresh_step()
    changed = False
    for e in answered:
        if not changed and e.stamp_ns >= changed_at:
            step.retarget(GainTargets(Kd=300.0, zeta=step.targets.zeta, zeta1=step.targets.zeta1))
            changed = True
        cmd = step.step(e)
        assert isinstance(cmd, Command)
        got = commands[e.stamp_ns]
        assert got == (float(cmd.tau_Am[0]), float(cmd.tau_Am[1])), \
            f"sample {samples.index(e)}: node {got}, step {cmd.tau_Am.tolist()} ({len(answered)} answered)"
