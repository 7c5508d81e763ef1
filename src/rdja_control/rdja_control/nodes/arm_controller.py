"""arm_1m2b_controller and arm_4m_controller: equilibrium and stiffness level of an arm as motor set-points.

One node class serves both arms of [1m2b] Fig. 1 (:mod:`rdja_control.nodes.arm_kind`): ``arm_1m2b_controller``
under ``arm/`` (motors mono, flexor, extensor) and ``arm_4m_controller`` under ``arm4m/`` (flexor1,
extensor1, flexor2, extensor2: a pair on each joint, [1m2b] eq. 1-12), with the same parameters, inputs,
refusals and limits. What follows is said of the 1m2b arm; the 4m arm's pairs stand in for its SEA and pair.

``arm/equilibrium`` (PointStamped, base frame, x and y in m) is turned into joint angles (inverse
kinematics, elbow ``elbow``) and then into the motor angles alpha1, phi12, epsilon12 (rad) that make that
pose the arm's equilibrium with both bi-articular springs at the co-contraction force ``co_contraction``
(N, live, [5, 100] in Table I) and the SEA relaxed (:func:`rdja_description.arm.inverse.equilibrium_setpoints`).
Equilibrium and stiffness level are independent ([1m2b] section V): a co-contraction change moves the
flexor and extensor motors only, the equilibrium pose stays.

The set-points go out on ``arm/actuator_commands`` (mono, flexor, extensor: position), one per sample of
``arm/actuator_states`` (the drives' SYNC rate) and stamped with it, so the arm is commanded at the rate
the drives run at and a replayed stream gives the same set-points. They move towards their targets at no
more than ``max_motor_speed`` rad/s of message time: the three motors move together on the straight line
between the old and the new motor angles, which at a fixed co-contraction passes through equilibria only.
Samples that are not later than the last one are dropped (counted in the diagnostics).

An unreachable or near-singular target is refused with a warning (and a WARN on /diagnostics) and the last
valid one is kept: near-singular is |theta2| within ``singularity_margin`` (default 1 deg, the README's
theta2 in [1, 179] deg) of 0 or 180 deg. So is one whose move could swing a joint beyond its URDF limits:
the links hang on the springs and swing past a moving equilibrium, by up to the overshoot margin of
:mod:`rdja_description.arm.overshoot` (eq. 4, from the joint states measured on ``arm/joint_states``, at
the co-contraction and ``max_motor_speed``); a ``co_contraction`` or ``max_motor_speed`` whose move no
longer fits is refused with the reason likewise (:class:`~rdja_control.arm.reach_guard.ReachGuard`).
While the driver's ``safety`` status on /diagnostics says it holds the drives (a stop), the set-points
follow the measured motors; after the recovery the arm moves back to its equilibrium from there, slowed
until that move's reach fits. The stamps follow :mod:`rdja_control.setpoint_gate`: 0 (an unset header, as
``ros2 topic pub`` sends it) is now; an equilibrium stamped more than 0.5 s ahead of the node's clock, or older
than the last one accepted, is refused, and a refusal changes nothing. Until
the first equilibrium arrives the controller holds the pose measured on ``arm/joint_states`` when it
started (and sends nothing before it has one); the set-points start from the motor angles measured on
``arm/actuator_states``, so the first one does not jump.

The node is parse -> step -> publish around :class:`rdja_control.arm.setpoint_step.ArmSetpointStep`
(targets are immutable and swapped in one assignment, so a change never holds a lock across a cycle);
:class:`SetpointPart` publishes and counts its results and gets only what it uses (the publisher, the
logger). Built with ``composed=True`` (the composed container) the node subscribes neither
``arm/actuator_states`` nor ``arm/joint_states``: :meth:`ArmController.loop_side` hands the container's loop
(:mod:`rdja_control.composed.loop`) the step, the part as its observer and the node's hot path, and the
loop takes the pose to hold from the first sample's joint angles.

The equilibrium load (``arm/equilibrium_load``, WrenchStamped, base frame, force x and y in N): the
external end-effector force the equilibrium is held against (a payload, a push the arm is to resist
without giving way: :mod:`rdja_control.arm.setpoint_step`): the springs then hold the target pose against
it with each pair's slacker spring at the co-contraction force. Stamp 0 acts at once; a stamp ahead of the
drive samples (at most 1 s) acts from the first sample at or after it, as a stamped ``sim/external_wrench``
acts on the simulated plant; any other acts at once. It is taken on the node's hot path (as the simulated
plant takes ``sim/external_wrench``), not by its executor, whose latency on a loaded host would hold a load
after its stamp while the force it declares already acts. A load that needs a motor beyond its torque limit at
the target is refused with the reason (as a target or a co-contraction that cannot hold the load in force).

``damping_time`` (s, live, default 0: off) damps the arm through its equilibrium: theta_eq = theta_target −
damping_time theta', theta' from ``arm/joint_states`` (composed: the sample's joints), so the springs add
−damping_time Kj theta' (each mode damped at ζ = damping_time ω / 2; the statics unchanged), bounded on a
stiff mode by the sampled loop's stability with its one-SYNC delay (:mod:`rdja_control.arm.damping`; the
diagnostics give the damping time per mode in use).

The diagnostics give the predicted joint and Cartesian stiffness at the target (eq. 22-28), its condition
number (eq. 30), |FSmin| at the current co-contraction (Appendix A), the accepted move's overshoot margin
and reach, and the load held.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any, Literal

import numpy as np
import numpy.typing as npt
from geometry_msgs.msg import PointStamped, WrenchStamped
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState

from rdja_control.arm.force import fsmin
from rdja_control.arm.reach_guard import ReachGuard
from rdja_control.arm.setpoint_step import SINGULARITY_MARGIN, ArmSetpointStep, MotorSample, Setpoints
from rdja_control.composed.loop import Side
from rdja_control.nodes.arm_kind import ARM_1M2B, ARM_4M, ArmKind
from rdja_control.nodes.driver_watch import watch_own_driver
from rdja_control.setpoint_gate import SetpointGate
from rdja_control.step import Drop
from rdja_description.arm.kinematics import UnreachableError, jacobian
from rdja_description.arm.stiffness import cartesian_stiffness, condition_number
from rdja_description.arm.structure import ArmStructure
from rdja_description.params import ArmParams, load_arm
from rdja_msgs_py import qos
from rdja_msgs_py.conversions import (
    MessageError,
    diagnostic_status,
    read_joint_state_cdr,
    read_joint_values,
    read_point,
    read_wrench_cdr,
)
from rdja_msgs_py.hotpath import HotPath
from rdja_msgs_py.inputs import subscribe_input
from rdja_msgs_py.loop import DriveHold
from rdja_msgs_py.names import ARM_JOINTS, BASE_FRAME, Topics
from rdja_msgs_py.node_support import (
    StartupError,
    accept_whole_numbers,
    descriptor,
    float_reason,
    refuse,
    run_node,
    stamp_reason,
)
from rdja_msgs_py.publishing import DiagnosticsPublisher, JointStateOut, format_vector

__all__ = ["NODE_NAME", "NODE_NAME_4M", "Arm4mController", "ArmController", "SetpointPart", "main", "main_4m"]

NODE_NAME = ARM_1M2B.controller
NODE_NAME_4M = ARM_4M.controller

Vec = npt.NDArray[np.float64]


class SetpointPart:
    """The results of the set-point step: published on ``<arm>/actuator_commands``, or counted and logged as a
    dropped ``<arm>/actuator_states`` sample; ``pub``: the command publisher, ``logger``: the node's."""

    def __init__(self, pub: JointStateOut, logger: Any, topics: Topics) -> None:
        self.pub, self.logger, self.topics = pub, logger, topics
        self.dropped = 0

    def drop(self, what: str, why: object) -> None:
        self.dropped += 1
        self.logger.warning(f"dropped {what}: {why}", throttle_duration_sec=2.0)

    def controlled(self, out: Setpoints | Drop) -> None:
        if isinstance(out, Drop):
            self.drop(self.topics.actuator_states, out.reason)
            return
        self.pub.publish(out.stamp_ns, position=out.position.tolist())

    def driver_hold(self, why: str, done: str) -> None:
        """The driver's hold began (``why``) or ended (``done``: what the step did then), for the log."""
        self.logger.info(f"the driver holds the drives ({why}): the set-points follow the motors" if why
                         else f"the driver follows commands again; {done or 'holding the target'}")

    def pose_held(self, theta: Sequence[float]) -> None:
        self.logger.info(f"holding the measured pose theta = ({math.degrees(theta[0]):.2f}, "
                         f"{math.degrees(theta[1]):.2f}) deg until an equilibrium arrives")


class ArmController(Node):
    """Motor set-points of the 1m2b arm (with ``kind``, the 4m arm's) for an end-effector equilibrium and stiffness.

    The arm is its :class:`~rdja_control.nodes.arm_kind.ArmKind` (see the module)."""

    def __init__(self, *, composed: bool = False, kind: ArmKind = ARM_1M2B, **kwargs: Any) -> None:
        super().__init__(kind.controller, **kwargs)
        accept_whole_numbers(self)
        self.kind = kind
        topics = kind.topics
        d = self.declare_parameter
        self.parameter_set: str = d("parameter_set", kind.parameter_set, descriptor(
            "Parameter set of the arm (a preset name of rdja_description or a YAML path).", read_only=True)).value
        try:
            self.p = p = load_arm(self.parameter_set, structure=kind.label)
        except ValueError as exc:
            raise StartupError(f"parameter_set: {exc}") from exc
        f_cc = float(d("co_contraction", p.f_cc_min, descriptor(
            "Co-contraction force of the antagonistic pairs, N: the end-effector stiffness level.",
            low=p.f_cc_min, high=p.f_cc_max)).value)
        elbow = d("elbow", "positive", descriptor(
            "Elbow branch of the inverse kinematics: 'positive' (theta2 > 0) or 'negative'.", read_only=True,
            constraints="positive | negative")).value
        if elbow not in ("positive", "negative"):
            raise StartupError(f"elbow must be 'positive' or 'negative', got {elbow!r}")
        branch: Literal["positive", "negative"] = "positive" if elbow == "positive" else "negative"
        max_speed = float(d("max_motor_speed", 2.0, descriptor(
            "Largest set-point speed of any motor, rad/s.", low=0.01, high=100.0)).value)
        diag_period = float(d("diagnostic_period", 1.0, descriptor(
            "Seconds between /diagnostics messages.", low=0.05, high=60.0, read_only=True)).value)
        max_interval = float(d("max_interval", 0.01, descriptor(
            "Longest sample interval (s) a set-point step is rate-limited over; a longer gap moves no further.",
            low=1e-4, high=1.0)).value)
        margin = float(d("singularity_margin", SINGULARITY_MARGIN, descriptor(
            "Closest |theta2| to a singularity (0 or pi) of an accepted equilibrium, rad (default 1 deg).",
            low=1e-3, high=math.pi / 4)).value)
        damping = float(d("damping_time", 0.0, descriptor(
            "Damping through the equilibrium, s: theta_eq = theta_target - damping_time theta' (0: off).",
            low=0.0, high=1.0)).value)
        try:
            self.step = ArmSetpointStep(p, f_cc, elbow=branch, max_speed=max_speed, max_interval=max_interval,
                                        singularity_margin=margin, guard=_reach_guard(p, kind.structure),
                                        structure=kind.label, source=topics.equilibrium, damping_time=damping)
        except ValueError as exc:
            raise StartupError(f"co_contraction: {exc}") from exc
        self.load_refused = 0
        self.refused = 0
        #: The stamp rules of arm/equilibrium (0 is now, none far ahead, none older than the last taken).
        self.equilibrium_gate = SetpointGate("equilibrium")
        self.last_refusal = ""
        self.recent_refusal = False

        self.part = SetpointPart(JointStateOut(self, topics.actuator_commands, kind.actuators), self.get_logger(),
                                 topics)
        # The drive samples and the loads are served by the hot path's thread; everything else by the executor,
        # holding its lock.
        self.hot_path = hot = HotPath(self, "samples")
        subscribe_input(self, PointStamped, topics.equilibrium, hot.locked(self._on_equilibrium), best_effort=True)
        # A load is a schedule, stamped ahead: every message of a burst must arrive, as sim/external_wrench's, and
        # on the hot path as the simulated plant takes sim/external_wrench: through the executor a loaded host
        # delivered a load after its stamp while the plant's force acted on time (the arm, unheld, ran off).
        hot.subscribe(WrenchStamped, topics.equilibrium_load, self._on_load, qos.SCHEDULED_INPUT, raw=True)
        # Separate processes: the measured joints (the pose to hold until an equilibrium arrives, and the state a
        # move starts from), the drive samples and this controller's own driver's hold; composed, the loop hands
        # them over with every sample (rdja_control.composed.loop.ArmLoop).
        self._joints: bytes | None = None
        if not composed:
            hot.subscribe(JointState, topics.joint_states, self._on_joint_states, qos.CONTROL, raw=True)
            hot.subscribe(JointState, topics.actuator_states, self._on_actuator_states, qos.CONTROL, raw=True)
            watch_own_driver(self, topics.actuator_commands, self._on_hold, hot.locked)
        self.diagnostics = DiagnosticsPublisher(self)
        self.add_on_set_parameters_callback(hot.locked(self._check_parameters))
        self.add_post_set_parameters_callback(hot.locked(self._apply_parameters))
        self.create_timer(diag_period, hot.locked(self._publish_diagnostics))
        self.get_logger().info(f"{p.name} ({kind.label}): co-contraction {f_cc:g} N, set-points at most "
                               f"{max_speed:g} rad/s per motor, one per {topics.actuator_states} sample")
        hot.start()

    def destroy_node(self) -> None:
        self.hot_path.stop()
        super().destroy_node()

    def loop_side(self) -> Side[ArmSetpointStep, SetpointPart]:
        """For the composed loop: the step, the part as its observer, the node's hot path."""
        return Side(self.step, self.part, self.hot_path)

    # ---------------------------------------------------------------------------------- parameters

    def _check_parameters(self, params: Sequence[Parameter]) -> SetParametersResult:
        for prm in params:
            if prm.name == "co_contraction":
                why = float_reason("co_contraction", prm.value, low=self.p.f_cc_min, high=self.p.f_cc_max, unit="N")
                if why:
                    return refuse(why)
                self._measure()
                try:
                    self.step.check_co_contraction(float(prm.value))
                except ValueError as exc:
                    return refuse(f"co_contraction {float(prm.value):g} N: {exc}")
            elif prm.name == "max_motor_speed":
                why = float_reason("max_motor_speed", prm.value, low=0.0, low_open=True, unit="rad/s")
                if why:
                    return refuse(why)
                self._measure()
                try:
                    self.step.check_speed(float(prm.value))
                except ValueError as exc:
                    return refuse(f"max_motor_speed {float(prm.value):g} rad/s: {exc}")
            elif prm.name == "singularity_margin":
                why = float_reason("singularity_margin", prm.value, low=0.0, low_open=True, high=math.pi / 4,
                                   unit="rad")
                if why:
                    return refuse(why)
            elif prm.name == "damping_time":
                why = float_reason("damping_time", prm.value, low=0.0, high=1.0, unit="s")
                if why:
                    return refuse(why)
        return SetParametersResult(successful=True)

    def _apply_parameters(self, params: Sequence[Parameter]) -> None:
        for prm in params:
            if prm.name == "co_contraction":
                self.step.set_co_contraction(float(prm.value))
                self.get_logger().info(f"co-contraction {self.step.f_cc:g} N")
            elif prm.name == "max_motor_speed":
                self.step.max_speed = float(prm.value)
            elif prm.name == "max_interval":
                self.step.max_interval = float(prm.value)
            elif prm.name == "singularity_margin":
                self.step.singularity_margin = float(prm.value)
            elif prm.name == "damping_time":
                self.step.damping_time = float(prm.value)

    # ---------------------------------------------------------------------------------- inputs

    def _on_equilibrium(self, msg: PointStamped) -> None:
        try:
            now = self.get_clock().now().nanoseconds
            admission = self.equilibrium_gate.judge(msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec,
                                                    now)
            if admission.reason:
                raise MessageError(admission.reason)
            xyz = read_point(msg, BASE_FRAME)
            self._measure()
            target = self.step.set_equilibrium(xyz[:2])
            self.equilibrium_gate.take(admission, now)
        except (MessageError, UnreachableError, ValueError) as exc:
            self.refused += 1
            self.recent_refusal = True
            self.last_refusal = f"equilibrium refused, keeping the last valid one: {exc}"
            self.get_logger().warning(self.last_refusal)
            return
        theta = target.theta
        reach = self.step.reach
        self.get_logger().info(f"equilibrium ({xyz[0]:.4f}, {xyz[1]:.4f}) m: theta = "
                               f"({math.degrees(theta[0]):.2f}, {math.degrees(theta[1]):.2f}) deg" + (
                                   "" if reach is None else f"; the move may swing the joints over "
                                   f"[{reach.low[0]:.3f}, {reach.high[0]:.3f}] and [{reach.low[1]:.3f}, "
                                   f"{reach.high[1]:.3f}] rad (overshoot margins {reach.margin[0]:.3f}, "
                                   f"{reach.margin[1]:.3f} rad)"))

    def _on_load(self, data: bytes) -> None:
        """The equilibrium load (hot path): held from its stamp (ahead of the samples) or at once; a refusal
        changes nothing."""
        try:
            ns, force, _ = read_wrench_cdr(data, BASE_FRAME)
            self.step.set_load(force[:2], ns or None)
        except (MessageError, ValueError) as exc:
            self.load_refused += 1
            self.recent_refusal = True
            self.last_refusal = f"equilibrium load refused, keeping the last valid one: {exc}"
            self.get_logger().warning(self.last_refusal, throttle_duration_sec=2.0)

    def _on_joint_states(self, data: bytes) -> None:
        """The measured joints (hot path): kept, and read when a move is checked (:meth:`_measure`); the
        first one is the pose to hold until a target arrives; with damping, every one gives the joint speed."""
        self._joints = data
        if self.step.damping_time > 0.0:
            try:
                joints = read_joint_state_cdr(data, ARM_JOINTS, require=("position",))
            except MessageError:
                pass                       # (counted when the reach guard reads it)
            else:
                assert joints.position is not None
                self.step.observe_joints(joints.stamp, joints.position)
        if self.step.target is None:
            s = self._measure()
            if s is not None:
                self.step.hold_pose(s)
                self.part.pose_held(s)

    def _measure(self) -> tuple[float, float] | None:
        """The latest <arm>/joint_states into the reach guard (a move is checked from it): its angles, rad."""
        data = self._joints
        if data is None:
            return None
        try:
            s = read_joint_values(data, ARM_JOINTS, require=("position", "velocity"))
        except MessageError as exc:
            self.part.drop(self.kind.topics.joint_states, exc)
            return None
        position, velocity = s.position, s.velocity
        assert position is not None and velocity is not None         # (required)
        if self.step.guard is not None:
            self.step.guard.measure(position, velocity)
        return position[0], position[1]

    def _on_hold(self, hold: DriveHold) -> None:
        """Separate processes: the hold of this controller's own driver, from its safety status (while it holds
        the drives, the set-points follow the motors)."""
        if hold.holding == self.step.held:
            return
        self._measure()
        self.part.driver_hold(hold.reason, self.step.driver_holds(hold.reason))

    def _on_actuator_states(self, data: bytes) -> None:
        """One set-point step per drive sample: towards the target, rate limited over the sample interval."""
        try:
            s = read_joint_state_cdr(data, self.kind.actuators, require=("position",))
        except MessageError as exc:
            self.part.drop(self.kind.topics.actuator_states, exc)
            return
        assert s.position is not None
        why = stamp_reason(s.stamp_ns)
        if why:
            self.part.drop(self.kind.topics.actuator_states, why)
            return
        out = self.step.step(MotorSample(s.stamp, s.stamp_ns, s.position))
        if out is not None:
            self.part.controlled(out)

    # ---------------------------------------------------------------------------------- output

    def _publish_diagnostics(self) -> None:
        p = self.p
        st = self.step
        joints = self.kind.topics.joint_states
        values: dict[str, object] = {"co_contraction_N": st.f_cc,
                                     "target_source": f"waiting for {joints}" if st.target is None
                                     else st.target.source,
                                     "refused_targets": self.refused, "dropped_inputs": self.part.dropped,
                                     "max_motor_speed_rad_s": st.max_speed, "equilibrium_load_N": format_vector(
                                         st.load), "refused_loads": self.load_refused + st.load_skipped,
                                     "damping_time_s": st.damping_time,
                                     "damping_time_per_mode_s": format_vector(st.damping_taus)}
        level, message = "ok", "holding the equilibrium"
        target = st.target_motors()
        if st.target is None or target is None:
            level, message = "stale", f"waiting for {joints} to hold the current pose"
        else:
            th = st.target.theta
            values["equilibrium_xy_m"] = format_vector(st.target.xy)
            reach = st.reach
            if reach is not None:
                values["overshoot_margin_rad"] = format_vector(reach.margin)
                values["reach_low_rad"] = format_vector(reach.low)
                values["reach_high_rad"] = format_vector(reach.high)
            values["set_point_speed_rad_s"] = st.speed
            values["theta_target_rad"] = format_vector(th)
            values["motor_targets_rad"] = format_vector(target)
            if st.setpoint is not None:
                values["motor_setpoints_rad"] = format_vector(st.setpoint)
                if float(np.max(np.abs(st.setpoint - target))) > 1e-9:
                    message = "moving to the equilibrium"
            Kj = self.kind.structure.joint_stiffness(p, th, st.structure.motor_angles(p, th, st.f_cc))
            values["joint_stiffness_Nm_rad"] = format_vector(Kj.ravel())
            try:
                K = cartesian_stiffness(Kj, jacobian(p, th))
                values["cartesian_stiffness_N_m"] = format_vector(K.ravel())
                values["stiffness_condition_number"] = condition_number(K)
                values["fsmin_N"] = fsmin(p, th, self.kind.label, st.f_cc)[0]
            except ValueError as exc:
                level, message = "warn", f"at a singular pose: {exc}"
        if self.recent_refusal:
            level, message = "warn", self.last_refusal
            self.recent_refusal = False
        self.diagnostics.publish([diagnostic_status(
            f"{self.get_name()}: {self.kind.label}", self.parameter_set, level, message, values)])


class Arm4mController(ArmController):
    """Motor set-points of the 4m arm for an end-effector equilibrium and stiffness (kind ARM_4M)."""

    def __init__(self, *, composed: bool = False, **kwargs: Any) -> None:
        super().__init__(composed=composed, kind=ARM_4M, **kwargs)


def _reach_guard(p: ArmParams, structure: ArmStructure) -> ReachGuard:
    """The guard of the arm's moves: its overshoot model and the joints' URDF position limits."""
    try:
        return ReachGuard.of_arm(p, structure)
    except ValueError as exc:
        raise StartupError(str(exc)) from exc


def main(args: Sequence[str] | None = None) -> int:
    """``ros2 run rdja_control arm_1m2b_controller``."""
    return run_node(ArmController, NODE_NAME, args)


def main_4m(args: Sequence[str] | None = None) -> int:
    """``ros2 run rdja_control arm_4m_controller``."""
    return run_node(Arm4mController, NODE_NAME_4M, args)


if __name__ == "__main__":
    raise SystemExit(main())
