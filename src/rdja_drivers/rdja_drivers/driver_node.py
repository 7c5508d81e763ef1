"""can_motor_driver: the CiA 402 master of the drives of one mechanism, as a ROS 2 lifecycle node.

It loads a hardware file (``hardware``, default ``nagai2011``; :mod:`rdja_drivers.hardware`), and with
``autostart`` (default) configures itself (bus up, drives configured by SDO, NMT start, SYNC every
``sync_period``) and activates (drives to operation enabled), so ``ros2 run`` alone gives a running
joint. Lifecycle transitions: configure = bring-up, activate = enable the drives and apply commands,
deactivate = power the drives off (shutdown 0x06), cleanup = stop the cycle and close the bus,
shutdown = disable (0x06, 0x00), NMT stop, close. See :mod:`rdja_drivers.master` for the cycle. Its parts
are in :mod:`rdja_drivers.node`: parameters (descriptors, validation), diagnostics, services, simulation.

Topics (relative names, mechanism from the hardware file; :mod:`rdja_msgs_py.names`):

* publishes ``rdja/actuator_states`` (actuator1, actuator2: q_Ai rad on the actuator side, velocity
  rad/s, effort tau_Ai = N_i x motor torque, N m) or ``arm/actuator_states`` (mono, flexor, extensor:
  motor angles alpha1, phi12, epsilon12 rad, velocity, effort = motor torque N m) and
  ``arm/joint_states`` (joint1, joint2: theta from the joint encoders on 0x60E4), once per SYNC while
  active, stamped with the SYNC time;
* subscribes ``rdja/actuator_commands`` (effort tau_Ami, N m actuator side) or ``arm/actuator_commands``
  (position: motor angle set-points, rad). A command with wrong names or lengths, a missing field or a
  NaN is refused with a log line and changes nothing on the bus; so is, once a controller has answered the
  samples, a command that answers none of them (another publisher's; until the driver is configured anew,
  :mod:`rdja_drivers.node.command_source`).
  Composed (built with ``composed=True``) it subscribes nothing there: the container's control loop
  (:meth:`CanMotorDriver.set_control_loop`) runs at every SYNC of the master and hands it its commands.
  Either way a publisher on the command topic that is not the driver's controller is named in a WARN;
* with ``simulate:=true``: subscribes ``<mech>/sim/external_wrench`` (WrenchStamped, QoS SCHEDULED_INPUT;
  RDJ-DA torque.z at the output joint in frame ``output``, arm force x, y at the end effector in frame
  ``base_link``) and publishes ``<mech>/sim/ground_truth`` (names and fields in
  :mod:`rdja_drivers.sim.plant`);
* ``/diagnostics``: bus (state, frames, measured worst-case load, send failures, bus-off,
  re-initialisations), cycle (period p50/p99/max, missed cycles, CPU), commands, safety (fault stop),
  one status per drive (CiA 402 state, statusword, last EMCY), and the simulation;
* ``/clock`` (rosgraph_msgs/Clock) with ``lockstep:=true``: the simulated time, which also stamps every
  message; other nodes follow it with ``use_sim_time:=true``.

Services (std_srvs/Trigger, as ros2_canopen names them; :mod:`rdja_drivers.node.services`): ``~/init``
brings the chain up from whatever state (homing the drives whose hardware entry gives a homing method
first: until then the driver refuses to enable them, autostart included), ``~/halt`` quick-stops every
drive (holding position) until ``~/recover``, ``~/recover`` resets faults and re-enables every drive; both
say every drive's state.
Safety (:mod:`rdja_drivers.safety`, parameters in :mod:`rdja_drivers.node.safety`): the timing
watchdog, the URDF limits and the stop reactions; commands with absurd stamps are refused. Debug
services of the simulation (only with ``simulate:=true``):
``~/sim/<drive>/inject_fault`` makes that simulated drive fault (EMCY 0x2310 on the bus, statusword
Fault), ``~/sim/kill_master`` stops the master's cycle abruptly, sending nothing more (the drives' own
RPDO deadline monitoring then stops them).

A driver whose name (and namespace) the graph shows already, within 4 s of rclpy's init, refuses to start
(exit 2): a second stack on the same domain would mix both joints' topics; one the graph shows later (a
discovery slower than that) is an ERROR on /diagnostics (the ``commands`` status) and in the log.

SIGINT disables the drives (controlword 0x06 shutdown, then 0x00 disable voltage), sends NMT stop and exits
with status 0.

Threads: the executor (subscriptions, services, parameters) runs in the main thread; the CAN cycle, the
simulation and the CAN receive path run in threads of their own and hand their samples to a publishing
thread (a reliable DDS writer may block on a slow reader; the cycle must not), and /diagnostics has a
thread that publishes every ``diagnostic_period`` and at once on a fault or a timeout.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Sequence

import numpy as np
import numpy.typing as npt
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.msg import SetParametersResult
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.executors import SingleThreadedExecutor
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState

from rdja_description.params import ParameterError
from rdja_drivers.hardware import HardwareSpec, load_hardware
from rdja_drivers.master import BusConfig, Cia402Master, MasterError, Sample
from rdja_drivers.node.command_source import CommandSource
from rdja_drivers.node.diagnostics import DriverDiagnostics
from rdja_drivers.node.graph_watch import GraphWatch
from rdja_drivers.node.parameters import NODE_NAME, declare_parameters, timeout_reason
from rdja_drivers.node.safety import command_stamp_reason, declare_safety
from rdja_drivers.node.services import DriverServices
from rdja_drivers.node.shared import Publishing, Refusals
from rdja_drivers.node.simulation import SimulationHost
from rdja_drivers.sim.plant import ground_truth_names
from rdja_drivers.sim.simulated_hardware import SimulatedHardware
from rdja_msgs_py import qos
from rdja_msgs_py.conversions import (
    MessageError,
    read_joint_values,
)
from rdja_msgs_py.hotpath import HotPath
from rdja_msgs_py.loop import ControlLoop
from rdja_msgs_py.names import CLOCK, DIAGNOSTICS, topics_for
from rdja_msgs_py.node_support import (
    StartupError,
    accept_whole_numbers,
    check_node_parameters,
    freeze_heap,
    init_or_reason,
    raise_hot_path_error,
    refuse,
    refuse_duplicate,
    spin,
)
from rdja_msgs_py.publishing import ClockOut, JointStateOut

__all__ = ["NODE_NAME", "CanMotorDriver", "main"]


Vec = npt.NDArray[np.float64]


class CanMotorDriver(LifecycleNode):
    """The CiA 402 CAN master node (and, with simulate, the simulated drives and plant it hosts)."""

    def __init__(self, *, composed: bool = False) -> None:
        super().__init__(NODE_NAME)
        accept_whole_numbers(self)
        self.p = declare_parameters(self)
        self.safety = declare_safety(self)
        self.command_timeout = self.p.command_timeout
        try:
            self.hw: HardwareSpec = load_hardware(self.p.hardware_name)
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
        self._clock_pub = ClockOut(self, CLOCK, 10) if self.p.lockstep else None
        # The commands are served by a hot path of their own (the executor keeps the ~20 services); composed,
        # the control loop hands them to the master.
        self.hot_path = HotPath(self, "commands")
        self.composed = composed
        self.command_source = CommandSource()
        if not composed:
            self.hot_path.subscribe(JointState, topics.actuator_commands, self._on_command, qos.CONTROL, raw=True)
        self.control_loop: ControlLoop | None = None
        self.master: Cia402Master | None = None
        self.lifecycle = "unconfigured"
        self._active = False
        self.publishing = Publishing()
        self._released = False
        self.refusals = Refusals(self.get_logger())
        self.simulation = SimulationHost(
            self.hw, self.p, topics,
            truth=JointStateOut(self, topics.sim_ground_truth, ground_truth_names(self.hw)),
            subscribe=self.hot_path.subscribe, create_service=self.create_service, master=self._master,
            refuse=self.refusals.refuse, wake=self._wake, logger=self.get_logger(),
            publishing=self.publishing) if self.p.simulate else None
        self.diagnostics = DriverDiagnostics(
            self.create_publisher(DiagnosticArray, DIAGNOSTICS, qos.DIAGNOSTICS), p=self.p, hw=self.hw,
            safety=self.safety, master=self._master, lifecycle=self._lifecycle,
            command_timeout=self._command_timeout, refusals=self.refusals, publishing=self.publishing,
            simulation=self.simulation, qualified_name=self.get_fully_qualified_name(),
            graph=GraphWatch(self.resolve_topic_name(topics.actuator_commands), (self.get_name(), self.get_namespace()),
                             self.get_fully_qualified_name(), composed=composed,
                             publishers=self.get_publishers_info_by_topic, nodes=self.get_node_names_and_namespaces,
                             logger=self.get_logger()))
        self.trigger_services = DriverServices(self.create_service, master=self._master, lifecycle=self._lifecycle,
                                               start=self.start, wake=self._wake, logger=self.get_logger(),
                                               simulation=self.simulation)
        self.get_logger().info(
            f"hardware {self.hw.name} ({self.hw.mechanism}, {len(self.hw.drives)} drives, {self.hw.mode}) on "
            f"{self.p.interface}:{self.p.channel}" + (" with simulated drives" if self.p.simulate else "")
            + (" in lockstep" if self.p.lockstep else ""))
        self.hot_path.start()

    @property
    def sim(self) -> SimulatedHardware | None:
        """The simulated hardware while it runs (simulate:=true, configured)."""
        return self.simulation.sim if self.simulation is not None else None

    # What the helpers are given (callables: the values change while the node runs).

    def _master(self) -> Cia402Master | None:
        return self.master

    def _lifecycle(self) -> str:
        return self.lifecycle

    def _command_timeout(self) -> float:
        return self.command_timeout

    def _wake(self) -> None:
        """Publish the diagnostics now (an event worth showing at once)."""
        self.diagnostics.wake()

    def destroy_node(self) -> None:
        self.hot_path.stop()
        super().destroy_node()

    # --------------------------------------------------------------------------------- parameters

    def _check_parameters(self, params: Sequence[Parameter]) -> SetParametersResult:
        for p in params:
            if p.name == "command_timeout":
                why = timeout_reason(p.value, self.p.sync_period)
                if why:
                    return refuse(why)
        return SetParametersResult(successful=True)

    def _apply_parameters(self, params: Sequence[Parameter]) -> None:
        for p in params:
            if p.name == "command_timeout":
                self.command_timeout = float(p.value)
                if self.master is not None:
                    self.master.command_timeout = self.command_timeout
                self.get_logger().info(f"command_timeout = {self.command_timeout:g} s")

    # ---------------------------------------------------------------------------------- lifecycle

    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        try:
            if self.simulation is not None:
                self.simulation.start()
            self.command_source.reset()
            self.master = Cia402Master(
                self.hw, BusConfig(self.p.interface, self.p.channel, self.p.bitrate, self.p.can_log),
                self.p.sync_period,
                command_timeout=self.command_timeout, lockstep=self.p.lockstep, lockstep_wait=self.p.lockstep_wait,
                lockstep_rate=self.p.lockstep_rate,
                on_sample=self._on_sample, on_event=self._on_event, safety=self.safety,
                bus_factory=self.simulation.bus_factory if self.simulation is not None else None,
                timing=self.p.timing)
            self.master.configure()
        except (MasterError, ValueError, OSError) as exc:
            self.get_logger().error(f"configure failed: {exc}")
            self._close_hardware()
            return TransitionCallbackReturn.FAILURE
        self.lifecycle = "inactive"
        self.get_logger().info(f"bus up: {len(self.hw.drives)} drives configured, SYNC every "
                               f"{self.p.sync_period * 1e3:g} ms")
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        assert self.master is not None
        try:
            self.master.enable()
        except MasterError as exc:
            self.get_logger().error(f"activate failed: {exc}")
            return TransitionCallbackReturn.FAILURE
        self._active = True
        self.lifecycle = "active"
        self.master.install_loop(self.control_loop)
        self.get_logger().info(self.master.enabled_text())
        return super().on_activate(state)

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._active = False
        self.lifecycle = "inactive"
        if self.master is not None:
            self.master.install_loop(None)
            try:
                self.master.disable()
            except MasterError as exc:
                self.get_logger().warning(f"deactivate: {exc}")
        return super().on_deactivate(state)

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._close_hardware()
        self.lifecycle = "unconfigured"
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.release()
        return TransitionCallbackReturn.SUCCESS

    def on_error(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._close_hardware()
        self.lifecycle = "unconfigured"
        return TransitionCallbackReturn.SUCCESS

    def start(self, home: bool = False) -> bool:
        """Configure and activate (autostart and ``~/init``; ``home``: ``~/init`` homes the drives that need it
        before they are enabled); whether the drives are enabled."""
        if self.lifecycle == "unconfigured" and self.trigger_configure() != TransitionCallbackReturn.SUCCESS:
            return False
        if home and self.lifecycle == "inactive" and self.master is not None:
            try:
                done = self.master.home()
            except MasterError as exc:
                self.get_logger().error(f"homing failed: {exc}")
                return False
            if done:
                self.get_logger().info(done)
        if self.lifecycle == "inactive" and self.trigger_activate() != TransitionCallbackReturn.SUCCESS:
            return False
        return self.lifecycle == "active"

    def compose_start(self) -> None:
        """In a composed container, once every node of the process exists: autostart as ``main()`` does."""
        if self.p.autostart and not self.start():
            self.get_logger().error("autostart failed: the node stays up; call ~/init to retry")

    def set_control_loop(self, loop: ControlLoop | None) -> None:
        """Run ``loop`` at every SYNC while the drives are active, on every master from now on (the master is
        made at configure, again after ``~/init``): the composed container's (:class:`rdja_msgs_py.loop.LoopHost`)."""
        self.control_loop = loop
        if self.master is not None and self._active:
            self.master.install_loop(loop)

    def _close_hardware(self) -> None:
        self._active = False
        if self.master is not None:
            self.master.install_loop(None)
            try:
                self.master.shutdown()
            except Exception as exc:
                self.get_logger().error(f"closing the bus: {exc}")
            self.master = None
        if self.simulation is not None:
            self.simulation.stop()

    def release(self) -> None:
        """Disable the drives, NMT stop, close the bus and stop the simulation (idempotent)."""
        if self._released:
            return
        self._released = True
        self._close_hardware()
        self.diagnostics.stop()
        self.lifecycle = "finalized"

    # ----------------------------------------------------------------------------------- data in

    def _on_command(self, data: bytes) -> None:
        master = self.master
        try:
            arrays = read_joint_values(data, self.hw.actuator_names,
                                      require=("position",) if self.csp else ("effort",))
            values = arrays.position if self.csp else arrays.effort
            assert values is not None
        except MessageError as exc:
            self.refusals.refuse(f"command on {self.topics.actuator_commands}", str(exc))
            return
        if master is None or not self._active:
            return
        if arrays.stamp_ns is not None:
            why = command_stamp_reason(arrays.stamp_ns, master.now, self.command_timeout, self.p.lockstep)
            if why:
                self.refusals.refuse(f"command on {self.topics.actuator_commands}", why)
                return
        why = self.command_source.refusal(arrays.stamp_ns)
        if why:
            self.refusals.refuse(f"command on {self.topics.actuator_commands}", why)
            return
        try:
            master.set_command(values, arrays.stamp_ns)
        except ValueError as exc:
            self.refusals.refuse(f"command on {self.topics.actuator_commands}", str(exc))

    # ---------------------------------------------------------------------------------- data out

    def _on_sample(self, s: Sample) -> None:
        """From the CAN cycle: /clock (lockstep), then the states of the SYNC.

        Published from the cycle's own thread: rclpy holds the GIL while it publishes, so a thread of its
        own would not keep a slow DDS writer from holding up the cycle, only add a hand-off per sample.
        """
        publishing = self.publishing
        if not publishing.on:
            return
        try:
            ns = round(s.stamp * 1e9)
            if self._clock_pub is not None:
                self._clock_pub.publish(ns)
            if self._active:
                if not self.composed:
                    self.command_source.published(ns)
                self._states.publish(ns, s.position, s.velocity, s.effort)
                if self._joints is not None:
                    self._joints.publish(ns, s.joint_position, s.joint_velocity)
        except Exception:   # the context is shutting down
            publishing.stop()

    def _on_event(self, level: str, text: str) -> None:
        log = self.get_logger()
        if level == "error":                # (rclpy: one severity per call site)
            log.error(text)
        elif level == "warn":
            log.warning(text)
        else:
            log.info(text)
        self._wake()                # every event at once (a stop, a hold's end: a controller re-initialises on it)




def _discard(node: CanMotorDriver | None) -> None:
    """A node that does not start: its threads stopped, destroyed; rclpy shut down."""
    if node is not None:
        node.release()
        node.destroy_node()
    rclpy.try_shutdown()


def main(args: list[str] | None = None) -> int:
    """Entry point of ``ros2 run rdja_drivers can_motor_driver``."""
    sys.setswitchinterval(2e-4)       # let the cycle thread in within 0.2 ms of its deadline
    since = time.monotonic()          # discovery of the domain begins with rclpy's init
    why = init_or_reason(args)
    if why:
        print(f"[{NODE_NAME}] cannot start: {why}", file=sys.stderr, flush=True)
        return 2
    made: CanMotorDriver | None = None
    try:
        node = made = CanMotorDriver()
        check_node_parameters(node, args)
        refuse_duplicate(node, since, node.p.discovery_wait)
    except (StartupError, ParameterError, InvalidParameterValueException, InvalidParameterTypeException,
            ValueError) as exc:
        print(f"[{NODE_NAME}] cannot start: {exc}", file=sys.stderr, flush=True)
        _discard(made)
        return 2
    except KeyboardInterrupt:
        _discard(made)
        return 0
    if node.simulation is not None:
        node.simulation.synchronous = False    # a process of its own: the simulation in its own thread
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    try:
        freeze_heap()                          # the node: out of the collector's sight ...
        if node.p.autostart and not node.start():
            node.get_logger().error("autostart failed: the node stays up; call ~/init to retry")
        freeze_heap(collect=False)             # ... and its master and simulation (no 40 ms pass: the cycle runs)
        spin(executor)
    finally:
        node.release()
        executor.shutdown(timeout_sec=0.5)
        node.destroy_node()
        rclpy.try_shutdown()
    raise_hot_path_error(node)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
