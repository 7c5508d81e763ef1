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
"""

from __future__ import annotations

import math
import time
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt
from geometry_msgs.msg import WrenchStamped
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from rdja_control.rdja.observer import (
    MomentumObserver,
    ObserverSample,
    ObserverState,
    VelocityFilter,
    VelocityState,
    static_spring_zero,
)
from rdja_description.arm.kinematics import end_effector_force, jacobian
from rdja_description.arm.springs import quadratic_least_force
from rdja_description.arm.stiffness import cartesian_stiffness, condition_number
from rdja_description.arm.torque import (
    elongations_1m2b,
    joint_stiffness_1m2b,
    joint_torque_1m2b,
    spring_forces_1m2b,
)
from rdja_description.params import load_arm, load_rdja
from rdja_description.rdja.model import RdjaModel
from rdja_msgs_py import qos
from rdja_msgs_py.conversions import (
    MessageError,
    diagnostic_status,
    read_joint_state_cdr,
    read_wrench_cdr,
    stamp_from_ns,
    wrench_stamped,
)
from rdja_msgs_py.hotpath import HotPath
from rdja_msgs_py.names import (
    ARM,
    ARM_ACTUATORS,
    ARM_JOINTS,
    BASE_FRAME,
    OUTPUT_FRAME,
    RDJA,
    RDJA_ACTUATORS,
    RDJA_JOINTS,
)
from rdja_msgs_py.node_support import StartupError, accept_whole_numbers, descriptor, float_reason, refuse, run_node
from rdja_msgs_py.publishing import DiagnosticsPublisher, JointStateOut, StepTimes, TorqueOut, format_vector

__all__ = ["NODE_NAME", "SpringDeflectionEstimator", "main"]

NODE_NAME = "spring_deflection_estimator"
PRESETS = {"rdja": "nagai2011", "arm": "salvucci2013"}

Vec = npt.NDArray[np.float64]


class _Counters:
    """What happened to the input since start and since the last diagnostics."""

    def __init__(self) -> None:
        self.accepted = 0
        self.malformed = 0
        self.stale = 0
        self.restarts = 0
        self.recent_drops = 0
        self.last_reason = ""
        self.last_arrival: float | None = None   # time.monotonic() of the last accepted sample

    def drop(self, kind: str, reason: str) -> None:
        if kind == "stale":
            self.stale += 1
        else:
            self.malformed += 1
        self.recent_drops += 1
        self.last_reason = reason

    def values(self) -> dict[str, object]:
        return {"accepted": self.accepted, "dropped_malformed": self.malformed, "dropped_stale": self.stale,
                "restarts": self.restarts, "last_drop": self.last_reason or "none"}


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
        self._part: _RdjaPart | _ArmPart
        if mech == "rdja":
            self._part = _RdjaPart(self)
        else:
            self._part = _ArmPart(self)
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


# ------------------------------------------------------------------------------------------ RDJ-DA


class _RdjaPart:
    """The RDJ-DA estimation: kinematics, springs, momentum observer, velocity filter."""

    def __init__(self, node: SpringDeflectionEstimator) -> None:
        self.node = node
        self.model = RdjaModel.from_params(load_rdja(node.parameter_set))
        m = self.model
        stroke = m.stroke if math.isfinite(m.stroke) else math.pi
        d = node.declare_parameter
        self.spring_zero = float(d("spring_zero", 0.0, descriptor(
            "q_A2 at which the springs are relaxed, rad (set by ~/calibrate_spring_zero).",
            low=-stroke, high=stroke)).value)
        bandwidth = float(d("observer_bandwidth", 2000.0, descriptor(
            "Bandwidth K_O of the external-torque observer, rad/s (default: ten times omega_n,max).",
            low=1.0, high=10000.0)).value)
        cutoff = float(d("velocity_cutoff", 250.0, descriptor(
            "Cutoff of the model-based velocity filter, Hz (0: no filter).", low=0.0, high=5000.0)).value)
        source = d("velocity_source", "difference", descriptor(
            "What the drives' velocity is: 'difference' (position difference over the last SYNC interval, "
            "half an interval old) or 'instant' (the velocity at the sample).", read_only=True,
            constraints="difference | instant")).value
        if source not in ("difference", "instant"):
            raise StartupError(f"velocity_source must be 'difference' or 'instant', got {source!r}")
        self.delay_fraction = 0.5 if source == "difference" else 0.0
        self.max_gap = float(d("max_gap", 0.05, descriptor(
            "A gap between samples longer than this (s) restarts the observer and the filter.",
            low=1e-4, high=10.0)).value)
        self.calibration_window = float(d("calibration_window", 0.5, descriptor(
            "Seconds of samples at rest that ~/calibrate_spring_zero averages.", low=0.01, high=10.0)).value)
        self.rest_velocity = float(d("rest_velocity", 0.02, descriptor(
            "Largest |q_A'| (rad/s) during the calibration window that still counts as rest.",
            low=1e-6, high=10.0)).value)
        self.sensor_topic = str(d("torque_sensor_topic", "", descriptor(
            "WrenchStamped topic of an output torque sensor (torque.z = tau_E); empty: use the observer.",
            read_only=True)).value)
        self.sensor_timeout = float(d("sensor_timeout", 0.01, descriptor(
            "Oldest torque-sensor reading (s before the actuator sample) that is still used.",
            low=1e-4, high=10.0)).value)
        self.observer = MomentumObserver(m, bandwidth)
        self.filter = VelocityFilter(m, cutoff)
        self.obs_state: ObserverState | None = None
        self.vel_state: VelocityState | None = None
        self.last_q_A2e_sample = 0.0   # spring deflection of the previous sample (trapezoid in the model)
        self.last_t: float | None = None
        self.window: deque[tuple[float, float, float, float, float, float]] = deque()
        self.sensor: tuple[float, float] | None = None   # (stamp, tau_E)
        self.last_q_A2e = 0.0
        self.last_tau_E = 0.0
        self.peak_q_A2e = 0.0
        self.mismatch = 0.0
        topics = RDJA
        self.pub_wrench = TorqueOut(node, topics.external_wrench, OUTPUT_FRAME)
        self.pub_joints = JointStateOut(node, topics.joint_states, RDJA_JOINTS)
        node.hot_path.subscribe(JointState, topics.actuator_states, self.on_actuator_states, qos.CONTROL, raw=True)
        if self.sensor_topic:
            node.hot_path.subscribe(WrenchStamped, self.sensor_topic, self.on_sensor, qos.CONTROL, raw=True)
        node.create_service(Trigger, "~/calibrate_spring_zero", node.hot_path.locked(self.on_calibrate))

    # ------------------------------------------------------------------------------ parameters

    def check(self, p: Parameter) -> str | None:
        if p.name in ("spring_zero", "observer_bandwidth", "velocity_cutoff", "max_gap",
                      "calibration_window", "rest_velocity", "sensor_timeout"):
            return float_reason(p.name, p.value)  # the ranges are checked by the descriptors
        return None

    def apply(self, p: Parameter) -> None:
        if p.name == "spring_zero":
            self.spring_zero = float(p.value)
            self.restart()
        elif p.name == "observer_bandwidth":
            self.observer = MomentumObserver(self.model, float(p.value))
        elif p.name == "velocity_cutoff":
            self.filter = VelocityFilter(self.model, float(p.value))
            self.vel_state = None
        elif p.name == "max_gap":
            self.max_gap = float(p.value)
        elif p.name == "calibration_window":
            self.calibration_window = float(p.value)
        elif p.name == "rest_velocity":
            self.rest_velocity = float(p.value)
        elif p.name == "sensor_timeout":
            self.sensor_timeout = float(p.value)

    def restart(self) -> None:
        """Forget the observer and filter states: the next sample starts them afresh."""
        self.obs_state = None
        self.vel_state = None

    # ------------------------------------------------------------------------------ samples

    def on_sensor(self, data: bytes) -> None:
        try:
            ns, _, torque = read_wrench_cdr(data, OUTPUT_FRAME)
        except MessageError as exc:
            self.node.drop("malformed", self.sensor_topic, str(exc))
            return
        self.sensor = (ns * 1e-9, float(torque[2]))

    def on_actuator_states(self, data: bytes) -> None:
        t0 = time.perf_counter()
        self._estimate(data)
        self.node.step_times.add(time.perf_counter() - t0)

    def _estimate(self, data: bytes) -> None:
        node = self.node
        topic = RDJA.actuator_states
        try:
            s = read_joint_state_cdr(data, RDJA_ACTUATORS, require=("position", "velocity", "effort"))
        except MessageError as exc:
            node.drop("malformed", topic, str(exc))
            return
        t = s.stamp
        if self.last_t is not None and t <= self.last_t:
            node.drop("stale", topic, f"stamp {t:.6f} s is not later than the last sample's {self.last_t:.6f} s")
            return
        assert s.position is not None and s.velocity is not None and s.effort is not None
        m = self.model
        q_A, q_A_dot, tau_Am = s.position, s.velocity, s.effort
        q_A2e = float(q_A[1]) - self.spring_zero
        tau_A2k = -m.K_r * q_A2e
        gap = self.last_t is not None and t - self.last_t > self.max_gap
        if gap:
            node.counters.restarts += 1
            self.restart()
        fresh = self.obs_state is None or self.vel_state is None or self.last_t is None
        h = 0.0 if fresh or self.last_t is None else t - self.last_t
        # The acceleration over the last interval (eq. 40-41): held motor torques, the spring at the interval's
        # middle, the external torque as last estimated. It moves the measured velocity to the sample time.
        a = self.filter.acceleration(0.5 * (q_A2e + self.last_q_A2e_sample) if not fresh else q_A2e, tau_Am,
                                     self.last_tau_E if not gap else 0.0)
        delay = self.delay_fraction * h
        v_now = q_A_dot + delay * a
        sample = ObserverSample(t=t, q_A2e=q_A2e, q_A_dot=v_now, tau_Am=tau_Am)
        if self.obs_state is None:
            self.obs_state = self.observer.start(sample, self.last_tau_E if not gap else 0.0)
        else:
            self.obs_state = self.observer.step(self.obs_state, sample)
        self.vel_state = (self.filter.start(t, q_A_dot, a, delay) if self.vel_state is None
                          else self.filter.step(self.vel_state, t, q_A_dot, a, delay))
        self.last_q_A2e_sample = q_A2e
        tau_E = self.obs_state.tau_E
        if self.sensor_topic:
            if self.sensor is None or abs(t - self.sensor[0]) > self.sensor_timeout:
                age = "no reading yet" if self.sensor is None else f"reading {t - self.sensor[0]:.4f} s old"
                node.drop("stale", self.sensor_topic, f"torque sensor: {age} (sensor_timeout "
                          f"{self.sensor_timeout:g} s); no external torque for stamp {t:.6f} s")
                self.last_t = t
                return
            tau_E = self.sensor[1]
        self.last_t = t
        self.last_tau_E = tau_E
        self.last_q_A2e = q_A2e
        self.peak_q_A2e = max(self.peak_q_A2e, abs(q_A2e))
        self.mismatch = self.obs_state.mismatch
        self.window.append((t, float(q_A[1]), float(q_A_dot[0]), float(q_A_dot[1]),
                            float(tau_Am[0]), float(tau_Am[1])))
        while self.window and self.window[0][0] < t - self.calibration_window:
            self.window.popleft()

        J1, J2 = m.J1, m.J2
        v = self.vel_state.v
        q1, q2 = J1 * float(q_A[0]), J2 * float(q_A[1])
        v1, v2 = J1 * float(v[0]), J2 * float(v[1])
        stamp = s.stamp_ns
        self.pub_wrench.publish(stamp, tau_E)
        self.pub_joints.publish(
            stamp,
            position=(q1 + q2, q1, q2, q_A2e),
            velocity=(v1 + v2, v1, v2, float(v[1])),
            effort=(tau_E, float(tau_Am[0]) / J1, (float(tau_Am[1]) + tau_A2k) / J2, tau_A2k))
        node.counters.accepted += 1
        node.counters.last_arrival = time.monotonic()

    # ------------------------------------------------------------------------------ calibration

    def on_calibrate(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        del request
        m = self.model
        if m.K_r <= 0.0:
            response.success, response.message = False, "this parameter set has no springs"
            return response
        if not self.window or self.window[-1][0] - self.window[0][0] < 0.9 * self.calibration_window:
            span = 0.0 if not self.window else self.window[-1][0] - self.window[0][0]
            response.success = False
            response.message = (f"need {self.calibration_window:g} s of samples, have {span:.3f} s; "
                                 "wait for the drives to publish and call again")
            return response
        w = np.array(self.window)
        speed = float(np.max(np.abs(w[:, 2:4])))
        if speed > self.rest_velocity:
            response.success = False
            response.message = (f"not at rest: |q_A'| reached {speed:.4g} rad/s in the last "
                                f"{self.calibration_window:g} s (rest_velocity {self.rest_velocity:g} rad/s)")
            return response
        zero = static_spring_zero(m, w[:, 1], w[:, 4:6])
        if math.isfinite(m.stroke) and abs(zero) > m.stroke:
            response.success = False
            response.message = (f"computed spring zero {zero:.5f} rad is beyond the spring stroke "
                                f"{m.stroke:.4f} rad: check the encoder offset")
            return response
        old = self.spring_zero
        results = self.node.set_parameters([Parameter("spring_zero", value=zero)])
        if not results[0].successful:
            response.success, response.message = False, results[0].reason
            return response
        response.success = True
        response.message = f"spring_zero = {zero:.6f} rad (was {old:.6f} rad), from {len(w)} samples at rest"
        self.node.get_logger().info(response.message)
        return response

    # ------------------------------------------------------------------------------ diagnostics

    def diagnostics(self) -> tuple[str, str, dict[str, object]]:
        m = self.model
        values: dict[str, object] = {
            "tau_E_Nm": self.last_tau_E, "q_A2e_rad": self.last_q_A2e, "peak_q_A2e_rad": self.peak_q_A2e,
            "spring_stroke_rad": m.stroke, "spring_zero_rad": self.spring_zero,
            "observer_bandwidth_rad_s": self.observer.bandwidth, "observer_mismatch_Nm": self.mismatch,
            "velocity_cutoff_Hz": self.filter.cutoff,
            "tau_E_source": self.sensor_topic or "momentum observer",
        }
        peak = self.peak_q_A2e
        self.peak_q_A2e = abs(self.last_q_A2e)
        if math.isfinite(m.stroke) and peak > m.stroke:
            return "error", f"spring deflection {peak:.4f} rad beyond the stroke {m.stroke:.4f} rad", values
        return "ok", "", values


# ------------------------------------------------------------------------------------------ 1m2b arm


@dataclass(frozen=True)
class _Reading:
    """One arm message: its stamp in s and as a message, and its positions in the topic's name order."""

    t: float
    stamp_ns: int
    values: Vec


class _ArmPart:
    """The 1m2b arm: spring elongations, forces, joint torques, end-effector force and stiffness."""

    def __init__(self, node: SpringDeflectionEstimator) -> None:
        self.node = node
        self.p = load_arm(node.parameter_set)
        self.pair_tolerance = float(node.declare_parameter("pair_tolerance", 2e-4, descriptor(
            "Largest stamp difference (s) between arm/actuator_states and arm/joint_states that still "
            "pairs them as one sample.", low=0.0, high=0.1)).value)
        self.motors: deque[_Reading] = deque(maxlen=20)
        self.joints: deque[_Reading] = deque(maxlen=20)
        self.last_t: float | None = None
        self.theta = np.zeros(2)
        self.m = np.zeros(3)
        self.computed: dict[str, object] = {}
        self.problem = ""
        self.pub = node.create_publisher(WrenchStamped, ARM.end_effector_wrench, qos.CONTROL)
        node.hot_path.subscribe(JointState, ARM.actuator_states, self.on_actuators, qos.CONTROL, raw=True)
        node.hot_path.subscribe(JointState, ARM.joint_states, self.on_joints, qos.CONTROL, raw=True)

    def check(self, p: Parameter) -> str | None:
        if p.name == "pair_tolerance":
            return float_reason(p.name, p.value, low=0.0, unit="s")
        return None

    def apply(self, p: Parameter) -> None:
        if p.name == "pair_tolerance":
            self.pair_tolerance = float(p.value)

    def _read(self, data: bytes, names: Sequence[str], topic: str) -> _Reading | None:
        try:
            s = read_joint_state_cdr(data, names, require=("position",))
        except MessageError as exc:
            self.node.drop("malformed", topic, str(exc))
            return None
        if self.last_t is not None and s.stamp <= self.last_t:
            self.node.drop("stale", topic, f"stamp {s.stamp:.6f} s is not later than the last sample's "
                           f"{self.last_t:.6f} s")
            return None
        assert s.position is not None
        return _Reading(s.stamp, s.stamp_ns, s.position)

    def on_actuators(self, data: bytes) -> None:
        got = self._read(data, ARM_ACTUATORS, ARM.actuator_states)
        if got is not None:
            self._pair(got, self.motors, self.joints, motors_first=True)

    def on_joints(self, data: bytes) -> None:
        got = self._read(data, ARM_JOINTS, ARM.joint_states)
        if got is not None:
            self._pair(got, self.joints, self.motors, motors_first=False)

    def _pair(self, got: _Reading, own: deque[_Reading], other: deque[_Reading], motors_first: bool) -> None:
        """Compute on the first reading of the other topic within ``pair_tolerance`` of this one."""
        for i, partner in enumerate(other):
            if abs(partner.t - got.t) <= self.pair_tolerance:
                m, theta = (got.values, partner.values) if motors_first else (partner.values, got.values)
                for _ in range(i + 1):
                    other.popleft()
                own.clear()
                later = got if got.t >= partner.t else partner
                self._compute(later, theta, m)
                return
        own.append(got)

    def _compute(self, reading: _Reading, theta: Vec, m: Vec) -> None:
        p = self.p
        try:
            F = end_effector_force(p, theta, joint_torque_1m2b(p, theta, m))
        except ValueError as exc:
            self.node.drop("malformed", ARM.joint_states, f"no end-effector force at theta = "
                           f"{np.round(theta, 4).tolist()} rad: {exc}")
            return
        self.last_t = reading.t
        self.theta, self.m = theta, m
        self.pub.publish(wrench_stamped(stamp_from_ns(reading.stamp_ns), BASE_FRAME,
                                        force=(float(F[0]), float(F[1]), 0.0)))
        self.node.counters.accepted += 1
        self.node.counters.last_arrival = time.monotonic()

    def diagnostics(self) -> tuple[str, str, dict[str, object]]:
        if self.last_t is None:
            return "ok", "", {}
        p, theta, m = self.p, self.theta, self.m
        dl = elongations_1m2b(p, theta, m)
        f = spring_forces_1m2b(p, theta, m)
        T = joint_torque_1m2b(p, theta, m)
        Kj = joint_stiffness_1m2b(p, theta, m)
        values: dict[str, object] = {
            "theta_rad": format_vector(theta), "motor_angles_rad": format_vector(m),
            "elongations_m": format_vector(dl), "spring_forces_N": format_vector(f),
            "joint_torque_Nm": format_vector(T), "joint_stiffness_Nm_rad": format_vector(Kj),
        }
        level, message = "ok", ""
        try:
            K = cartesian_stiffness(Kj, jacobian(p, theta))
            values["cartesian_stiffness_N_m"] = format_vector(K.ravel())
            values["stiffness_condition_number"] = condition_number(K)
        except ValueError as exc:
            level, message = "warn", f"Cartesian stiffness undefined: {exc}"
        if np.any(f[1:] < quadratic_least_force(p) + 1e-9) or np.any(dl[1:] < -p.k1 / (2.0 * p.k2)):
            level, message = "warn", "a bi-articular spring is slack (below the rising branch of its law)"
        return level, message, values


def main(args: Sequence[str] | None = None) -> int:
    """``ros2 run rdja_control spring_deflection_estimator``."""
    return run_node(SpringDeflectionEstimator, NODE_NAME, args)


if __name__ == "__main__":
    raise SystemExit(main())
