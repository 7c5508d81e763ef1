"""spring_deflection_estimator: joint-space state, spring torques and external load from the drives.

``mechanism:=rdja`` (default, parameter set ``nagai2011``): from ``rdja/actuator_states`` (actuator1,
actuator2: q_Ai rad, q_Ai' rad/s, tau_Ami N m on the actuator side)

* q1 = J1 q_A1, q2 = J2 q_A2, q = q1 + q2 (eq. 17-18), and their velocities at the sample time from the
  model-based velocity filter of :mod:`rdja_control.rdja.observer` (cutoff ``velocity_cutoff`` Hz; the
  drives' velocity, a position difference over the SYNC interval with ``velocity_source:=difference``, is
  half an interval old and moved to the sample time with the model's acceleration);
* the spring deflection q_A2e = q_A2 - ``spring_zero`` and torque tau_A2k = -K_r q_A2e (eq. 39);
* the external torque tau_E at the output from the generalised-momentum observer of
  :mod:`rdja_control.rdja.observer` (bandwidth ``observer_bandwidth`` rad/s, default 2000 rad/s, ten times the
  highest natural frequency of the output), or from the WrenchStamped
  topic ``torque_sensor_topic`` (torque.z) when that is set.

It publishes ``rdja/external_wrench`` (torque.z = tau_E, frame ``output``) and then ``rdja/joint_states``
of the same sample, both stamped with the actuator_states stamp. joint_states names output, q1, q2,
spring: position (q, q1, q2, q_A2e) rad, velocity (q', q1', q2', q_A2') rad/s, effort (tau_E,
tau_Am1 / J1, (tau_Am2 + tau_A2k) / J2, tau_A2k) N m (the output's external torque; each actuator's torque
seen at the output joint; the spring torque about pulley A2).

``~/calibrate_spring_zero`` (std_srvs/Trigger) sets ``spring_zero`` from the last
``calibration_window`` s at rest (see :func:`rdja_control.rdja.observer.static_spring_zero`).

``mechanism:=arm`` (parameter set ``salvucci2013``): from ``arm/actuator_states`` (mono, flexor,
extensor: motor angles alpha1, phi12, epsilon12) and ``arm/joint_states`` (joint1, joint2: measured
theta) of the same stamp, the spring elongations, forces and joint torques T ([1m2b] eq. 13-19), and the
end-effector force F = J⁻ᵀ T on ``arm/end_effector_wrench`` (the force the springs exert through the end
effector, frame ``base_link``); joint and Cartesian stiffness (eq. 22-28) in the diagnostics.
``mechanism:=arm4m`` (parameter set ``salvucci2013_4m``): the 4m arm alike, under ``arm4m/`` (flexor1,
extensor1, flexor2, extensor2: motor angles phi1, epsilon1, phi2, epsilon2; [1m2b] eq. 1-12).

Malformed samples (NaN, wrong names or lengths) and stale ones (a stamp not later than the last one
accepted) are dropped, counted, logged and reported on /diagnostics.

The node is parse -> step -> publish: the per-sample work is
:class:`rdja_control.rdja.estimator_step.RdjaEstimatorStep` and
:class:`rdja_control.arm.estimator_step.ArmEstimatorStep`, driven by the node parts
:mod:`rdja_control.nodes.estimator_rdja` and :mod:`rdja_control.nodes.estimator_arm`, which get what they use
(the parameter declaration, their publishers, the drop/count book, the logger), not the node. Built with
``composed=True`` (the composed container) the node subscribes no per-sample topic: :meth:`loop_side` hands
the container's loop (:mod:`rdja_control.composed.loop`) the part's step, the part as the step's observer
and the node's hot path.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import Any

from geometry_msgs.msg import WrenchStamped
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from rdja_control.composed.loop import Side
from rdja_control.nodes.arm_kind import arm_kind
from rdja_control.nodes.estimator_arm import ArmPart
from rdja_control.nodes.estimator_rdja import RdjaPart
from rdja_control.nodes.input_book import Accepted, InputBook
from rdja_msgs_py import qos
from rdja_msgs_py.conversions import diagnostic_status
from rdja_msgs_py.hotpath import HotPath
from rdja_msgs_py.names import BASE_FRAME, OUTPUT_FRAME, RDJA, RDJA_JOINTS
from rdja_msgs_py.node_support import (
    NodeClock,
    StartupError,
    accept_whole_numbers,
    descriptor,
    float_reason,
    refuse,
    run_node,
)
from rdja_msgs_py.publishing import DiagnosticsPublisher, JointStateOut, TorqueOut

__all__ = ["NODE_NAME", "SpringDeflectionEstimator", "main"]

NODE_NAME = "spring_deflection_estimator"
PRESETS = {"rdja": "nagai2011", "arm": "salvucci2013", "arm4m": "salvucci2013_4m"}

class SpringDeflectionEstimator(Node):
    """The estimator node for one RDJ-DA joint, one 1m2b arm or one 4m arm (parameter ``mechanism``)."""

    def __init__(self, *, composed: bool = False, **kwargs: Any) -> None:
        super().__init__(NODE_NAME, **kwargs)
        accept_whole_numbers(self)
        mech = self.declare_parameter(
            "mechanism", "rdja",
            descriptor("Mechanism to estimate: 'rdja' (RDJ-DA joint), 'arm' (1m2b two-link arm) or 'arm4m' (4m "
                       "two-link arm).", read_only=True, constraints="rdja | arm | arm4m")).value
        if mech not in PRESETS:
            raise StartupError(f"mechanism must be 'rdja', 'arm' or 'arm4m', got {mech!r}")
        self.mechanism: str = mech
        self.parameter_set: str = self.declare_parameter(
            "parameter_set", PRESETS[mech],
            descriptor("Parameter set of the hardware (a preset name of rdja_description or a YAML path).",
                       read_only=True)).value
        self.input_timeout = float(self.declare_parameter("input_timeout", 0.5, descriptor(
            "Seconds without valid input before the diagnostics report the input stale.", low=0.001,
            high=60.0)).value)
        self.declare_parameter("diagnostic_period", 1.0, descriptor(
            "Seconds between /diagnostics messages.", low=0.05, high=60.0, read_only=True))
        self.book = InputBook(self.get_logger())
        self.accepted = Accepted()
        self.diagnostics = DiagnosticsPublisher(self)
        # The samples are served by the hot path's thread; everything else by the executor, holding its lock.
        self.hot_path = hot = HotPath(self, "samples")
        self._part: RdjaPart | ArmPart
        if mech == "rdja":
            rdja = self._part = RdjaPart(self.declare_parameter, self.parameter_set, self.book, self.accepted,
                                         TorqueOut(self, RDJA.external_wrench, OUTPUT_FRAME),
                                         JointStateOut(self, RDJA.joint_states, RDJA_JOINTS),
                                         NodeClock(self).now_ns, self.set_parameters, self.get_logger())
            if not composed:
                hot.subscribe(JointState, RDJA.actuator_states, rdja.on_actuator_states, qos.CONTROL, raw=True)
            if rdja.sensor_topic:       # (a sensor of its own: subscribed over DDS, composed too)
                hot.subscribe(WrenchStamped, rdja.sensor_topic, rdja.on_sensor, qos.CONTROL, raw=True)
            self.create_service(Trigger, "~/calibrate_spring_zero", hot.locked(rdja.on_calibrate))
        else:
            kind = arm_kind(mech)
            arm = self._part = ArmPart(self.declare_parameter, self.parameter_set, self.book, self.accepted,
                                       TorqueOut(self, kind.topics.end_effector_wrench, BASE_FRAME), kind)
            if not composed:
                hot.subscribe(JointState, kind.topics.actuator_states, arm.on_actuators, qos.CONTROL, raw=True)
                hot.subscribe(JointState, kind.topics.joint_states, arm.on_joints, qos.CONTROL, raw=True)
        self.add_on_set_parameters_callback(hot.locked(self._check_parameters))
        self.add_post_set_parameters_callback(hot.locked(self._apply_parameters))
        self.create_timer(float(self.get_parameter("diagnostic_period").value), hot.locked(self._publish_diagnostics))
        self.get_logger().info(f"estimating the {mech} mechanism of parameter set {self.parameter_set!r}")
        hot.start()

    def destroy_node(self) -> None:
        self.hot_path.stop()
        super().destroy_node()

    def loop_side(self) -> Side[Any, Any]:
        """For the composed loop: the part's step, the part as its observer, the node's hot path."""
        return Side(self._part.step, self._part, self.hot_path)

    # ---------------------------------------------------------------------------------- parameters

    def _check_parameters(self, params: Sequence[Parameter]) -> SetParametersResult:
        for p in params:
            if p.name == "input_timeout":
                why = float_reason(p.name, p.value, low=0.0, low_open=True, unit="s")
                if why:
                    return refuse(why)
            else:
                why = self._part.check(p)
                if why:
                    return refuse(why)
        return SetParametersResult(successful=True)

    def _apply_parameters(self, params: Sequence[Parameter]) -> None:
        for p in params:
            if p.name == "input_timeout":
                self.input_timeout = float(p.value)
            else:
                self._part.apply(p)

    # ---------------------------------------------------------------------------------- diagnostics

    def _publish_diagnostics(self) -> None:
        book, accepted = self.book, self.accepted
        last = "" if book.last is None else "dropped {} sample on {}: {}".format(*book.last)
        level, message = "ok", "estimating"
        values: dict[str, object] = {
            "accepted": accepted.count, "dropped_malformed": book.dropped["malformed"],
            "dropped_stale": book.dropped["stale"], "dropped_implausible": book.dropped["implausible"],
            "restarts": accepted.restarts, "last_drop": last or "none"}
        age = None if accepted.last_arrival is None else time.monotonic() - accepted.last_arrival
        values["input_age_s"] = "never" if age is None else age
        recent = book.take_recent()
        if age is None or age > self.input_timeout:
            level, message = "stale", "no valid input" if age is None else f"no valid input for {age:.2f} s"
            if recent:
                message += f"; {recent} samples dropped: {last}"
        elif recent:
            level, message = "warn", f"{recent} samples dropped: {last}"
        part_level, part_message, part_values = self._part.diagnostics()
        values.update(part_values)
        values.update(book.step_times.summary())
        if part_level == "error" or (part_level == "warn" and level == "ok"):
            level, message = part_level, part_message
        self.diagnostics.publish([diagnostic_status(
            f"{self.get_name()}: {self.mechanism}", self.parameter_set, level, message, values)])


def main(args: Sequence[str] | None = None) -> int:
    """``ros2 run rdja_control spring_deflection_estimator``."""
    return run_node(SpringDeflectionEstimator, NODE_NAME, args)


if __name__ == "__main__":
    raise SystemExit(main())
