"""composed_stack: the node graph of one mechanism in one process, the control loop in the driver's cycle.

    ros2 run rdja_control composed_stack --ros-args -p can_motor_driver:simulate:=true
    ros2 run rdja_control composed_stack --mechanism arm --ros-args -p can_motor_driver:simulate:=true
    ros2 run rdja_control composed_stack --mechanism arm4m --ros-args -p can_motor_driver:simulate:=true
    composed_stack --ros-args -p impedance_controller:Kd:=200.0 --params-file stack.yaml

It hosts ``can_motor_driver`` (loaded by name from the ament index, :mod:`rdja_msgs_py.components`: this
package does not import rdja_drivers), ``spring_deflection_estimator`` and the mechanism's controller
(``impedance_controller`` for rdja, ``arm_1m2b_controller`` for the arm, ``arm_4m_controller`` for the 4m
arm) as separate rclpy Nodes in one
context. Each keeps its own name, parameters (node-scoped: ``-p impedance_controller:Kd:=200.0``, a
``--params-file`` with a section per node), services, /diagnostics and topics; an observer in another
process sees the graph of the separate processes.

The nodes are built with ``composed=True``: none of them subscribes a per-sample topic (actuator_states,
joint_states, external_wrench, actuator_commands). Each hands the container its side of the control loop
(its step object, its observer, its hot path) and the container builds the loop of the mechanism
(:mod:`rdja_control.composed.loop`: :class:`~rdja_control.composed.loop.RdjaLoop` or
:class:`~rdja_control.composed.loop.ArmLoop`) and installs it on the driver
(:meth:`~rdja_msgs_py.loop.LoopHost.set_control_loop`), whose master runs it at every SYNC in its cycle
thread: SYNC k's sample -> the estimator's step -> the controller's step -> the command, taken at once and
out with SYNC k+1; then the observers publish the results (DDS, the recorder's taps). The topics are
published on DDS with the same names, types and content as by separate processes, for bags,
``rdja-validate`` and plots. The driver takes commands only from the loop (no DDS subscription on
actuator_commands); it warns on /diagnostics when the graph shows another publisher there. With
``can_motor_driver:simulate:=true`` the simulated drives answer in the cycle thread too
(:mod:`rdja_drivers.sim.sync_bus`).

In wall clock the DDS writes leave the cycle thread: unless ``RMW_FASTRTPS_PUBLICATION_MODE`` is set,
the process sets it to ``ASYNCHRONOUS``, so that a message for a reader in another process (a bag
recorder, a plot) is queued and sent by Fast DDS's own thread, outside the GIL and the SYNC period
(Jazzy's rmw_fastrtps default is synchronous). The chain itself is in-process and never waits for DDS.
With ``rdja-bag record`` taking every topic, the wall-clock loop missed 11 % of its SYNCs with
synchronous writes and 4-6 % with asynchronous ones on a two-core host. In lockstep (``-p
can_motor_driver:lockstep:=true`` on the command line, as ``rdja-stack`` and the demo give it) the writes
stay synchronous: the loop has no deadline, and every sample reaches the observers (through the depth-5
history of asynchronous writes a demo's bag lost 0.5 % of its samples on a busy host).

Recording. ``--record BAG`` adds ``rdja_bag_recorder`` to the process (:mod:`rdja_control.composed.recorder`,
rosbag2's composable recorder pattern): the per-sample topics go into the bag from the threads that
publish them, with no DDS write and no recorder process (the loop's topics only as the loop publishes them:
another process's publisher on one of them is warned about, not recorded) (``--record-topics``, ``--record-all``,
``--record-params-from`` as ``rdja-bag record``'s topics, ``--all`` and ``--params-from``;
``--record-on-request``: only from a call of ``/rdja_bag_recorder/record``). The bag is closed by
``/rdja_bag_recorder/stop`` or at shutdown, after the drives are released.

Calibration. ``--calibrate`` (RDJ-DA) hosts ``rdja_calibration`` (:mod:`rdja_control.composed.calibration`,
the experiment of ``rdja-calibrate run``) in the estimator's and the controller's place: its loop
(:class:`~rdja_control.composed.calibration.CalibrationLoop`) answers every sample.

Excitation. ``--sweep SUBSET`` (``--sweep-min-dwell S``) adds ``rdja_sweep``
(:mod:`rdja_control.composed.excitation`, RDJ-DA, wall clock): the demo's eq. 43 sweep on
``rdja/sim/external_wrench`` from this process once ``/rdja_sweep/start`` is called, stamped ahead and
applied by the simulated plant from its stamps (the wall-clock demo uses it).

``--mechanism arm`` sets the defaults ``can_motor_driver:hardware:=salvucci2013`` and
``spring_deflection_estimator:mechanism:=arm``, ``--mechanism arm4m`` ``hardware:=salvucci2013_4m`` and
``mechanism:=arm4m`` (the 4m arm's drives on a 2 ms SYNC, its hardware file's); any ``--ros-args`` given
override them.

Scheduling. In wall clock, once the nodes exist and before the drives start, every thread of the process
is put on ``SCHED_FIFO`` priority ``FIFO_PRIORITY`` where permitted (root or CAP_SYS_NICE; threads started
later inherit it), else on nice ``NICE``. All threads of the process share the GIL: a thread of ours
descheduled in favour of another process while it holds the GIL holds up the cycle, so the whole process
gets the priority, not only the cycle thread. The threads sleep most of each period (the cycle, the
simulation's clock, diagnostics, the executor, DDS); the kernel's real-time throttling still leaves 5 % of
every second to everyone else. In lockstep (no deadlines; the cycle runs flat out) the process keeps
normal scheduling. Once the nodes exist, every object so far is moved out of the garbage collector's
generations (``gc.freeze``): a full collection no longer walks the process's modules and models.
SIGINT disables the drives, destroys the nodes and exits 0; a node that cannot start exits 2 with the
reason (a driver whose name the graph shows already, another stack's on this domain, among them).
"""

from __future__ import annotations

import argparse
import contextlib
import itertools
import os
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import rclpy
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.utilities import remove_ros_args

from rdja_control.composed.loop import ArmLoop, RdjaLoop
from rdja_msgs_py.bags.reading import BagError
from rdja_msgs_py.components import Component, ComponentError, find_component
from rdja_msgs_py.loop import ControlLoop, LoopHost
from rdja_msgs_py.names import all_topics, topics_for
from rdja_msgs_py.node_support import (
    StartupError,
    freeze_heap,
    raise_hot_path_error,
    refuse_duplicate,
    shutdown_watch,
    spin,
)

__all__ = ["DRIVER", "FIFO_PRIORITY", "NICE", "NODES", "control_loop", "in_process_topics", "lockstep_requested",
           "main", "mechanism_defaults", "realtime_threads"]

PROG = "composed_stack"
DRIVER = "can_motor_driver"
ESTIMATOR = "spring_deflection_estimator"
#: The calibration experiment, in the controller's place with ``--calibrate`` (rdja_control.composed.calibration).
CALIBRATION = "rdja_calibration"
#: The nodes of each mechanism, in creation order.
NODES: dict[str, tuple[str, ...]] = {
    "rdja": (DRIVER, ESTIMATOR, "impedance_controller"),
    "arm": (DRIVER, ESTIMATOR, "arm_1m2b_controller"),
    "arm4m": (DRIVER, ESTIMATOR, "arm_4m_controller"),
}
#: The driver's hardware file of each arm.
ARM_HARDWARE = {"arm": "salvucci2013", "arm4m": "salvucci2013_4m"}
#: Real-time priority the process's threads ask for in wall clock (SCHED_FIFO, 1..99).
FIFO_PRIORITY = 10
#: Scheduling priority (Linux nice) asked for where SCHED_FIFO is not permitted.
NICE = -10


def mechanism_defaults(mechanism: str) -> list[str]:
    """The node-scoped ``-p`` arguments that make the default nodes those of ``mechanism``."""
    if mechanism in ARM_HARDWARE:
        return ["-p", f"{DRIVER}:hardware:={ARM_HARDWARE[mechanism]}", "-p", f"{ESTIMATOR}:mechanism:={mechanism}"]
    return []


def lockstep_requested(argv: Sequence[str]) -> bool:
    """Whether the command line sets the driver's ``lockstep`` true (``-p [can_motor_driver:]lockstep:=true``;
    a ``--params-file`` is not read: such a lockstep run writes to DDS asynchronously)."""
    on = False
    for flag, value in itertools.pairwise(argv):
        if flag in ("-p", "--param"):
            name, sep, text = value.partition(":=")
            if sep and name in ("lockstep", f"{DRIVER}:lockstep"):
                on = text.strip().lower() == "true"
    return on


def in_process_topics(mechanism: str, namespace: str = "/") -> list[str]:
    """The fully resolved names of the per-sample topics of ``mechanism`` the control loop carries (the
    loop's nodes publish them; nobody in the process subscribes them)."""
    t = topics_for(mechanism)
    names = [t.actuator_states, t.actuator_commands, t.joint_states]
    names += [w for w in (t.external_wrench, t.end_effector_wrench) if w]
    base = namespace.rstrip("/")
    return [f"{base}/{n}" for n in names]


def control_loop(mechanism: str, estimator: Any, controller: Any) -> ControlLoop:
    """The control loop of ``mechanism`` from the sides its estimator and controller nodes hand over."""
    if mechanism in ARM_HARDWARE:
        return ArmLoop(estimator.loop_side(), controller.loop_side())
    return RdjaLoop(estimator.loop_side(), controller.loop_side())


def realtime_threads(priority: int = FIFO_PRIORITY, nice: int = NICE) -> str:
    """Every thread of this process on SCHED_FIFO ``priority`` (else on nice ``nice``) where permitted;
    threads started later by them inherit it. What it got, for the log."""
    try:
        tids = [int(t) for t in os.listdir("/proc/self/task")]
        for tid in tids:
            os.sched_setscheduler(tid, os.SCHED_FIFO, os.sched_param(priority))
        return f"SCHED_FIFO priority {priority}"
    except (OSError, AttributeError, ValueError) as exc:
        reason = str(exc)
    with contextlib.suppress(OSError, AttributeError):
        for tid in (int(t) for t in os.listdir("/proc/self/task")):
            os.setpriority(os.PRIO_PROCESS, tid, nice)
    return f"nice {os.getpriority(os.PRIO_PROCESS, 0)} (SCHED_FIFO not permitted: {reason})"


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog=PROG, description="The rdja node graph of one mechanism in one process.")
    ap.add_argument("--mechanism", choices=tuple(NODES), default="rdja",
                    help="rdja: RDJ-DA joint (impedance_controller); arm: 1m2b arm (arm_1m2b_controller); "
                         "arm4m: 4m arm (arm_4m_controller)")
    rec = ap.add_argument_group("recording (rdja_bag_recorder in this process)")
    rec.add_argument("--record", type=Path, metavar="BAG", help="record into a new rosbag2 bag BAG (MCAP)")
    rec.add_argument("--record-topics", nargs="+", metavar="TOPIC", default=[],
                     help="topics to record (default: every topic of the mechanism; /parameter_events always)")
    rec.add_argument("--record-all", action="store_true", help="record every topic that appears")
    rec.add_argument("--record-params-from", action="append", metavar="NODE", default=[],
                     help="record the parameters of this node of the process (repeatable; default the controller)")
    rec.add_argument("--record-on-request", action="store_true",
                     help="create the bag and record only when /rdja_bag_recorder/record is called")
    exc = ap.add_argument_group("excitation (rdja_sweep in this process, wall clock, simulated rdja)")
    exc.add_argument("--sweep", choices=("default", "quick", "full"),
                     help="the demo's eq. 43 sweep on rdja/sim/external_wrench once /rdja_sweep/start is called")
    exc.add_argument("--sweep-min-dwell", type=float, default=1.0, metavar="SECONDS",
                     help="shortest dwell of the sweep, s (default 1)")
    exc.add_argument("--calibrate", action="store_true",
                     help="rdja: rdja_calibration (the calibration experiment, ~/start) commands the drives in "
                          "impedance_controller's place (rdja-calibrate run)")
    return ap


def _sweep(opts: argparse.Namespace, nodes: list[Node], lockstep: bool) -> Any:
    """The in-process sweep the options ask for, or None; ValueError when it cannot run here."""
    if opts.sweep is None:
        return None
    if opts.mechanism != "rdja" or lockstep:
        raise ValueError("--sweep sends the RDJ-DA sweep against the wall clock: it needs --mechanism rdja "
                         "without can_motor_driver:lockstep (in lockstep the demo sends it, paced by the samples)")
    from rdja_control.composed.excitation import InProcessSweep
    from rdja_control.tools.demo_sweep import plan_sweep
    from rdja_description.params import load_rdja

    controller = nodes[-1]
    plan = plan_sweep(load_rdja(str(controller.get_parameter("parameter_set").value)), opts.sweep,
                      opts.sweep_min_dwell)
    return InProcessSweep(plan, float(nodes[0].get_parameter("sync_period").value))


def _recorder(opts: argparse.Namespace, nodes: list[Node], lockstep: bool) -> Any:
    """The in-process recorder the options ask for, or None (``lockstep``: the driver's)."""
    if opts.record is None:
        return None
    from rdja_control.composed.recorder import InProcessRecorder
    from rdja_control.tools.bag_record import RecordOptions
    from rdja_msgs_py.bags.writing import new_bag

    new_bag(opts.record)             # refused before the drives start, also when recording starts on request
    options = RecordOptions(
        output=opts.record, all_topics=opts.record_all,
        topics=() if opts.record_all else tuple(opts.record_topics or all_topics(opts.mechanism)),
        params_from=tuple(opts.record_params_from or [NODES[opts.mechanism][-1]]),
        params_explicit=bool(opts.record_params_from))
    return InProcessRecorder(options, nodes, on_request=opts.record_on_request, realtime=not lockstep,
                             loop_topics=in_process_topics(opts.mechanism, nodes[0].get_namespace()))


def main(args: Sequence[str] | None = None) -> int:
    """Entry point of ``ros2 run rdja_control composed_stack``."""
    argv = list(sys.argv if args is None else [PROG, *args])
    opts = _parser().parse_args(remove_ros_args(argv)[1:])
    sys.setswitchinterval(2e-4)       # let the cycle thread in within 0.2 ms of its deadline
    if not lockstep_requested(argv):
        os.environ.setdefault("RMW_FASTRTPS_PUBLICATION_MODE", "ASYNCHRONOUS")   # DDS sends off the cycle (module)
    defaults = mechanism_defaults(opts.mechanism)
    full = [argv[0], *(["--ros-args", *defaults, "--"] if defaults else []), *argv[1:]]
    since = time.monotonic()          # discovery of the domain begins with rclpy's init
    rclpy.init(args=full)
    nodes: list[Node] = []
    recorder: Any = None
    try:
        if opts.calibrate and opts.mechanism != "rdja":
            raise ValueError("--calibrate runs the RDJ-DA's calibration experiment: it needs --mechanism rdja")
        for name in NODES[opts.mechanism] if not opts.calibrate else (DRIVER, CALIBRATION):
            nodes.append(find_component(name).load()(composed=True))
        driver = nodes[0]
        if not isinstance(driver, LoopHost):
            raise ComponentError(f"component {DRIVER!r} runs no control loop (no set_control_loop)")
        if opts.calibrate:
            from rdja_control.composed.calibration import CalibrationExcitation

            if not isinstance(nodes[1], CalibrationExcitation):
                raise ComponentError(f"component {CALIBRATION!r} is no calibration experiment")
            driver.set_control_loop(nodes[1].control_loop())
        else:
            driver.set_control_loop(control_loop(opts.mechanism, nodes[1], nodes[2]))
        lockstep = driver.has_parameter("lockstep") and bool(driver.get_parameter("lockstep").value)
        recorder = _recorder(opts, nodes, lockstep)
        sweep = _sweep(opts, nodes, lockstep)
        if sweep is not None:
            nodes.append(sweep)
        # another stack's driver on this domain: before the bag and the bus
        refuse_duplicate(driver, since, float(driver.get_parameter("discovery_wait").value))
    except InvalidParameterTypeException as exc:
        return _cannot_start(nodes, f"{exc} (write floating-point values with a decimal point, e.g. Kd:=200.0)")
    except (StartupError, ComponentError, InvalidParameterValueException, ValueError, BagError) as exc:
        return _cannot_start(nodes, str(exc))
    except KeyboardInterrupt:
        _close(nodes)
        return 0
    rc = 0
    executor = SingleThreadedExecutor()
    for node in nodes:
        executor.add_node(node)
    if recorder is not None:
        executor.add_node(recorder)
    try:
        driver.get_logger().info(
            f"composed: {', '.join(n.get_name() for n in nodes)} in one process; "
            + ("lockstep: normal scheduling" if lockstep else f"threads on {realtime_threads()}"))
        # What exists now (modules, nodes, models) lives as long as the process: out of the garbage
        # collector's sight, so that a full collection does not walk it inside a SYNC period.
        freeze_heap()
        if recorder is not None:      # (the others' publishers exist: the first samples are in the bag)
            recorder.compose_start()
        for node in nodes:
            if isinstance(node, Component):
                node.compose_start()
        spin(executor)
    except KeyboardInterrupt:     # SIGINT while the drives came up
        pass
    except BagError as exc:       # the bag could not be created, or a node to read parameters from is missing
        print(f"[{PROG}] cannot record: {exc}", file=sys.stderr, flush=True)
        rc = 2
    finally:
        with shutdown_watch():
            executor.shutdown(timeout_sec=0.5)
            _close(nodes, recorder)
    for node in nodes:
        raise_hot_path_error(node)
    return rc


def _close(nodes: list[Any], recorder: Any = None) -> None:
    """Release (the driver disables its drives) and destroy every node, the driver last; the recorder's bag
    closed in between (it holds the last samples); shut rclpy down."""
    for node in reversed(nodes):
        if isinstance(node, Component):
            with contextlib.suppress(Exception):
                node.release()
    if recorder is not None:
        try:
            recorder.release()
        except Exception as exc:
            print(f"[{PROG}] closing the bag failed: {exc}", file=sys.stderr, flush=True)
        with contextlib.suppress(Exception):
            recorder.destroy_node()
    for node in reversed(nodes):
        with contextlib.suppress(Exception):
            node.destroy_node()
    rclpy.try_shutdown()


def _cannot_start(nodes: list[Any], why: str) -> int:
    print(f"[{PROG}] cannot start: {why}", file=sys.stderr, flush=True)
    _close(nodes)
    return 2


if __name__ == "__main__":
    raise SystemExit(main())
