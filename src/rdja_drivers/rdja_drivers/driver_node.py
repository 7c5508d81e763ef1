"""can_motor_driver: the CiA 402 master of the drives of one mechanism, as a ROS 2 lifecycle node.

It loads a hardware file (``hardware``, default ``nagai2011``; :mod:`rdja_drivers.hardware`), and with
``autostart`` (default) configures itself (bus up, drives configured by SDO, NMT start, SYNC every
``sync_period``) and activates (drives to operation enabled), so ``ros2 run`` alone gives a running
joint. Lifecycle transitions: configure = bring-up, activate = enable the drives and apply commands,
deactivate = power the drives off (shutdown 0x06), cleanup = stop the cycle and close the bus,
shutdown = disable (0x06, 0x00), NMT stop, close. See :mod:`rdja_drivers.master` for the cycle.

Topics (relative names, mechanism from the hardware file; :mod:`rdja_msgs_py.names`):

* publishes ``rdja/actuator_states`` (actuator1, actuator2: q_Ai rad on the actuator side, velocity
  rad/s, effort tau_Ai = N_i x motor torque, N m) or ``arm/actuator_states`` (mono, flexor, extensor:
  motor angles alpha1, phi12, epsilon12 rad, velocity, effort = motor torque N m) and
  ``arm/joint_states`` (joint1, joint2: theta from the joint encoders on 0x60E4), once per SYNC while
  active, stamped with the SYNC time;
* subscribes ``rdja/actuator_commands`` (effort tau_Ami, N m actuator side) or ``arm/actuator_commands``
  (position: motor angle set-points, rad). A command with wrong names or lengths, a missing field or a
  NaN is refused with a log line and changes nothing on the bus;
* with ``simulate:=true``: subscribes ``<mech>/sim/external_wrench`` (WrenchStamped, QoS COMMAND_INPUT;
  RDJ-DA torque.z at the output joint in frame ``output``, arm force x, y at the end effector in frame
  ``base_link``) and publishes ``<mech>/sim/ground_truth`` (names and fields in
  :mod:`rdja_drivers.sim.plant`);
* ``/diagnostics``: bus (state, frames, measured worst-case load, send failures, bus-off,
  re-initialisations), cycle (period p50/p99/max, missed cycles, CPU), commands, safety (fault stop),
  one status per drive (CiA 402 state, statusword, last EMCY), and the simulation;
* ``/clock`` (rosgraph_msgs/Clock) with ``lockstep:=true``: the simulated time, which also stamps every
  message; other nodes follow it with ``use_sim_time:=true``.

Services (std_srvs/Trigger, as ros2_canopen names them): ``~/init`` brings the chain up from whatever
state (configure, activate, or re-initialise a lost or killed bus), ``~/halt`` quick-stops every drive
(zero torque, or hold position) until ``~/recover``, ``~/recover`` resets faults and re-enables every
drive (and re-initialises a lost bus). Debug services of the simulation (only with ``simulate:=true``):
``~/sim/<drive>/inject_fault`` makes that simulated drive fault (EMCY 0x2310 on the bus, statusword
Fault), ``~/sim/kill_master`` stops the master's cycle abruptly, sending nothing more (the drives' own
RPDO deadline monitoring then stops them).

SIGINT disables the drives (controlword 0x06 shutdown, then 0x00 disable voltage), sends NMT stop and
exits with status 0.

Threads: the executor (subscriptions, services, parameters) runs in the main thread; the CAN cycle, the
simulation and the CAN receive path run in threads of their own and hand their samples to a publishing
thread (a reliable DDS writer may block on a slow reader; the cycle must not), and /diagnostics has a
thread that publishes every ``diagnostic_period`` and at once on a fault or a timeout.
"""

from __future__ import annotations

import math
import sys
import threading
import time
from collections.abc import Sequence
from typing import Any

import numpy as np
import numpy.typing as npt
import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import WrenchStamped
from rcl_interfaces.msg import IntegerRange, ParameterDescriptor, SetParametersResult
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from rdja_description.params import ParameterError
from rdja_drivers.hardware import HardwareSpec, load_hardware
from rdja_drivers.master import BusConfig, Cia402Master, MasterError, MasterStatus, Sample
from rdja_drivers.sim.plant import ground_truth_names
from rdja_drivers.sim.simulated_hardware import SimulatedHardware
from rdja_drivers.sim.sync_bus import SyncSimulation
from rdja_msgs_py import qos
from rdja_msgs_py.conversions import (
    MessageError,
    diagnostic_array,
    diagnostic_status,
    read_joint_state_cdr,
    read_wrench,
)
from rdja_msgs_py.hotpath import HotPath
from rdja_msgs_py.names import BASE_FRAME, CLOCK, DIAGNOSTICS, OUTPUT_FRAME, topics_for
from rdja_msgs_py.node_support import StartupError, descriptor, float_reason, raise_hot_path_error, refuse
from rdja_msgs_py.publishing import ClockOut, JointStateOut

__all__ = ["NODE_NAME", "CanMotorDriver", "main"]

NODE_NAME = "can_motor_driver"
LOG_SUFFIXES = (".asc", ".blf", ".csv", ".db", ".log", ".mf4", ".trc", ".txt")

Vec = npt.NDArray[np.float64]


class CanMotorDriver(LifecycleNode):
    """The CiA 402 CAN master node (and, with simulate, the simulated drives and plant it hosts)."""

    def __init__(self) -> None:
        super().__init__(NODE_NAME)
        d = self.declare_parameter
        self.hardware_name = str(d("hardware", "nagai2011", descriptor(
            "Hardware file: a preset of rdja_drivers (nagai2011: RDJ-DA, 2 drives, CST; salvucci2013: 1m2b arm, "
            "3 drives, CSP) or a YAML path.", read_only=True)).value)
        self.interface = str(d("can_interface", "virtual", descriptor(
            "python-can interface: socketcan on hardware, virtual in simulation.", read_only=True)).value)
        self.channel = str(d("can_channel", "can0", descriptor(
            "python-can channel (e.g. can0).", read_only=True)).value)
        self.bitrate = int(d("bitrate", 1_000_000, ParameterDescriptor(
            description="CAN bitrate, bit/s (the bus load is reported against it).", read_only=True,
            integer_range=[IntegerRange(from_value=10_000, to_value=1_000_000, step=0)])).value)
        self.simulate = bool(d("simulate", False, descriptor(
            "Host the simulated CiA 402 drives and plant in this process (on the virtual bus).",
            read_only=True)).value)
        self.sync_period = float(d("sync_period", 0.001, descriptor(
            "SYNC period, s.", low=0.0005, high=0.1, read_only=True)).value)
        self.command_timeout = float(d("command_timeout", 0.1, descriptor(
            "Seconds without a fresh command before the drives get zero torque (CST) or hold position (CSP).",
            low=0.002, high=10.0)).value)
        self.can_log = str(d("can_log", "", descriptor(
            "File to log every CAN frame to (python-can Logger, format by extension: .asc, .blf, .log, ...); "
            "empty: none.", read_only=True)).value)
        self.autostart = bool(d("autostart", True, descriptor(
            "Configure and activate at start.", read_only=True)).value)
        self.lockstep = bool(d("lockstep", False, descriptor(
            "Simulation only: advance the plant one SYNC period per cycle as fast as the graph answers, and "
            "publish /clock.", read_only=True)).value)
        self.lockstep_wait = float(d("lockstep_wait", 0.1, descriptor(
            "Lockstep: wall-clock seconds to wait for the next command after each state (while commands come).",
            low=0.001, high=10.0,
            read_only=True)).value)
        self.diagnostic_period = float(d("diagnostic_period", 0.5, descriptor(
            "Seconds between /diagnostics messages.", low=0.05, high=60.0, read_only=True)).value)
        self._check_startup()
        try:
            self.hw: HardwareSpec = load_hardware(self.hardware_name)
        except ParameterError as exc:
            raise StartupError(f"hardware: {exc}") from exc
        self.add_on_set_parameters_callback(self._check_parameters)
        self.add_post_set_parameters_callback(self._apply_parameters)

        topics = topics_for(self.hw.mechanism)
        self.topics = topics
        self.csp = self.hw.mode == "csp"
        self._states = JointStateOut(self, topics.actuator_states, self.hw.actuator_names)
        self._joints = (JointStateOut(self, topics.joint_states, self.hw.joint_names)
                        if self.hw.joint_encoders else None)
        self._truth: JointStateOut | None = None
        self._clock_pub = ClockOut(self, CLOCK, 10) if self.lockstep else None
        self._diag = self.create_publisher(DiagnosticArray, DIAGNOSTICS, qos.DIAGNOSTICS)
        # The commands are served by a hot path of their own (the executor keeps the ~20 services).
        self.hot_path = HotPath(self, "commands")
        self.hot_path.subscribe(JointState, topics.actuator_commands, self._on_command, qos.CONTROL, raw=True)
        self.create_service(Trigger, "~/init", self._srv_init)
        self.create_service(Trigger, "~/halt", self._srv_halt)
        self.create_service(Trigger, "~/recover", self._srv_recover)
        if self.simulate:
            self.create_subscription(WrenchStamped, topics.sim_external_wrench, self._on_wrench,
                                     qos.SCHEDULED_INPUT)
            self._truth = JointStateOut(self, topics.sim_ground_truth, ground_truth_names(self.hw))
            for drive in self.hw.actuator_names:
                self.create_service(Trigger, f"~/sim/{drive}/inject_fault", self._fault_service(drive))
            self.create_service(Trigger, "~/sim/kill_master", self._srv_kill)

        self._master: Cia402Master | None = None
        self._sim: SimulatedHardware | None = None
        self._sync: SyncSimulation | None = None
        self._lifecycle = "unconfigured"
        self._active = False
        self._publishing = True
        self._released = False
        self._refused = 0
        self._last_refusal = ""
        self._last_refusal_log = -math.inf
        self._diag_lock = threading.Lock()
        self._diag_last = (time.monotonic(), time.process_time(), 0, 0)
        self._load = 0.0
        self._cpu = 0.0
        self._on_time_seen = (0, 0)     # (on time, late) at the last diagnostics
        self._on_time = math.nan        # fraction of the commands applied on time since then
        # /diagnostics from a thread of its own: every diagnostic_period, and at once on an event (a fault,
        # a timeout), without holding up the CAN cycle or the receive path that reported it.
        self._diag_wake = threading.Event()
        self._diag_stop = threading.Event()
        self._diag_thread = threading.Thread(target=self._diagnostics_loop, name="diagnostics", daemon=True)
        self._diag_thread.start()
        self.get_logger().info(
            f"hardware {self.hw.name} ({self.hw.mechanism}, {len(self.hw.drives)} drives, {self.hw.mode}) on "
            f"{self.interface}:{self.channel}" + (" with simulated drives" if self.simulate else "")
            + (" in lockstep" if self.lockstep else ""))
        self.hot_path.start()

    def destroy_node(self) -> None:
        self.hot_path.stop()
        super().destroy_node()

    # --------------------------------------------------------------------------------- parameters

    def _check_startup(self) -> None:
        if self.simulate and self.interface != "virtual":
            raise StartupError(f"simulate:=true hosts the drives on python-can's virtual bus; can_interface must "
                               f"be 'virtual', got {self.interface!r}")
        if self.lockstep and not self.simulate:
            raise StartupError("lockstep:=true advances the simulated plant: it needs simulate:=true")
        if self.can_log and not self.can_log.lower().endswith(LOG_SUFFIXES):
            raise StartupError(f"can_log: {self.can_log!r} has no log format python-can writes "
                               f"({', '.join(LOG_SUFFIXES)})")
        why = self._timeout_reason(self.command_timeout)
        if why:
            raise StartupError(why)

    def _timeout_reason(self, value: Any) -> str | None:
        why = float_reason("command_timeout", value, low=0.002, high=10.0, unit="s")
        if why:
            return why
        if float(value) < 2.0 * self.sync_period:
            return (f"command_timeout = {float(value):g} s must be at least two SYNC periods "
                    f"({2.0 * self.sync_period:g} s)")
        return None

    def _check_parameters(self, params: Sequence[Parameter]) -> SetParametersResult:
        for p in params:
            if p.name == "command_timeout":
                why = self._timeout_reason(p.value)
                if why:
                    return refuse(why)
        return SetParametersResult(successful=True)

    def _apply_parameters(self, params: Sequence[Parameter]) -> None:
        for p in params:
            if p.name == "command_timeout":
                self.command_timeout = float(p.value)
                if self._master is not None:
                    self._master.command_timeout = self.command_timeout
                self.get_logger().info(f"command_timeout = {self.command_timeout:g} s")

    # ---------------------------------------------------------------------------------- lifecycle

    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        try:
            if self.simulate:
                # The simulated drives answer in the master's own thread (rdja_drivers.sim.sync_bus).
                self._sim = SimulatedHardware(self.hw, self.channel, self.sync_period, lockstep=self.lockstep,
                                              on_ground_truth=self._on_truth, on_error=self._on_sim_error)
                self._sync = SyncSimulation(self._sim)
                self._sync.start()
            self._master = Cia402Master(
                self.hw, BusConfig(self.interface, self.channel, self.bitrate, self.can_log), self.sync_period,
                command_timeout=self.command_timeout, lockstep=self.lockstep, lockstep_wait=self.lockstep_wait,
                on_sample=self._on_sample, on_event=self._on_event,
                bus_factory=self._sync.open_bus if self._sync is not None else None)
            self._master.configure()
        except (MasterError, ValueError, OSError) as exc:
            self.get_logger().error(f"configure failed: {exc}")
            self._close_hardware()
            return TransitionCallbackReturn.FAILURE
        self._lifecycle = "inactive"
        self.get_logger().info(f"bus up: {len(self.hw.drives)} drives configured, SYNC every "
                               f"{self.sync_period * 1e3:g} ms")
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        assert self._master is not None
        try:
            self._master.enable()
        except MasterError as exc:
            self.get_logger().error(f"activate failed: {exc}")
            return TransitionCallbackReturn.FAILURE
        self._active = True
        self._lifecycle = "active"
        self.get_logger().info("drives in operation enabled")
        return super().on_activate(state)

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._active = False
        self._lifecycle = "inactive"
        if self._master is not None:
            try:
                self._master.disable()
            except MasterError as exc:
                self.get_logger().warning(f"deactivate: {exc}")
        return super().on_deactivate(state)

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._close_hardware()
        self._lifecycle = "unconfigured"
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.release()
        return TransitionCallbackReturn.SUCCESS

    def on_error(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._close_hardware()
        self._lifecycle = "unconfigured"
        return TransitionCallbackReturn.SUCCESS

    def start(self) -> bool:
        """Configure and activate (autostart and ``~/init``); whether the drives are enabled."""
        if self._lifecycle == "unconfigured" and self.trigger_configure() != TransitionCallbackReturn.SUCCESS:
            return False
        if self._lifecycle == "inactive" and self.trigger_activate() != TransitionCallbackReturn.SUCCESS:
            return False
        return self._lifecycle == "active"

    def compose_start(self) -> None:
        """In a composed container, once every node of the process exists: autostart as ``main()`` does."""
        if self.autostart and not self.start():
            self.get_logger().error("autostart failed: the node stays up; call ~/init to retry")

    def _close_hardware(self) -> None:
        self._active = False
        if self._master is not None:
            try:
                self._master.shutdown()
            except Exception as exc:
                self.get_logger().error(f"closing the bus: {exc}")
            self._master = None
        if self._sync is not None:
            self._sync.stop()
            self._sync = None
        if self._sim is not None:
            self._sim.stop()
            self._sim = None

    def release(self) -> None:
        """Disable the drives, NMT stop, close the bus and stop the simulation (idempotent)."""
        if self._released:
            return
        self._released = True
        self._close_hardware()
        self._diag_stop.set()
        self._diag_wake.set()
        if self._diag_thread is not threading.current_thread():
            self._diag_thread.join(timeout=2.0)
        self._lifecycle = "finalized"

    # ----------------------------------------------------------------------------------- data in

    def _refuse(self, what: str, why: str) -> None:
        self._refused += 1
        self._last_refusal = f"{what}: {why}"
        now = time.monotonic()
        if now - self._last_refusal_log >= 1.0:
            self._last_refusal_log = now
            self.get_logger().warning(f"refused {what} (nothing sent; {self._refused} refused so far): {why}")

    def _on_command(self, data: bytes) -> None:
        master = self._master
        try:
            arrays = read_joint_state_cdr(data, self.hw.actuator_names,
                                      require=("position",) if self.csp else ("effort",))
            values = arrays.position if self.csp else arrays.effort
            assert values is not None
        except MessageError as exc:
            self._refuse(f"command on {self.topics.actuator_commands}", str(exc))
            return
        if master is None or not self._active:
            return
        try:
            master.set_command(values, arrays.stamp_ns)
        except ValueError as exc:
            self._refuse(f"command on {self.topics.actuator_commands}", str(exc))

    def _on_wrench(self, msg: WrenchStamped) -> None:
        frame = OUTPUT_FRAME if self.hw.mechanism == "rdja" else BASE_FRAME
        try:
            stamp, force, torque = read_wrench(msg, frame)
        except MessageError as exc:
            self._refuse(f"wrench on {self.topics.sim_external_wrench}", str(exc))
            return
        if self._sim is not None:
            self._sim.set_external(force, torque, stamp)

    # ---------------------------------------------------------------------------------- data out

    def _on_sample(self, s: Sample) -> None:
        """From the CAN cycle: /clock (lockstep), then the states of the SYNC.

        Published from the cycle's own thread: rclpy holds the GIL while it publishes, so a thread of its
        own would not keep a slow DDS writer from holding up the cycle, only add a hand-off per sample.
        """
        if not self._publishing:
            return
        try:
            ns = round(s.stamp * 1e9)
            if self._clock_pub is not None:
                self._clock_pub.publish(ns)
            if self._active:
                self._states.publish(ns, s.position.tolist(), s.velocity.tolist(), s.effort.tolist())
                if self._joints is not None:
                    self._joints.publish(ns, s.joint_position.tolist(), s.joint_velocity.tolist())
        except Exception:   # the context is shutting down
            self._publishing = False

    def _on_truth(self, stamp: float, names: Sequence[str], position: Vec, velocity: Vec, effort: Vec) -> None:
        """From the simulation's thread: its ground truth."""
        out = self._truth
        if out is None or not self._publishing:
            return
        try:
            out.publish(round(stamp * 1e9), position.tolist(), velocity.tolist(), effort.tolist())
        except Exception:   # the context is shutting down
            self._publishing = False

    def _on_event(self, level: str, text: str) -> None:
        log = self.get_logger()
        {"error": log.error, "warn": log.warning}.get(level, log.info)(text)
        if level in ("error", "warn"):
            self._diag_wake.set()

    def _on_sim_error(self, text: str) -> None:
        self.get_logger().error(text)

    # ---------------------------------------------------------------------------------- services

    def _srv_init(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        master = self._master
        try:
            if self._lifecycle in ("unconfigured", "inactive"):
                response.success = self.start()
                response.message = ("drives in operation enabled" if response.success
                                    else "bring-up failed: see the log and /diagnostics")
            elif self._lifecycle == "active" and master is not None:
                if master.bus_state == "up" and master.cycle_running:
                    response.success = True
                    response.message = "already running"
                else:
                    master.reinitialise()
                    response.success = True
                    response.message = "bus re-initialised, drives in operation enabled"
            else:
                response.success = False
                response.message = f"the node is {self._lifecycle}"
        except MasterError as exc:
            response.success = False
            response.message = str(exc)
        self._diag_wake.set()
        return response

    def _srv_halt(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        master = self._master
        if master is None or self._lifecycle != "active":
            response.success = False
            response.message = f"the node is {self._lifecycle}: nothing to halt"
            return response
        try:
            master.halt()
            response.success = True
            response.message = "drives quick-stopped; ~/recover re-enables them"
        except MasterError as exc:
            response.success = False
            response.message = str(exc)
        self._diag_wake.set()
        return response

    def _srv_recover(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        master = self._master
        if master is None or self._lifecycle != "active":
            response.success = False
            response.message = f"the node is {self._lifecycle}: use ~/init"
            return response
        try:
            if master.bus_state != "up" or not master.cycle_running:
                master.reinitialise()
            else:
                master.recover()
            response.success = True
            response.message = "drives in operation enabled"
            self.get_logger().info("recovered: drives in operation enabled")
        except MasterError as exc:
            response.success = False
            response.message = str(exc)
        self._diag_wake.set()
        return response

    def _fault_service(self, drive: str) -> Any:
        def serve(request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
            return self._srv_fault(drive, response)
        return serve

    def _srv_fault(self, drive: str, response: Trigger.Response) -> Trigger.Response:
        if self._sim is None or self._sync is None or not self._sync.running:
            response.success = False
            response.message = "the simulation is not running"
            return response
        self._sim.inject_fault(drive)
        response.success = True
        response.message = f"simulated drive {drive} faulted (EMCY 0x2310)"
        self.get_logger().warning(f"debug: {response.message}")
        return response

    def _srv_kill(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        if self._master is None or not self._master.cycle_running:
            response.success = False
            response.message = "no cycle is running"
            return response
        self._master.kill()
        response.success = True
        response.message = "master cycle stopped without a frame more; ~/init re-initialises"
        self.get_logger().warning(f"debug: {response.message}")
        self._diag_wake.set()
        return response

    # ------------------------------------------------------------------------------- diagnostics

    def _diagnostics_loop(self) -> None:
        while not self._diag_stop.is_set():
            self._diag_wake.wait(self.diagnostic_period)
            self._diag_wake.clear()
            if self._diag_stop.is_set():
                return
            self._publish_diagnostics()

    def _publish_diagnostics(self) -> None:
        if not self._publishing:
            return
        with self._diag_lock:
            try:
                statuses = self._statuses()
                stamp = self._master.now if (self._master is not None and self.lockstep) else time.time()
                ns = round(stamp * 1e9)
                msg = diagnostic_array(self.get_clock().now().to_msg(), statuses)
                msg.header.stamp.sec = ns // 1_000_000_000
                msg.header.stamp.nanosec = ns % 1_000_000_000
                self._diag.publish(msg)
            except Exception:
                self._publishing = False

    def _statuses(self) -> list[DiagnosticStatus]:
        hw_id = self.hw.name
        master = self._master
        name = f"{NODE_NAME}: "
        if master is None:
            return [diagnostic_status(name + "bus", hw_id, "warn" if self._lifecycle != "finalized" else "stale",
                                      f"bus down ({self._lifecycle})",
                                      {"interface": self.interface, "channel": self.channel,
                                       "lifecycle": self._lifecycle})]
        st = master.status()
        now, cpu = time.monotonic(), time.process_time()
        t0, c0, bits0, _ = self._diag_last
        bits = st.tx_bits + st.rx_bits
        if now - t0 > 0.05:
            self._load = (bits - bits0) / (now - t0) / self.bitrate
            self._cpu = (cpu - c0) / (now - t0)
            self._diag_last = (now, cpu, bits, 0)
        out = [self._bus_status(st, hw_id), self._cycle_status(st, hw_id), self._command_status(st, hw_id),
               self._safety_status(st, hw_id)]
        for d in st.drives:
            level = "error" if d.state in ("fault", "fault reaction active") else (
                "ok" if d.state == d.target or not st.enabled else "warn")
            out.append(diagnostic_status(
                name + f"drive {d.name}", hw_id, level, d.state,
                {"node_id": d.node_id, "state": d.state, "statusword": f"0x{d.statusword:04X}", "target": d.target,
                 "last_emcy": d.emcy or "none", "emcy_count": d.emcy_count, "missing_tpdo": d.missing_tpdo,
                 "position": d.position, "velocity": d.velocity, "effort": d.effort}))
        sim = self._sim
        if sim is not None:
            out.append(diagnostic_status(
                name + "simulation", hw_id, "error" if sim.error else "ok",
                sim.error or ("lockstep" if self.lockstep else "wall clock"),
                {"running": self._sync is not None and self._sync.running, "time": sim.now(), "syncs": sim.syncs,
                 "frames_in": sim.frames_in,
                 "frames_out": sim.frames_out, "stalls_skipped": sim.stalls, "time_skipped": sim.skipped}))
        return out

    def _bus_status(self, st: MasterStatus, hw_id: str) -> DiagnosticStatus:
        level = "ok" if st.bus_state == "up" and st.cycle_running else "error"
        msg = {"up": "bus up", "recovering": "bus lost: re-initialising", "killed": "master cycle killed (debug)",
               "down": "bus down"}.get(st.bus_state, st.bus_state)
        if level == "ok" and st.send_failures:
            msg += f" ({st.send_failures} send failures)"
        return diagnostic_status(f"{NODE_NAME}: bus", hw_id, level, msg, {
            "interface": self.interface, "channel": self.channel, "bitrate": self.bitrate, "bus_state": st.bus_state,
            "tx_frames": st.tx_frames, "rx_frames": st.rx_frames, "bus_load": self._load,
            "bus_load_percent": 100.0 * self._load, "send_failures": st.send_failures,
            "receive_errors": st.receive_errors, "bus_off": st.bus_off,
            "reinitialisations": st.reinitialisations, "malformed_frames": st.malformed_frames,
            "last_error": st.last_error or "none", "can_log": self.can_log or "none"})

    def _cycle_status(self, st: MasterStatus, hw_id: str) -> DiagnosticStatus:
        T = self.sync_period
        level = "ok" if st.cycle_running else "error"
        if level == "ok" and st.cycles and st.period_p99 > T + 0.2e-3:
            level = "warn"
        return diagnostic_status(f"{NODE_NAME}: cycle", hw_id, level,
                                 f"SYNC every {T * 1e3:g} ms" + ("" if st.cycle_running else " (stopped)"), {
            "sync_period": T, "lockstep": self.lockstep, "cycles": st.cycles, "missed_cycles": st.missed_cycles,
            "late_tpdo": st.late_tpdo, "period_p50_ms": 1e3 * st.period_p50, "period_p99_ms": 1e3 * st.period_p99,
            "period_max_ms": 1e3 * st.period_max, "cpu_percent": 100.0 * self._cpu, "cycle_nice": st.cycle_nice})

    #: Below this fraction of commands applied on time the loop delay is one SYNC longer than a controller
    #: assumes by default (impedance_controller lead_cycles 1.5): warn.
    ON_TIME_WARN = 0.9

    def _command_status(self, st: MasterStatus, hw_id: str) -> DiagnosticStatus:
        stop = "holding position" if self.csp else "zero torque"
        on0, late0 = self._on_time_seen
        on, late = st.commands_on_time - on0, st.commands_late - late0
        if on < 0 or late < 0:              # a new master (configured again) counts from zero
            on, late = st.commands_on_time, st.commands_late
        self._on_time_seen = (st.commands_on_time, st.commands_late)
        self._on_time = on / (on + late) if on + late else math.nan
        if not st.enabled:
            level, msg = "ok", "drives not enabled"
        elif st.command_state == "fresh" and self._on_time < self.ON_TIME_WARN:
            level, msg = "warn", (f"commands fresh but {self._on_time:.0%} on time: the others answer older "
                                  "samples, so the loop delay is longer than one SYNC (a host too slow for this "
                                  "period; or make the controller's lead_cycles one SYNC longer)")
        elif st.command_state == "fresh":
            level, msg = "ok", "commands fresh"
        elif st.command_state == "stale":
            level, msg = "warn", f"command timeout: {stop}"
        else:
            level, msg = "ok", f"no command yet: {stop}"
        return diagnostic_status(f"{NODE_NAME}: commands", hw_id, level, msg, {
            "state": st.command_state, "commands": st.commands, "on_time": st.commands_on_time,
            "late": st.commands_late,
            "on_time_percent": 100.0 * self._on_time, "refused": self._refused,
            "last_refused": self._last_refusal or "none", "timeouts": st.command_timeouts,
            "command_timeout": self.command_timeout, "limited": st.limited})

    def _safety_status(self, st: MasterStatus, hw_id: str) -> DiagnosticStatus:
        if st.fault:
            level, msg = "error", f"fault stop: {st.fault}"
        elif st.halted:
            level, msg = "warn", "halted (quick stop)"
        else:
            level, msg = "ok", "no fault"
        return diagnostic_status(f"{NODE_NAME}: safety", hw_id, level, msg,
                                 {"fault": st.fault or "none", "halted": st.halted, "enabled": st.enabled,
                                  "lifecycle": self._lifecycle})


def main(args: list[str] | None = None) -> int:
    """Entry point of ``ros2 run rdja_drivers can_motor_driver``."""
    sys.setswitchinterval(2e-4)       # let the cycle thread in within 0.2 ms of its deadline
    rclpy.init(args=args)
    try:
        node = CanMotorDriver()
    except (StartupError, ParameterError, InvalidParameterValueException, InvalidParameterTypeException,
            ValueError) as exc:
        print(f"[{NODE_NAME}] cannot start: {exc}", file=sys.stderr, flush=True)
        rclpy.try_shutdown()
        return 2
    except KeyboardInterrupt:
        rclpy.try_shutdown()
        return 0
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    try:
        if node.autostart and not node.start():
            node.get_logger().error("autostart failed: the node stays up; call ~/init to retry")
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except RuntimeError:
        if rclpy.ok():            # not a take that raced the shutdown of the context
            raise
    finally:
        node.release()
        executor.shutdown(timeout_sec=0.5)
        node.destroy_node()
        rclpy.try_shutdown()
    raise_hot_path_error(node)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
