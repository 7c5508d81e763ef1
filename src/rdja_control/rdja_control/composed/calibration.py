"""rdja_calibration: the calibration experiment (:mod:`rdja_control.calibration.experiment`) as the node that
commands the drives in the controller's place.

``composed_stack --calibrate`` hosts it instead of the estimator and ``impedance_controller`` (built with
``composed=True``: :meth:`CalibrationExcitation.control_loop` is the loop the driver's master runs at every
SYNC, :class:`CalibrationLoop`; in lockstep the plant waits for its command); ``rdja-calibrate run`` on a
running stack creates it in its own process, on DDS. It answers every ``rdja/actuator_states`` sample with
``rdja/actuator_commands`` (effort tau_Am, actuator side, stamped with the sample's stamp; composed: the
loop's command, published for the record) once ``~/start`` (std_srvs/Trigger) is called, and sends the
experiment's known output load on ``rdja/sim/external_wrench`` ahead of the joint's present
(:class:`~rdja_control.tools.demo_sweep.SweepSender`, the demo's sweep sender: the simulated plant applies
each from its stamp; on a bench without a simulated plant nobody applies it, and the load is the bench's
own, recorded as its own topic).

Before ``~/start`` it commands nothing (the driver keeps the joint in its hold after start-up, which the
first command releases). After the experiment it keeps the joint at the plan's last reference. When the
joint leaves the experiment's safe range (:meth:`~rdja_control.calibration.experiment.ExcitationPlan.unsafe`)
it stops commanding: the driver's ``command_timeout`` then stops the drives and holds the joint, and the
state says why (``aborted``).

Parameters: ``parameter_set`` (the nominal set whose model gives the plan's feed-forward and safe range,
read-only), ``scale`` (the experiment's length, :func:`~rdja_control.calibration.experiment.plan_experiment`,
read-only), ``period`` (the SYNC period, s, read-only). /diagnostics status ``rdja_calibration: excitation``:
``state`` (waiting, running, finished, aborted), ``phase``, ``progress_s``, ``duration_s``, ``commands``,
``reason``.
"""

from __future__ import annotations

import math
import time
from typing import Any

from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from rdja_control.calibration.experiment import ExcitationPlan, plan_experiment
from rdja_control.tools.demo_graph import SWEEP_QOS
from rdja_control.tools.demo_sweep import SweepSender
from rdja_description.params import ParameterError, load_rdja
from rdja_description.rdja.model import RdjaModel
from rdja_msgs_py import qos
from rdja_msgs_py.conversions import MessageError, diagnostic_status, read_joint_values
from rdja_msgs_py.hotpath import HotPath, Ticker
from rdja_msgs_py.loop import Command, Sample
from rdja_msgs_py.names import OUTPUT_FRAME, RDJA, RDJA_ACTUATORS
from rdja_msgs_py.node_support import StartupError, descriptor
from rdja_msgs_py.publishing import DiagnosticsPublisher, JointStateOut, TorqueOut

__all__ = ["NODE_NAME", "STATUS", "CalibrationExcitation", "CalibrationLoop"]

NODE_NAME = "rdja_calibration"
#: The name of its /diagnostics status.
STATUS = f"{NODE_NAME}: excitation"
#: How far ahead of the joint's present the load is sent, s (as the demo's sweep), and in batches of periods.
AHEAD = 0.5
BATCH = 25
#: Seconds between /diagnostics statuses (wall clock).
DIAGNOSTIC_PERIOD = 0.5


class _Load:
    """The plan's known load as the sweep sender takes a plan: torque(t), duration."""

    def __init__(self, plan: ExcitationPlan) -> None:
        self.plan = plan
        self.duration = plan.duration

    def torque(self, t: float) -> float:
        return self.plan.load(t)


class CalibrationExcitation(Node):
    """Commands the drives through the experiment (see the module)."""

    def __init__(self, *, composed: bool = False, **kwargs: Any) -> None:
        super().__init__(NODE_NAME, **kwargs)
        d = self.declare_parameter
        name = str(d("parameter_set", "nagai2011", descriptor(
            "Nominal parameter set of the joint: the experiment's feed-forward and safe range.",
            read_only=True)).value)
        scale = float(d("scale", 1.0, descriptor(
            "Length of the experiment relative to the full one (about a minute of the joint's time).",
            low=0.1, high=10.0, read_only=True)).value)
        self.period = float(d("period", 1e-3, descriptor("SYNC period of the drives, s.", low=1e-4, high=0.1,
                                                         read_only=True)).value)
        try:
            self.plan = plan_experiment(RdjaModel.from_params(load_rdja(name)), scale)
        except (ParameterError, ValueError) as exc:
            raise StartupError(f"parameter_set {name!r}, scale {scale:g}: {exc}") from exc
        self.parameter_set = name
        self.state = "waiting"
        self.reason = ""
        self.commands = 0
        self.t_now = math.nan          # the latest sample's stamp, s
        self._armed = False
        self.out = JointStateOut(self, RDJA.actuator_commands, RDJA_ACTUATORS)
        self.load_out = TorqueOut(self, RDJA.sim_external_wrench, OUTPUT_FRAME, SWEEP_QOS)
        self.sender = SweepSender(_Load(self.plan), self.load_out.publish, period=self.period, ahead=AHEAD,
                                  batch=BATCH, lead=0.2, tail=0.3)
        self.diagnostics = DiagnosticsPublisher(self)
        self.hot_path = hot = HotPath(self, "calibration-samples")
        if not composed:
            hot.subscribe(JointState, RDJA.actuator_states, self._on_sample, qos.CONTROL, raw=True)
        self.create_service(Trigger, "~/start", hot.locked(self._on_start))
        self._last_status = 0.0
        self.ticker = Ticker(hot, DIAGNOSTIC_PERIOD, self._publish_status, "calibration-status")
        self.get_logger().info(f"calibration experiment of {name} (scale {scale:g}): {len(self.plan.phases)} phases, "
                               f"{self.plan.duration:.1f} s of the joint's time; waiting for ~/start")
        hot.start()
        self.ticker.start()

    def destroy_node(self) -> None:
        self.ticker.stop()
        self.hot_path.stop()
        super().destroy_node()

    def _on_start(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        del request
        response.success = self.state == "waiting" and math.isfinite(self.t_now)
        if response.success:
            self._armed = True
            self.state = "running"
            self.get_logger().info(f"experiment started: {self.plan.duration:.1f} s, the load sent {AHEAD:g} s ahead")
        response.message = (f"experiment {self.state}" if math.isfinite(self.t_now)
                            else f"no sample on {RDJA.actuator_states} yet")
        return response

    def experiment_time(self) -> float:
        """Seconds into the experiment at the latest sample (negative before its first phase)."""
        t0 = self.sender.t0
        return -math.inf if t0 is None or not math.isfinite(self.t_now) else self.t_now - t0

    def control_loop(self) -> CalibrationLoop:
        """The composed container's loop: this node answers the master's samples directly."""
        return CalibrationLoop(self)

    def _on_sample(self, data: bytes) -> None:
        """Separate processes: the driver's sample over DDS -> the command, published."""
        try:
            s = read_joint_values(data, RDJA_ACTUATORS, require=("position", "velocity"))
        except MessageError:
            return                          # (the driver's samples are never malformed: nothing to answer)
        assert s.position is not None and s.velocity is not None
        tau = self.answer(s.stamp, s.position, s.velocity)
        if tau is not None:
            self.out.publish(s.stamp_ns, effort=tau)

    def answer(self, stamp: float, q_A: Any, v_A: Any) -> tuple[float, float] | None:
        """The experiment's command (N m, actuator side) for the sample at ``stamp`` s with positions ``q_A``
        (rad) and speeds ``v_A`` (rad/s), or None (not started, or aborted); the load sent ahead."""
        self.t_now = stamp
        if not self._armed or self.state == "aborted":
            return None
        self.sender.advance(stamp)
        t = self.experiment_time()
        why = self.plan.unsafe(q_A)
        if why:
            self.state, self.reason = "aborted", why
            self.get_logger().error(f"experiment aborted at {t:.3f} s: {why}; no more commands (the driver's "
                                    "command timeout stops and holds the joint)")
            return None
        tau = self.plan.command(max(t, -1.0), q_A, v_A)
        self.commands += 1
        if self.state == "running" and t >= self.plan.duration:
            self.state = "finished"
            self.get_logger().info(f"experiment finished after {self.commands} commands; holding the joint")
        return tau

    def _publish_status(self) -> None:
        now = time.monotonic()
        if now - self._last_status < DIAGNOSTIC_PERIOD * 0.9:
            return
        self._last_status = now
        t = self.experiment_time()
        phase = ""
        if math.isfinite(t) and 0.0 <= t < self.plan.duration:
            phase = self.plan.phases[self.plan.phase_at(t)[0]].name
        level = "error" if self.state == "aborted" else "ok"
        self.diagnostics.publish([diagnostic_status(
            STATUS, self.parameter_set, level, f"experiment {self.state}" + (f": {self.reason}" if self.reason else ""),
            {"state": self.state, "phase": phase, "progress_s": max(t, 0.0) if math.isfinite(t) else 0.0,
             "duration_s": self.plan.duration, "commands": self.commands, "reason": self.reason})])


class CalibrationLoop:
    """The composed loop of ``composed_stack --calibrate`` (:class:`rdja_msgs_py.loop.ControlLoop`): each
    SYNC's sample to the experiment (holding its node's lock), its command back to the master, then
    published on ``rdja/actuator_commands`` (for the record) off the command's path."""

    def __init__(self, node: CalibrationExcitation) -> None:
        self.node = node
        self._out: Command | None = None

    def update(self, sample: Sample) -> Command | None:
        node = self.node
        self._out = None
        try:
            with node.hot_path.lock:
                tau = node.answer(sample.stamp, sample.position, sample.velocity)
        except Exception as exc:
            node.hot_path.fail(exc)
            return None
        if tau is None:
            return None
        self._out = Command((float(tau[0]), float(tau[1])), sample.stamp_ns)
        return self._out

    def observe(self) -> None:
        c, self._out = self._out, None
        if c is not None and c.stamp_ns is not None:
            try:
                self.node.out.publish(c.stamp_ns, effort=c.values)
            except Exception as exc:
                self.node.hot_path.fail(exc)
