"""impedance_controller: the RDJ-DA impedance law with springs (eq. 42) as a node.

It steps once per sample of the estimator: the pair ``rdja/joint_states`` + ``rdja/external_wrench`` with
equal stamps (DDS may deliver the two topics in either order). From q1, q, q1', q', tau_A2k and tau_E it
computes tau_Am = M_A J~⁻¹ M~d⁻¹ ([tau_E, tau_E] - D~d [q1', q'] - K~d [q1 - q_d, q - q_d]) - tau_Ak - Jᵀ tau_E
and publishes it on ``rdja/actuator_commands`` (actuator1, actuator2: effort tau_Ami, N m, actuator side)
stamped with the sample's stamp. The set-point comes from ``rdja/reference`` (name ``output``: position
q_d, optional velocity q_d'); until one arrives the joint holds the output angle of the first sample
(q_d = q then), so starting the controller never moves the joint.

* Delay compensation (``delay_compensation``, default on): the drives apply a command one SYNC after the
  sample it was computed from, so eq. 42 is applied to the state predicted ``lead_cycles`` periods ahead
  under the command in flight (the last one published; :class:`rdja_control.rdja.prediction.StatePredictor`).
* Live gains: ``Kd`` in [Kd_min, Kd_max] of the parameter set and below K2 (K1d = 1/(1/Kd - 1/K2) > 0,
  eq. 50), ``zeta`` and ``zeta1`` in (0, 2]. A change moves the gains along a smoothstep over ``ramp_time``
  s of message time (:mod:`rdja_control.rdja.ramp`), so the commanded torque never steps. M_d = M and
  M1d = M~1 (eq. 29-30) unless ``M_d`` / ``M1d`` are given at start-up.
* ``alpha`` is read-only and must equal the parameter set's alpha: a different value at start-up is a
  controller for another mechanism, and the node refuses to start.
* Every command passes :class:`rdja_control.rdja.command_limits.CommandLimits` (spring stroke, motor speed,
  torque and power limits); what was limited is counted in the diagnostics.
* No complete sample for ``input_timeout`` s of the node clock (wall time; the simulation's /clock with
  ``use_sim_time:=true``, so a lockstep simulation waiting for the graph is not a timeout): one zero
  command, an error on /diagnostics, and nothing more until samples return (the driver stops the drives on
  its own command timeout). When the driver's ``safety`` status says it holds on a controller loss
  (``stop_reaction`` hold), no zero command: zero torque would free a loaded joint the driver's watchdog
  holds.

Safety (in the step, :mod:`rdja_control.rdja.command_guard`): ``saturation_timeout`` (a command limited
that long without a break: one zero command, an ERROR with the figures, silence until ``~/resume``,
std_srvs/Trigger, so the driver's command timeout stops and holds); bumpless resume after the input
timeout, a stamp gap longer than ``input_timeout``, a saturation stop or ``~/resume`` (re-initialised at
the balanced pose found, q_d = q - tau_E / Kd; the reference stays if one came during the stop or the
output moved no more than ``resume_tolerance`` rad). Samples with absurd stamps (0, 2^31 s) are dropped;
references obey :mod:`rdja_control.setpoint_gate` (stamp 0 is now) and :mod:`~rdja_control.rdja.reference_limits`.

The driver's hold: while the driver holds the drives the step re-initialises at the balanced held pose at
every sample (:meth:`~rdja_control.rdja.controller_step.ImpedanceStep.driver_holds`), so the controller
resumes from it when the driver follows commands again. Composed, the hold comes with every sample
(:attr:`rdja_msgs_py.loop.Sample.hold`); in separate processes the node reads it from its own driver's
``safety`` status on ``/diagnostics`` (:mod:`rdja_msgs_py.drive_status`; the driver that subscribes this
node's command topic, :mod:`rdja_control.nodes.driver_watch`).

The node is parse -> step -> publish: it pairs the two topics by stamp and hands each pair to
:class:`rdja_control.rdja.controller_step.ImpedanceStep`, which depends only on the messages (stamps,
values) and the parameters, never on the wall clock, so a replayed stream gives the same commands bit for
bit; :class:`rdja_control.nodes.impedance_part.ImpedancePart` publishes and counts its results. A gain
change is an immutable retarget the step takes up at its next sample. Built with ``composed=True`` (the
composed container) the node subscribes neither the per-sample topics nor /diagnostics: :meth:`loop_side`
hands the container's loop (:mod:`rdja_control.composed.loop`) the step, the part as its observer and the
node's hot path.
"""

from __future__ import annotations

import math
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
from rdja_control.nodes.driver_watch import watch_own_driver
from rdja_control.nodes.impedance_part import ImpedancePart, StampPairing, joint_estimate
from rdja_control.nodes.input_book import InputBook
from rdja_control.rdja.command_guard import DEFAULT_SATURATION_TIMEOUT
from rdja_control.rdja.compensation import compensation_of
from rdja_control.rdja.controller_step import ImpedanceStep, Reference
from rdja_control.rdja.estimator_step import JointEstimate
from rdja_control.rdja.prediction import StatePredictor
from rdja_control.rdja.ramp import SMOOTHSTEP_MAX_SLOPE, GainTargets
from rdja_control.rdja.reference_limits import ReferenceLimits
from rdja_control.setpoint_gate import SetpointGate
from rdja_description.params import load_rdja
from rdja_description.rdja.model import RdjaModel
from rdja_msgs_py import qos
from rdja_msgs_py.conversions import MessageError, diagnostic_status, read_joint_state
from rdja_msgs_py.hotpath import HotPath, Ticker
from rdja_msgs_py.inputs import subscribe_input
from rdja_msgs_py.loop import DriveHold
from rdja_msgs_py.names import RDJA, RDJA_ACTUATORS
from rdja_msgs_py.node_support import (
    NodeClock,
    StartupError,
    accept_whole_numbers,
    descriptor,
    float_reason,
    refuse,
    run_node,
)
from rdja_msgs_py.publishing import DiagnosticsPublisher, JointStateOut

__all__ = ["NODE_NAME", "ZETA_MAX", "ImpedanceController", "joint_estimate", "main"]

NODE_NAME = "impedance_controller"
#: Largest damping ratio accepted: at 1 kHz with a 1.5-cycle lead, zeta = 3 at Kd = 500 N m/rad is unstable.
ZETA_MAX = 2.0
_GAIN_NAMES = ("Kd", "zeta", "zeta1")


class ImpedanceController(Node):
    """eq. 42 stepping on the estimator's samples, with bumpless live gains and every limit enforced."""

    def __init__(self, *, composed: bool = False, **kwargs: Any) -> None:
        super().__init__(NODE_NAME, **kwargs)
        accept_whole_numbers(self)
        d = self.declare_parameter
        self.parameter_set: str = d("parameter_set", "nagai2011", descriptor(
            "Parameter set of the joint (a preset name of rdja_description or a YAML path).",
            read_only=True)).value
        params = load_rdja(self.parameter_set)
        self.model = m = RdjaModel.from_params(params)
        alpha = d("alpha", m.alpha, descriptor(
            f"Velocity ratio alpha of the mechanism (eq. 3-4); must equal the hardware's ({m.alpha:.6g}).",
            read_only=True)).value
        if not (isinstance(alpha, float) and math.isclose(alpha, m.alpha, rel_tol=1e-4, abs_tol=1e-9)):
            raise StartupError(
                f"alpha = {alpha!r} does not match the hardware: parameter set {self.parameter_set!r} has "
                f"alpha = {m.alpha:.6g} (r2 / (r1 + r2) of its pulleys). This controller would drive another "
                "mechanism; start it with the parameter set of the joint it drives.")
        Kd = d("Kd", params.Kd_min, descriptor(
            f"Desired output stiffness, N m/rad: [Kd_min, Kd_max] of {params.name} and below K2 = {m.K2:.5g} "
            "(eq. 50).", low=params.Kd_min, high=params.Kd_max)).value
        zeta = d("zeta", params.zeta, descriptor(
            "Desired output damping ratio zeta = D_d / (2 sqrt(M_d Kd)).", low=0.0, high=ZETA_MAX)).value
        zeta1 = d("zeta1", params.zeta1, descriptor(
            "Actuator-1 damping ratio zeta1 = D1d / (2 sqrt(M1d K1d)).", low=0.0, high=ZETA_MAX)).value
        M_d = float(d("M_d", 0.0, descriptor(
            "Desired output inertia, kg m^2; 0: the joint's own M (eq. 15, 30).", low=0.0, high=10.0,
            read_only=True)).value)
        M1d = float(d("M1d", 0.0, descriptor(
            "Desired actuator-1 inertia, kg m^2; 0: M~1 (eq. 29-30).", low=0.0, high=10.0,
            read_only=True)).value)
        ramp_time = float(d("ramp_time", 0.25, descriptor(
            "Seconds of message time over which a live gain change takes effect (smoothstep).",
            low=0.01, high=10.0)).value)
        input_timeout = float(d("input_timeout", 0.1, descriptor(
            "Seconds without a complete sample before the command is zeroed.", low=0.002, high=10.0)).value)
        saturation_timeout = float(d("saturation_timeout", DEFAULT_SATURATION_TIMEOUT, descriptor(
            "Longest unbroken time (s, message time) the command may stay limited before the controller "
            "commands zero and stops until ~/resume.", low=0.01, high=10.0)).value)
        resume_tolerance = float(d("resume_tolerance", 0.01, descriptor(
            "After an input gap or timeout the reference is kept if the output is within this (rad) of where "
            "the last sample had it; otherwise it is re-initialised there.", low=0.0, high=1.0)).value)
        delay_compensation = bool(d("delay_compensation", True, descriptor(
            "Apply eq. 42 to the state predicted lead_cycles periods ahead under the command in flight."
        )).value)
        period = float(d("period", 1e-3, descriptor(
            "SYNC period of the drives, s.", low=1e-4, high=0.1, read_only=True)).value)
        lead = float(d("lead_cycles", 1.5, descriptor(
            "Prediction horizon in SYNC periods (1.5: sample at k, command acts over k+1..k+2).",
            low=0.0, high=5.0, read_only=True)).value)
        diag_period = float(d("diagnostic_period", 1.0, descriptor(
            "Seconds between /diagnostics messages.", low=0.05, high=60.0, read_only=True)).value)

        targets = GainTargets(Kd=float(Kd), zeta=float(zeta), zeta1=float(zeta1))
        try:
            self.step = ImpedanceStep(m, targets, predictor=StatePredictor(m, period, lead),
                                      M_d=M_d if M_d > 0.0 else None, M1d=M1d if M1d > 0.0 else None,
                                      ramp_time=ramp_time, max_gap=input_timeout,
                                      saturation_timeout=saturation_timeout, resume_tolerance=resume_tolerance,
                                      compensation=compensation_of(m))
        except ValueError as exc:
            raise StartupError(str(exc)) from exc
        self.step.delay_compensation = delay_compensation
        gains = self.step.law.gains
        self.period = period

        clock = NodeClock(self)
        self.clock = clock
        self.reference_gate = SetpointGate("reference")     # rdja/reference: its stamps and its range
        self.reference_limits = ReferenceLimits.from_params(params)
        book = InputBook(self.get_logger(), ("malformed", "stale"))
        self.part = part = ImpedancePart(self.step, JointStateOut(self, RDJA.actuator_commands, RDJA_ACTUATORS), book,
                                         clock.now_ns, self.get_logger(), self._publish_diagnostics, input_timeout,
                                         composed=composed)
        # The sample pair is served by the hot path's thread; everything else by the executor, holding its lock.
        self.hot_path = hot = HotPath(self, "samples")
        if not composed:
            pairing = StampPairing(book, lambda: self.step.last_ns, clock.now_ns, self._step)
            hot.subscribe(JointState, RDJA.joint_states, pairing.on_joint_states, qos.CONTROL, raw=True)
            hot.subscribe(WrenchStamped, RDJA.external_wrench, pairing.on_wrench, qos.CONTROL, raw=True)
            watch_own_driver(self, RDJA.actuator_commands, self._on_hold, hot.locked)
        subscribe_input(self, JointState, RDJA.reference, hot.locked(self._on_reference), best_effort=True)
        self.create_service(Trigger, "~/resume", hot.locked(self._on_resume))
        self.diagnostics = DiagnosticsPublisher(self)
        self.add_on_set_parameters_callback(hot.locked(self._check_parameters))
        self.add_post_set_parameters_callback(hot.locked(self._apply_parameters))
        # The input timeout is checked from a thread of its own: a 50 Hz executor timer costs a quarter of a core.
        self.timeout_ticker = Ticker(hot, min(0.02, input_timeout / 4.0), part.check_timeout, "input-timeout")
        self.create_timer(diag_period, hot.locked(self._publish_diagnostics))
        self.get_logger().info(
            f"{params.name}: Kd = {gains.Kd:g} N m/rad (K1d = {gains.K1d:.4g}), zeta = {gains.zeta:g}, "
            f"zeta1 = {gains.zeta1:g}, M_d = {gains.M_d:.4g} kg m^2, delay compensation "
            f"{'on' if delay_compensation else 'off'}"
            + (f"; compensating {self.step.compensation.compensation.describe()}" if self.step.compensation else ""))
        hot.start()
        self.timeout_ticker.start()

    def destroy_node(self) -> None:
        self.timeout_ticker.stop()
        self.hot_path.stop()
        super().destroy_node()

    def loop_side(self) -> Side[ImpedanceStep, ImpedancePart]:
        """For the composed loop: the step, the part as its observer, the node's hot path."""
        return Side(self.step, self.part, self.hot_path)

    # ---------------------------------------------------------------------------------- gains

    def _check_parameters(self, params: Sequence[Parameter]) -> SetParametersResult:
        new = {p.name: p.value for p in params}
        m = self.model
        for name in _GAIN_NAMES:
            if name in new:
                why = float_reason(name, new[name], low=0.0, low_open=True,
                                   high=ZETA_MAX if name != "Kd" else None)
                if why:
                    return refuse(why)
        if "Kd" in new and float(new["Kd"]) >= m.K2:
            return refuse(f"Kd = {float(new['Kd']):g} N m/rad must stay below the springs' K2 = {m.K2:.5g} "
                          "N m/rad: K1d = 1/(1/Kd - 1/K2) would not be positive (eq. 50)")
        if any(n in new for n in _GAIN_NAMES):
            try:
                self.step.gains_for(self._targets(new))
            except ValueError as exc:
                return refuse(str(exc))
        if "resume_tolerance" in new:
            why = float_reason("resume_tolerance", new["resume_tolerance"], low=0.0, unit="rad")
            if why:
                return refuse(why)
        for name, unit in (("ramp_time", "s"), ("input_timeout", "s"), ("saturation_timeout", "s")):
            if name in new:
                why = float_reason(name, new[name], low=0.0, low_open=True, unit=unit)
                if why:
                    return refuse(why)
        return SetParametersResult(successful=True)

    def _targets(self, new: dict[str, Any]) -> GainTargets:
        t = self.step.targets
        return GainTargets(Kd=float(new.get("Kd", t.Kd)), zeta=float(new.get("zeta", t.zeta)),
                           zeta1=float(new.get("zeta1", t.zeta1)))

    def _apply_parameters(self, params: Sequence[Parameter]) -> None:
        new = {p.name: p.value for p in params}
        st = self.step
        if "ramp_time" in new:
            st.ramp_time = float(new["ramp_time"])
        if "input_timeout" in new:
            self.part.input_timeout = st.max_gap = float(new["input_timeout"])
        if "saturation_timeout" in new:
            st.saturation.limit = float(new["saturation_timeout"])
        if "resume_tolerance" in new:
            st.resume_tolerance = float(new["resume_tolerance"])
        if "delay_compensation" in new:
            st.delay_compensation = bool(new["delay_compensation"])
        if any(n in new for n in _GAIN_NAMES):
            t = self._targets(new)
            st.retarget(t)   # an immutable target the step takes up at its next sample
            self.get_logger().info(
                f"gains ramp to Kd = {t.Kd:g}, zeta = {t.zeta:g}, zeta1 = {t.zeta1:g} over {st.ramp_time:g} s")

    # ---------------------------------------------------------------------------------- input

    def _on_reference(self, msg: JointState) -> None:
        try:
            r = read_joint_state(msg, ("output",), require=("position",))
        except MessageError as exc:
            self.part.book.drop("malformed", RDJA.reference, str(exc))
            return
        assert r.position is not None
        ref = Reference(float(r.position[0]), float(r.velocity[0]) if r.velocity is not None else 0.0, RDJA.reference)
        bad = self.reference_limits.reason(ref.q_d, ref.q_d_dot)
        why = self.reference_gate.offer(r.stamp_ns, self.clock.now_ns(), bad)
        if why:
            self.part.book.drop("malformed" if bad else "stale", RDJA.reference,
                                f"reference refused, keeping the last one: {why}", throttled=False)
            return
        self.step.set_reference(ref)
        self.get_logger().info(f"reference q_d = {ref.q_d:.6g} rad, q_d' = {ref.q_d_dot:.6g} rad/s")

    # ---------------------------------------------------------------------------------- control step

    def _step(self, estimate: JointEstimate) -> None:
        """Separate processes: a sample pair -> the step -> its part."""
        t0 = time.perf_counter()
        out = self.step.step(estimate)
        self.part.controlled(out, time.perf_counter() - t0)

    def _on_resume(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        del request
        stopped = self.step.stopped
        self.reference_gate.forget()
        self.step.request_resume("~/resume" + (f" (stopped: {stopped})" if stopped else ""))
        response.success = True
        response.message = ("will re-initialise from the output angle of the next sample"
                            + (" and command again" if stopped else ""))
        return response

    def _on_hold(self, hold: DriveHold) -> None:
        """Separate processes: the hold of this controller's own driver, from its safety status."""
        self.part.hold(hold)
        self.step.driver_holds(hold.reason if hold.holding else "")
        self.part.log_hold()

    # ---------------------------------------------------------------------------------- diagnostics

    def _publish_diagnostics(self) -> None:
        st = self.step
        g, targets, ref = st.law.gains, st.targets, st.reference
        level, message, part_values = self.part.status()
        values: dict[str, object] = {
            "Kd_Nm_rad": g.Kd, "K1d_Nm_rad": g.K1d, "zeta": g.zeta, "zeta1": g.zeta1, "M_d_kgm2": g.M_d,
            "D_d_Nms_rad": g.D_d, "D1d_Nms_rad": g.D1d, "wn_rad_s": g.wn, "wn1_rad_s": g.wn1,
            "target_Kd_Nm_rad": targets.Kd, "target_zeta": targets.zeta, "target_zeta1": targets.zeta1,
            "ramping": st.ramping, "ramp_time_s": st.ramp_time,
            "max_torque_step_fraction": SMOOTHSTEP_MAX_SLOPE * self.period / st.ramp_time,
            "q_d_rad": 0.0 if ref is None else ref.q_d,
            "q_d_source": "none yet: will hold the first sample's output angle" if ref is None else ref.source,
            **part_values}
        self.diagnostics.publish([diagnostic_status(
            f"{self.get_name()}: impedance", self.parameter_set, level, message, values)])


def main(args: Sequence[str] | None = None) -> int:
    """``ros2 run rdja_control impedance_controller``."""
    return run_node(ImpedanceController, NODE_NAME, args)


if __name__ == "__main__":
    raise SystemExit(main())

