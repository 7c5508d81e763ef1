"""The composed control loop (rdja_control.composed.loop), ROS-free: the real step objects, observers that
record what they are handed.

What must hold: one SYNC's update answers the sample with exactly the command the separate processes'
path gives (the same steps behind message parsing and stamp pairing, bit for bit); the driver's hold travels
with the sample to the controller's step; a dropped estimate answers nothing (but a pending zero command);
each step runs and each observer is handed its result holding its node's lock, the observers only after
the update; a step that raises fails its node and the loop answers nothing.
"""

from __future__ import annotations

import math
import threading
from typing import Any

import numpy as np
import pytest
from rclpy.serialization import serialize_message

from rdja_control.arm.estimator_step import ArmEstimate, ArmEstimatorStep
from rdja_control.arm.setpoint_step import ArmSetpointStep, MotorSample, Setpoints
from rdja_control.composed.loop import ArmLoop, RdjaLoop, Side
from rdja_control.nodes.impedance_part import joint_estimate
from rdja_control.rdja.controller_step import Command as ImpedanceCommand
from rdja_control.rdja.controller_step import ImpedanceStep
from rdja_control.rdja.estimator_step import ActuatorSample, JointEstimate, RdjaEstimatorStep
from rdja_control.rdja.prediction import StatePredictor
from rdja_control.rdja.ramp import GainTargets
from rdja_control.step import Drop
from rdja_description.arm.inverse import motor_angles_1m2b
from rdja_description.params import load_arm, load_rdja
from rdja_description.rdja.model import RdjaModel
from rdja_msgs_py.conversions import joint_state, read_joint_values, read_wrench_cdr, stamp_from_ns, wrench_stamped
from rdja_msgs_py.loop import FOLLOWING, Command, DriveHold, Floats, Sample
from rdja_msgs_py.names import OUTPUT_FRAME, RDJA_ACTUATORS, RDJA_JOINTS

MODEL = RdjaModel.from_params(load_rdja("nagai2011"))
ARM = load_arm("salvucci2013")
T0_NS = 1_798_000_000_123_000_000          # a wall-clock stamp (2026), 1 kHz from it
MS = 1_000_000


class Owner:
    """A node's hot path as the loop sees it: a lock, and the failures it was handed."""

    def __init__(self) -> None:
        self.lock = threading.RLock()
        self.failed: list[BaseException] = []

    def fail(self, exc: BaseException) -> None:
        self.failed.append(exc)

    def held(self) -> bool:
        return bool(self.lock._is_owned())  # type: ignore[attr-defined]  # (RLock's own test of its owner)


class Recorder:
    """An observer of either step: every call, and whether its owner's lock was held at it."""

    def __init__(self, owner: Owner, pending: Command | None = None) -> None:
        self.owner = owner
        self.calls: list[tuple[str, Any, bool]] = []
        self._pending = pending

    def estimated(self, out: Any, extra: Any) -> None:
        self.calls.append(("estimated", out, self.owner.held()))

    def controlled(self, out: Any, seconds: float = 0.0) -> None:
        self.calls.append(("controlled", out, self.owner.held()))

    def hold(self, hold: DriveHold) -> None:
        self.calls.append(("hold", hold, self.owner.held()))

    def driver_hold(self, why: str, done: str) -> None:
        self.calls.append(("driver_hold", (why, done), self.owner.held()))

    def pending(self) -> Command | None:
        cmd, self._pending = self._pending, None
        return cmd

    def pose_held(self, theta: Any) -> None:
        self.calls.append(("pose_held", tuple(theta), self.owner.held()))

    def kinds(self) -> list[str]:
        return [c[0] for c in self.calls]


def impedance_step() -> ImpedanceStep:
    return ImpedanceStep(MODEL, GainTargets(200.0, 0.7, 0.7), predictor=StatePredictor(MODEL, 1e-3, 1.5))


def sample(k: int, hold: DriveHold = FOLLOWING) -> Sample:
    """SYNC k of a joint swinging on its springs under a slow load (actuator side)."""
    t = k * 1e-3
    q_A = (0.05 * math.sin(7.0 * t), 0.01 * math.sin(31.0 * t))
    v_A = (0.35 * math.cos(7.0 * t), 0.31 * math.cos(31.0 * t))
    tau = (0.4 * math.sin(3.0 * t), -0.2 * math.cos(5.0 * t))
    return Sample(stamp=(T0_NS + k * MS) * 1e-9, position=Floats(q_A), velocity=Floats(v_A), effort=Floats(tau),
                  joint_position=Floats(()), joint_velocity=Floats(()), fresh=(True, True), hold=hold)


def rdja_loop(pending: Command | None = None) -> tuple[RdjaLoop, Recorder, Recorder]:
    est, ctl = Recorder(Owner()), Recorder(Owner(), pending)
    loop = RdjaLoop(Side(RdjaEstimatorStep(MODEL), est, est.owner), Side(impedance_step(), ctl, ctl.owner))
    return loop, est, ctl


def separate_path(samples: list[Sample]) -> list[tuple[float, ...]]:
    """The commands of the separate processes' path: the driver's actuator_states as CDR, parsed as the
    estimator parses it, its joint_states and external_wrench as CDR, parsed and paired as the controller
    does, through fresh steps."""
    est, ctl = RdjaEstimatorStep(MODEL), impedance_step()
    out: list[tuple[float, ...]] = []
    for s in samples:
        states = serialize_message(joint_state(stamp_from_ns(s.stamp_ns), RDJA_ACTUATORS, s.position, s.velocity,
                                               s.effort))
        v = read_joint_values(states, RDJA_ACTUATORS, require=("position", "velocity", "effort"))
        e = est.step(ActuatorSample(v.stamp, v.stamp_ns, v.position, v.velocity, v.effort))  # type: ignore[arg-type]
        assert isinstance(e, JointEstimate)
        stamp = stamp_from_ns(e.stamp_ns)
        joints = serialize_message(joint_state(stamp, RDJA_JOINTS, (e.q, e.q1, e.q2, e.q_A2e),
                                               (e.q_dot, e.q1_dot, e.q2_dot, e.q_A2_dot),
                                               (e.tau_E, e.tau_1, e.tau_2, e.tau_A2k)))
        wrench = serialize_message(wrench_stamped(stamp, OUTPUT_FRAME, torque=(0.0, 0.0, e.tau_E)))
        ns, _, torque = read_wrench_cdr(wrench, OUTPUT_FRAME)
        js = read_joint_values(joints, RDJA_JOINTS, require=("position", "velocity", "effort"))
        c = ctl.step(joint_estimate(js, float(torque[2]), ns))
        assert isinstance(c, ImpedanceCommand)
        out.append((float(c.tau_Am[0]), float(c.tau_Am[1])))
    return out


def test_the_loop_answers_each_sample_with_the_separate_paths_command_bit_for_bit() -> None:
    samples = [sample(k) for k in range(1, 601)]
    loop, est, ctl = rdja_loop()
    composed = []
    for s in samples:
        cmd = loop.update(s)
        assert cmd is not None and cmd.stamp_ns == s.stamp_ns        # the command answers this SYNC's sample
        composed.append(cmd.values)
        loop.observe()
    assert composed == separate_path(samples)
    assert max(abs(v) for c in composed for v in c) > 0.1             # the joint is commanded, not idle
    # every result handed to its observer, after the update, holding its node's lock
    assert est.kinds() == ["estimated"] * 600 and all(held for _, _, held in est.calls)
    assert ctl.kinds() == ["hold"] + ["controlled"] * 600 and all(held for _, _, held in ctl.calls)
    assert not est.owner.failed and not ctl.owner.failed


def test_the_drivers_hold_travels_with_the_sample_to_the_controllers_step() -> None:
    """A halt of SYNC 51 to 150: the step re-initialises at the balanced held pose at every held sample and
    follows again from the first sample that says so; the observer is told each change once."""
    halted = DriveHold(holding=True, reason="halted (quick stop)", hardware_id="nagai2011")
    loop, _, ctl = rdja_loop()
    step = loop.controller.step
    for k in range(1, 201):
        loop.update(sample(k, halted if 51 <= k <= 150 else FOLLOWING))
        loop.observe()
        if k == 100:
            assert step.driver_hold == "halted (quick stop)"
            ref = step.reference
            assert ref is not None and "while the driver holds (halted (quick stop))" in ref.source
    assert step.driver_hold == "" and step.driver_holds_seen == 1
    assert [c[1] for c in ctl.calls if c[0] == "hold"] == [FOLLOWING, halted, FOLLOWING]


def test_a_dropped_estimate_answers_nothing_but_a_pending_command() -> None:
    zero = Command((0.0, 0.0), 123)
    loop, est, ctl = rdja_loop(pending=zero)
    assert loop.update(sample(5)) is not None
    loop.observe()
    again = loop.update(sample(5))            # the same stamp again: stale, the estimator drops it
    loop.observe()
    assert again is zero                      # the input timeout's zero command, once
    assert loop.update(sample(5)) is None
    loop.observe()
    drops = [out for kind, out, _ in est.calls if kind == "estimated" and isinstance(out, Drop)]
    assert len(drops) == 2 and all(d.kind == "stale" for d in drops)
    assert ctl.kinds().count("controlled") == 1


def test_a_step_that_raises_fails_its_node_and_the_loop_answers_nothing() -> None:
    loop, est, ctl = rdja_loop()

    def broken(s: ActuatorSample) -> Any:
        raise RuntimeError("a bug in the estimator")

    loop.estimator.step.step = broken  # type: ignore[method-assign]
    assert loop.update(sample(1)) is None
    loop.observe()
    assert [str(e) for e in est.owner.failed] == ["a bug in the estimator"] and not ctl.owner.failed
    assert est.calls == [] and ctl.calls == []


def test_the_steps_run_holding_their_nodes_locks() -> None:
    loop, est, ctl = rdja_loop()
    seen = []
    for side, owner in ((loop.estimator, est.owner), (loop.controller, ctl.owner)):
        real = side.step.step

        def checked(x: Any, real: Any = real, owner: Owner = owner) -> Any:
            seen.append(owner.held())
            return real(x)
        side.step.step = checked  # type: ignore[method-assign,assignment]
    loop.update(sample(1))
    assert seen == [True, True]


def test_the_arm_loop_holds_the_first_pose_and_commands_the_set_points() -> None:
    """The first sample's joint angles are the pose held until an equilibrium arrives; the set-points start
    from the measured motor angles and move towards the pose's at 2 rad/s at most, as the separate path's."""
    theta = (0.3, 1.2)
    target = motor_angles_1m2b(ARM, np.array(theta), ARM.f_cc_min)
    motors = tuple(float(x) for x in target + np.array((0.05, -0.02, 0.03)))
    est, ctl = Recorder(Owner()), Recorder(Owner())
    setpoints = ArmSetpointStep(ARM, ARM.f_cc_min)
    loop = ArmLoop(Side(ArmEstimatorStep(ARM), est, est.owner), Side(setpoints, ctl, ctl.owner))
    reference = ArmSetpointStep(ARM, ARM.f_cc_min)
    reference.hold_pose(theta)
    first = None
    for k in range(1, 41):
        s = Sample(stamp=(T0_NS + k * MS) * 1e-9, position=Floats(motors), velocity=Floats((0.0,) * 3),
                   effort=Floats((0.0,) * 3), joint_position=Floats(theta), joint_velocity=Floats((0.0, 0.0)),
                   fresh=(True,) * 3)
        cmd = loop.update(s)
        loop.observe()
        t = float(s.stamp_ns // 1_000_000_000) + 1e-9 * float(s.stamp_ns % 1_000_000_000)
        expected = reference.step(MotorSample(t, s.stamp_ns, np.array(motors)))
        assert isinstance(expected, Setpoints) and cmd is not None
        assert cmd.values == tuple(expected.position.tolist()) and cmd.stamp_ns == s.stamp_ns
        first = first or cmd.values
    assert setpoints.target is not None and tuple(setpoints.target.theta) == theta
    assert [c for c in ctl.kinds() if c == "pose_held"] == ["pose_held"]
    forces = [out for kind, out, _ in est.calls if kind == "estimated"]
    assert len(forces) == 40 and all(isinstance(f, ArmEstimate) for f in forces)
    assert first == motors and cmd is not None               # from the measured motor angles, no jump
    assert cmd.values == pytest.approx(tuple(target), abs=1e-12)   # 0.05 rad at 2 rad/s: there after 25 ms
