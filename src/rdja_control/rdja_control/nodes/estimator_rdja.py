"""The RDJ-DA half of ``spring_deflection_estimator``: parse -> :class:`RdjaEstimatorStep` -> publish.

Parameters, the torque-sensor reading, ``~/calibrate_spring_zero`` and the diagnostics of the joint; the
per-sample estimation is :mod:`rdja_control.rdja.estimator_step`. The part gets what it uses from its node
(the parameter declaration, its two publishers, the drop/count book, the clock, the parameter setter, the
logger). Separate: :meth:`RdjaPart.on_actuator_states` parses a sample, steps and observes its result;
composed, the loop steps and hands the result to :meth:`RdjaPart.estimated`, the same observer.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import Any

import numpy as np
from rcl_interfaces.msg import SetParametersResult
from rclpy.parameter import Parameter
from std_srvs.srv import Trigger

from rdja_control.nodes.input_book import Accepted, InputBook
from rdja_control.rdja.compensation import compensation_of
from rdja_control.rdja.estimator_step import ActuatorSample, JointEstimate, RdjaEstimatorStep
from rdja_control.rdja.observer import static_spring_zero
from rdja_control.rdja.plausibility import DEFAULT_MISMATCH_MARGIN, DEFAULT_TAU_E_MARGIN, EstimateBounds
from rdja_control.step import Drop
from rdja_description.fast import frozen_instance
from rdja_description.params import load_rdja
from rdja_description.rdja.model import RdjaModel
from rdja_msgs_py.backlog import BacklogGuard
from rdja_msgs_py.conversions import MessageError, read_joint_values, read_wrench_cdr
from rdja_msgs_py.names import OUTPUT_FRAME, RDJA, RDJA_ACTUATORS
from rdja_msgs_py.node_support import StartupError, descriptor, float_reason, stamp_reason
from rdja_msgs_py.publishing import JointStateOut, TorqueOut

__all__ = ["RdjaPart"]

_FLOATS = ("spring_zero", "observer_bandwidth", "velocity_cutoff", "max_gap", "calibration_window",
           "rest_velocity", "sensor_timeout", "tau_E_margin", "mismatch_margin")


class RdjaPart:
    """The RDJ-DA estimation node part: kinematics, springs, momentum observer, velocity filter."""

    def __init__(self, declare: Callable[..., Parameter], parameter_set: str, book: InputBook, accepted: Accepted,
                 wrench: TorqueOut, joints: JointStateOut, now_ns: Callable[[], int],
                 set_parameters: Callable[[list[Parameter]], list[SetParametersResult]], logger: Any) -> None:
        """``declare``: the node's ``declare_parameter``; ``wrench``, ``joints``: the publishers of
        rdja/external_wrench and rdja/joint_states; ``now_ns``: the node's clock; ``set_parameters``: the
        node's (the calibration sets spring_zero through it)."""
        self.book, self.accepted, self.logger = book, accepted, logger
        self.now_ns, self.set_parameters = now_ns, set_parameters
        #: Actuator samples over DDS that waited in a transport backlog are dropped (rdja_msgs_py.backlog).
        self.backlog = BacklogGuard()
        self.model = m = RdjaModel.from_params(load_rdja(parameter_set))
        stroke = m.stroke if math.isfinite(m.stroke) else math.pi
        d = declare
        spring_zero = float(d("spring_zero", 0.0, descriptor(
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
        max_gap = float(d("max_gap", 0.05, descriptor(
            "A gap between samples longer than this (s) restarts the observer and the filter.",
            low=1e-4, high=10.0)).value)
        window = float(d("calibration_window", 0.5, descriptor(
            "Seconds of samples at rest that ~/calibrate_spring_zero averages.", low=0.01, high=10.0)).value)
        self.rest_velocity = float(d("rest_velocity", 0.02, descriptor(
            "Largest |q_A'| (rad/s) during the calibration window that still counts as rest.",
            low=1e-6, high=10.0)).value)
        self.sensor_topic = str(d("torque_sensor_topic", "", descriptor(
            "WrenchStamped topic of an output torque sensor (torque.z = tau_E); empty: use the observer.",
            read_only=True)).value)
        sensor_timeout = float(d("sensor_timeout", 0.01, descriptor(
            "Oldest torque-sensor reading (s before the actuator sample) that is still used.",
            low=1e-4, high=10.0)).value)
        self.margins = {"tau_E_margin": float(d("tau_E_margin", DEFAULT_TAU_E_MARGIN, descriptor(
            "Samples with |tau_E| beyond this times what the motors balance through the gearing are dropped "
            "as impossible states.", low=1.0, high=100.0)).value),
            "mismatch_margin": float(d("mismatch_margin", DEFAULT_MISMATCH_MARGIN, descriptor(
                "Samples with an observer mismatch (sustained: low-passed over 5 ms) beyond this times "
                "min(tau_A,max) are dropped as impossible states.", low=0.01, high=100.0)).value)}
        self.step = RdjaEstimatorStep(
            m, bandwidth=bandwidth, cutoff=cutoff, delay_fraction=0.5 if source == "difference" else 0.0,
            max_gap=max_gap, spring_zero=spring_zero, calibration_window=window,
            use_sensor=bool(self.sensor_topic), sensor_timeout=sensor_timeout,
            bounds=EstimateBounds.from_model(m, **self.margins), compensation=compensation_of(m))
        if self.step.compensation is not None:
            logger.info(f"compensating {self.step.compensation.compensation.describe()}")
        self._restarts = 0               # the step's restarts counted so far
        self.pub_wrench, self.pub_joints = wrench, joints

    # ------------------------------------------------------------------------------ parameters

    def check(self, p: Parameter) -> str | None:
        if p.name in _FLOATS:
            return float_reason(p.name, p.value)  # the ranges are checked by the descriptors
        return None

    def apply(self, p: Parameter) -> None:
        st = self.step
        if p.name == "spring_zero":
            st.set_spring_zero(float(p.value))
        elif p.name == "observer_bandwidth":
            st.set_bandwidth(float(p.value))
        elif p.name == "velocity_cutoff":
            st.set_cutoff(float(p.value))
        elif p.name == "max_gap":
            st.max_gap = float(p.value)
        elif p.name == "calibration_window":
            st.calibration_window = float(p.value)
        elif p.name == "rest_velocity":
            self.rest_velocity = float(p.value)
        elif p.name == "sensor_timeout":
            st.sensor_timeout = float(p.value)
        elif p.name in self.margins:
            self.margins[p.name] = float(p.value)
            st.bounds = EstimateBounds.from_model(self.model, **self.margins)

    # ------------------------------------------------------------------------------ samples

    def on_sensor(self, data: bytes) -> None:
        try:
            ns, _, torque = read_wrench_cdr(data, OUTPUT_FRAME)
        except MessageError as exc:
            self.book.drop("malformed", self.sensor_topic, str(exc))
            return
        self.step.sensor_reading(ns * 1e-9, float(torque[2]))

    def on_actuator_states(self, data: bytes) -> None:
        """Separate processes: parse -> step -> :meth:`estimated`."""
        t0 = time.perf_counter()
        topic = RDJA.actuator_states
        try:
            s = read_joint_values(data, RDJA_ACTUATORS, require=("position", "velocity", "effort"))
        except MessageError as exc:
            self.book.drop("malformed", topic, str(exc))
            return
        assert s.position is not None and s.velocity is not None and s.effort is not None
        why = stamp_reason(s.stamp_ns) or self.backlog.reason_for(data, s.stamp_ns, self.now_ns)
        if why:
            self.book.drop("stale", topic, why)
            return
        out = self.step.step(frozen_instance(ActuatorSample, {
            "t": s.stamp, "stamp_ns": s.stamp_ns, "q_A": s.position, "q_A_dot": s.velocity, "tau_Am": s.effort}))
        self.estimated(out, time.perf_counter() - t0)

    def estimated(self, out: JointEstimate | Drop, seconds: float) -> None:
        """The step's result (either path): counted, logged if dropped, else published (external_wrench, then
        joint_states, stamped with the sample's stamp)."""
        restarts = self.step.restarts
        self.accepted.restarts += restarts - self._restarts
        self._restarts = restarts
        self.book.step_times.add(seconds)
        if isinstance(out, Drop):
            self.book.drop(out.kind, self.sensor_topic if out.source == "sensor" else RDJA.actuator_states,
                           out.reason)
            return
        self.pub_wrench.publish(out.stamp_ns, out.tau_E)
        self.pub_joints.publish(
            out.stamp_ns,
            position=(out.q, out.q1, out.q2, out.q_A2e),
            velocity=(out.q_dot, out.q1_dot, out.q2_dot, out.q_A2_dot),
            effort=(out.tau_E, out.tau_1, out.tau_2, out.tau_A2k))
        self.accepted.accept()

    # ------------------------------------------------------------------------------ calibration

    def on_calibrate(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        del request
        m, st = self.model, self.step
        if m.K_r <= 0.0:
            response.success, response.message = False, "this parameter set has no springs"
            return response
        win, span_needed = st.window, st.calibration_window
        if not win or win[-1][0] - win[0][0] < 0.9 * span_needed:
            span = 0.0 if not win else win[-1][0] - win[0][0]
            response.success = False
            response.message = (f"need {span_needed:g} s of samples, have {span:.3f} s; "
                                "wait for the drives to publish and call again")
            return response
        w = np.array(win)
        speed = float(np.max(np.abs(w[:, 2:4])))
        if speed > self.rest_velocity:
            response.success = False
            response.message = (f"not at rest: |q_A'| reached {speed:.4g} rad/s in the last "
                                f"{span_needed:g} s (rest_velocity {self.rest_velocity:g} rad/s)")
            return response
        zero = static_spring_zero(m, w[:, 1], w[:, 4:6])
        if math.isfinite(m.stroke) and abs(zero) > m.stroke:
            response.success = False
            response.message = (f"computed spring zero {zero:.5f} rad is beyond the spring stroke "
                                f"{m.stroke:.4f} rad: check the encoder offset")
            return response
        old = st.spring_zero
        results = self.set_parameters([Parameter("spring_zero", value=zero)])
        if not results[0].successful:
            response.success, response.message = False, results[0].reason
            return response
        response.success = True
        response.message = f"spring_zero = {zero:.6f} rad (was {old:.6f} rad), from {len(w)} samples at rest"
        self.logger.info(response.message)
        return response

    # ------------------------------------------------------------------------------ diagnostics

    def diagnostics(self) -> tuple[str, str, dict[str, object]]:
        m, st = self.model, self.step
        values: dict[str, object] = {
            "tau_E_Nm": st.last_tau_E, "q_A2e_rad": st.last_q_A2e, "peak_q_A2e_rad": st.peak_q_A2e,
            "spring_stroke_rad": m.stroke, "spring_zero_rad": st.spring_zero,
            "observer_bandwidth_rad_s": st.observer.bandwidth, "observer_mismatch_Nm": st.mismatch,
            "observer_mismatch_sustained_Nm": st.sustained.value,
            "velocity_cutoff_Hz": st.filter.cutoff,
            "tau_E_source": self.sensor_topic or "momentum observer",
            "tau_E_bound_Nm": st.bounds.tau_E_max, "observer_mismatch_bound_Nm": st.bounds.mismatch_max,
        }
        peak = st.take_peak()
        if st.implausible:
            message, st.implausible = f"impossible state, samples dropped: {st.implausible}", ""
            return "error", message, values
        if math.isfinite(m.stroke) and peak > m.stroke:
            return "error", f"spring deflection {peak:.4f} rad beyond the stroke {m.stroke:.4f} rad", values
        return "ok", "", values
