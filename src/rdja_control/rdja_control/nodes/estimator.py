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

Malformed samples (NaN, wrong names or lengths) and stale ones (a stamp not later than the last one
accepted) are dropped, counted, logged and reported on /diagnostics.

The node is parse -> step -> publish: the per-sample work is
:class:`rdja_control.rdja.estimator_step.RdjaEstimatorStep` and
:class:`rdja_control.arm.estimator_step.ArmEstimatorStep`, driven by the node parts
:mod:`rdja_control.nodes.estimator_rdja` and :mod:`rdja_control.nodes.estimator_arm`.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import Any

from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter

from rdja_control.nodes.estimator_arm import ArmPart
from rdja_control.nodes.estimator_rdja import RdjaPart
from rdja_msgs_py.conversions import diagnostic_status
from rdja_msgs_py.hotpath import HotPath
from rdja_msgs_py.node_support import StartupError, accept_whole_numbers, descriptor, float_reason, refuse, run_node
from rdja_msgs_py.publishing import DiagnosticsPublisher, StepTimes

__all__ = ["NODE_NAME", "SpringDeflectionEstimator", "main"]

NODE_NAME = "spring_deflection_estimator"
PRESETS = {"rdja": "nagai2011", "arm": "salvucci2013"}

class _Counters:
    """What happened to the input since start and since the last diagnostics."""

    def __init__(self) -> None:
        self.accepted = 0
        self.malformed = 0
        self.stale = 0
        self.implausible = 0
        self.restarts = 0
        self.recent_drops = 0
        self.last_reason = ""
        self.last_arrival: float | None = None   # time.monotonic() of the last accepted sample

    def drop(self, kind: str, reason: str) -> None:
        if kind == "stale":
            self.stale += 1
        elif kind == "implausible":
            self.implausible += 1
        else:
            self.malformed += 1
        self.recent_drops += 1
        self.last_reason = reason

    def values(self) -> dict[str, object]:
        return {"accepted": self.accepted, "dropped_malformed": self.malformed, "dropped_stale": self.stale,
                "dropped_implausible": self.implausible, "restarts": self.restarts,
                "last_drop": self.last_reason or "none"}


class SpringDeflectionEstimator(Node):
    """The estimator node for one RDJ-DA joint or one 1m2b arm (parameter ``mechanism``)."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(NODE_NAME, **kwargs)
        accept_whole_numbers(self)
        mech = self.declare_parameter(
            "mechanism", "rdja",
            descriptor("Mechanism to estimate: 'rdja' (RDJ-DA joint) or 'arm' (1m2b two-link arm).",
                       read_only=True, constraints="rdja | arm")).value
        if mech not in PRESETS:
            raise StartupError(f"mechanism must be 'rdja' or 'arm', got {mech!r}")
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
        self.counters = _Counters()
        self.step_times = StepTimes()
        self.diagnostics = DiagnosticsPublisher(self)
        # The samples are served by the hot path's thread; everything else by the executor, holding its lock.
        self.hot_path = hot = HotPath(self, "samples")
        self._part: RdjaPart | ArmPart
        if mech == "rdja":
            self._part = RdjaPart(self)
        else:
            self._part = ArmPart(self)
        self.add_on_set_parameters_callback(hot.locked(self._check_parameters))
        self.add_post_set_parameters_callback(hot.locked(self._apply_parameters))
        self.create_timer(float(self.get_parameter("diagnostic_period").value), hot.locked(self._publish_diagnostics))
        self.get_logger().info(f"estimating the {mech} mechanism of parameter set {self.parameter_set!r}")
        hot.start()

    def destroy_node(self) -> None:
        self.hot_path.stop()
        super().destroy_node()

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

    # ---------------------------------------------------------------------------------- input checks

    def drop(self, kind: str, topic: str, reason: str) -> None:
        """Count, log and report a sample that is not used."""
        text = f"dropped {kind} sample on {topic}: {reason}"
        self.counters.drop(kind, text)
        if kind == "implausible":           # (rclpy: one severity per call site, else a ValueError)
            self.get_logger().error(text, throttle_duration_sec=2.0)
        else:
            self.get_logger().warning(text, throttle_duration_sec=2.0)

    # ---------------------------------------------------------------------------------- diagnostics

    def _publish_diagnostics(self) -> None:
        c = self.counters
        level, message = "ok", "estimating"
        values = c.values()
        age = None if c.last_arrival is None else time.monotonic() - c.last_arrival
        values["input_age_s"] = "never" if age is None else age
        if age is None or age > self.input_timeout:
            level, message = "stale", "no valid input" if age is None else f"no valid input for {age:.2f} s"
            if c.recent_drops:
                message += f"; {c.recent_drops} samples dropped: {c.last_reason}"
        elif c.recent_drops:
            level, message = "warn", f"{c.recent_drops} samples dropped: {c.last_reason}"
        part_level, part_message, part_values = self._part.diagnostics()
        values.update(part_values)
        values.update(self.step_times.summary())
        if part_level == "error" or (part_level == "warn" and level == "ok"):
            level, message = part_level, part_message
        c.recent_drops = 0
        self.diagnostics.publish([diagnostic_status(
            f"{self.get_name()}: {self.mechanism}", self.parameter_set, level, message, values)])


def main(args: Sequence[str] | None = None) -> int:
    """``ros2 run rdja_control spring_deflection_estimator``."""
    return run_node(SpringDeflectionEstimator, NODE_NAME, args)


if __name__ == "__main__":
    raise SystemExit(main())
