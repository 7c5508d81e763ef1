"""The composed control loop: one SYNC of the driver's master, sample -> estimate -> control -> command.

The loop of a composed graph (``composed_stack``) as code, ros2_control's read -> update -> write. The
driver's master calls it at every SYNC, in its cycle thread (:class:`rdja_msgs_py.loop.ControlLoop`):

    SYNC k   master: the drives' TPDOs decoded into a Sample (q_A, q_A', tau_A; the driver's DriveHold)
      |                                                            rdja_drivers.master (read)
    update   estimate: Sample -> ActuatorSample -> RdjaEstimatorStep -> JointEstimate
      |                                                            rdja_control.rdja.estimator_step
      |      control: the driver's hold (sample.hold) -> ImpedanceStep.driver_holds;
      |               JointEstimate -> ImpedanceStep -> tau_Am (eq. 42, every limit)
      |                                                            rdja_control.rdja.controller_step
    write    master.set_command(tau_Am, stamp of SYNC k): out with SYNC k+1
      |                                                            rdja_drivers.master (write)
    observe  the driver publishes the sample's states; then the estimator's and the controller's
             observers publish their results (DDS, the in-process recorder's taps) and count them
                                                                   rdja_control.nodes (observers)

For the 1m2b arm (:class:`ArmLoop`) the estimate is :class:`~rdja_control.arm.estimator_step.ArmEstimatorStep`
on the motor and joint angles of the sample (the end-effector force, which no command depends on) and the
control :class:`~rdja_control.arm.setpoint_step.ArmSetpointStep` (motor set-points towards the
equilibrium); its first sample gives the pose to hold until an equilibrium arrives.

The loop calls the step objects directly with typed values built from the sample: no CDR, no message
parsing, no pairing by stamp. Each node hands the container a :class:`Side`: its step, its observer and
its owner (the node's hot path: the lock its parameter, service and timer callbacks hold, and how the node
fails). Each step runs holding its owner's lock; a step or an observer that raises fails its node
(:meth:`rdja_msgs_py.hotpath.HotPath.fail`: the node's context shuts down, the container exits with the
error), as a callback that raises does in separate processes. What a step returned is handed to its
observer in :meth:`observe`, after the command was taken, so publishing and bookkeeping (drops, stops,
resumes, holds: counted and logged as the nodes do in separate processes) are off the command's path.

ROS-free: this module imports no rclpy (an import-linter contract); the observers are the nodes' parts.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from rdja_control.arm.estimator_step import ArmEstimate, ArmEstimatorStep, ArmReading
from rdja_control.arm.setpoint_step import ArmSetpointStep, MotorSample, Setpoints
from rdja_control.rdja.controller_step import Command as ImpedanceCommand
from rdja_control.rdja.controller_step import ImpedanceStep
from rdja_control.rdja.estimator_step import ActuatorSample, JointEstimate, RdjaEstimatorStep
from rdja_control.step import Drop
from rdja_description.fast import frozen_instance
from rdja_msgs_py.loop import Command, DriveHold, Sample
from rdja_msgs_py.stamps import stamp_seconds

__all__ = ["ArmControllerObserver", "ArmEstimatorObserver", "ArmLoop", "ImpedanceObserver", "Owner",
           "RdjaEstimatorObserver", "RdjaLoop", "Side", "actuator_sample", "held"]

class Owner(Protocol):
    """A node's hot path as the loop needs it: the lock its other callbacks hold, and how the node fails."""

    @property
    def lock(self) -> threading.RLock: ...

    def fail(self, exc: BaseException) -> None: ...


@dataclass(frozen=True)
class Side[S, O]:
    """What a node hands the loop: its step object, its observer of the step's results, its owner."""

    step: S
    observer: O
    owner: Owner


class RdjaEstimatorObserver(Protocol):
    def estimated(self, out: JointEstimate | Drop, seconds: float) -> None:
        """A sample's estimate (published and counted) or why it was dropped; ``seconds`` the step took."""
        ...


class ImpedanceObserver(Protocol):
    def hold(self, hold: DriveHold) -> None:
        """The driver's hold changed (told before the step of the sample that carries it)."""
        ...

    def pending(self) -> Command | None:
        """A command to send although no estimate came this SYNC (the input timeout's zero torque), once."""
        ...

    def controlled(self, out: ImpedanceCommand | Drop, seconds: float) -> None:
        """A sample's command (published and counted) or why none was made; ``seconds`` the step took."""
        ...


class ArmEstimatorObserver(Protocol):
    def estimated(self, out: ArmEstimate | Drop, motors: bool) -> None:
        """An end-effector force or why a reading was dropped (``motors``: the motor reading's, else the joints')."""
        ...


class ArmControllerObserver(Protocol):
    def driver_hold(self, why: str, done: str) -> None:
        """The driver's hold began (``why``) or ended (``done``: what the step did then)."""
        ...

    def pose_held(self, theta: Sequence[float]) -> None:
        """The step took the pose measured at start-up (rad) to hold until an equilibrium arrives."""
        ...

    def controlled(self, out: Setpoints | Drop) -> None:
        """A sample's set-points (published) or why the sample was dropped."""
        ...


def actuator_sample(sample: Sample) -> ActuatorSample:
    """The estimator's input from a sample: its stamp as a header carries it (ns; s from sec and nanosec, as a
    message reader has it) and q_A, q_A', tau_A."""
    ns = sample.stamp_ns
    return frozen_instance(ActuatorSample, {"t": stamp_seconds(*divmod(ns, 1_000_000_000)), "stamp_ns": ns,
                                            "q_A": sample.position, "q_A_dot": sample.velocity,
                                            "tau_Am": sample.effort})


def held[R](owner: Owner, fn: Callable[[], R]) -> R | None:
    """``fn()`` holding ``owner``'s lock; one that raises fails the owner (its node) and gives None."""
    try:
        with owner.lock:
            return fn()
    except Exception as exc:
        owner.fail(exc)
        return None


class RdjaLoop:
    """The RDJ-DA's loop (see the module): RdjaEstimatorStep -> JointEstimate -> ImpedanceStep -> Command."""

    def __init__(self, estimator: Side[RdjaEstimatorStep, RdjaEstimatorObserver],
                 controller: Side[ImpedanceStep, ImpedanceObserver]) -> None:
        self.estimator = estimator
        self.controller = controller
        self._hold: DriveHold | None = None        # the last hold told to the controller
        self._estimated: JointEstimate | Drop | None = None
        self._controlled: ImpedanceCommand | Drop | None = None
        self._seconds = (0.0, 0.0)

    def update(self, sample: Sample) -> Command | None:
        self._estimated = self._controlled = None
        t0 = time.perf_counter()
        est = self.estimator
        e = self._estimated = held(est.owner, lambda: est.step.step(actuator_sample(sample)))
        t1 = time.perf_counter()
        if e is None:
            return None
        c = held(self.controller.owner, lambda: self._control(sample, e))
        self._seconds = (t1 - t0, time.perf_counter() - t1)
        if type(c) is not ImpedanceCommand:
            return c if type(c) is Command else None      # (a pending command of a dropped estimate)
        tau = c.tau_Am
        return Command((float(tau[0]), float(tau[1])), c.stamp_ns)

    def _control(self, sample: Sample, e: JointEstimate | Drop) -> ImpedanceCommand | Drop | Command | None:
        """The controller's part of a SYNC, holding its node's lock."""
        ctl = self.controller
        if type(e) is not JointEstimate:        # dropped: no command, unless one is pending
            return ctl.observer.pending()
        hold = sample.hold
        if hold is not self._hold:              # (the master keeps one object while it holds the same)
            self._hold = hold
            ctl.step.driver_holds(hold.reason if hold.holding else "")
            ctl.observer.hold(hold)
        c = self._controlled = ctl.step.step(e)
        return c

    def observe(self) -> None:
        est, ctl = self.estimator, self.controller
        e, c = self._estimated, self._controlled
        self._estimated = self._controlled = None
        if e is not None:
            held(est.owner, lambda: est.observer.estimated(e, self._seconds[0]))
        if c is not None:
            held(ctl.owner, lambda: ctl.observer.controlled(c, self._seconds[1]))


class ArmLoop:
    """An arm's loop, 1m2b or 4m (see the module): ArmEstimatorStep (the force) and ArmSetpointStep -> Command."""

    def __init__(self, estimator: Side[ArmEstimatorStep, ArmEstimatorObserver],
                 controller: Side[ArmSetpointStep, ArmControllerObserver]) -> None:
        self.estimator = estimator
        self.controller = controller
        self._estimated: tuple[ArmEstimate | Drop | None, ArmEstimate | Drop | None] = (None, None)
        self._controlled: Setpoints | Drop | None = None
        self._held: Sequence[float] | None = None     # the start-up pose taken this SYNC
        self._hold_change: tuple[str, str] | None = None    # the driver's hold began or ended this SYNC

    def update(self, sample: Sample) -> Command | None:
        self._estimated, self._controlled, self._held = (None, None), None, None
        ns = sample.stamp_ns
        t = stamp_seconds(*divmod(ns, 1_000_000_000))
        motors = np.array(sample.position)
        joints = sample.joint_position
        step = self.estimator.step

        def estimate() -> tuple[ArmEstimate | Drop | None, ArmEstimate | Drop | None]:
            return (step.step(ArmReading(t, ns, motors, True)),
                    step.step(ArmReading(t, ns, np.array(joints), False)) if joints else None)

        estimated = held(self.estimator.owner, estimate)
        if estimated is None:
            return None
        self._estimated = estimated
        c = held(self.controller.owner, lambda: self._control(t, ns, motors, joints, sample))
        if not isinstance(c, Setpoints):
            return None
        return Command(tuple(c.position.tolist()), c.stamp_ns)

    def _control(self, t: float, ns: int, motors: np.ndarray, joints: Sequence[float],
                 sample: Sample) -> Setpoints | Drop | None:
        """The controller's part of a SYNC, holding its node's lock: the measured joints to the reach guard
        (the state a move is checked from), the driver's hold (while it holds, the set-points follow the
        motors), the pose to hold until an equilibrium arrives, then the step."""
        step = self.controller.step
        guard = step.guard
        if guard is not None and joints:
            guard.measure(joints, sample.joint_velocity)
        if joints and step.damping_time > 0.0:
            step.observe_joints(t, joints)
        hold = sample.hold
        if hold.holding != step.held:
            self._hold_change = (hold.reason, step.driver_holds(hold.reason))
        if step.target is None and joints:      # the pose to hold until an equilibrium arrives
            step.hold_pose(joints)
            self._held = joints
        c = self._controlled = step.step(frozen_instance(MotorSample, {"t": t, "stamp_ns": ns, "motors": motors}))
        return c

    def observe(self) -> None:
        est, ctl = self.estimator, self.controller
        (m, j), c, pose, change = self._estimated, self._controlled, self._held, self._hold_change
        self._estimated, self._controlled, self._held, self._hold_change = (None, None), None, None, None

        def estimated() -> None:
            for out, from_motors in ((m, True), (j, False)):
                if out is not None:
                    est.observer.estimated(out, from_motors)

        def controlled() -> None:
            if change is not None:
                ctl.observer.driver_hold(*change)
            if pose is not None:
                ctl.observer.pose_held(pose)
            if c is not None:
                ctl.observer.controlled(c)

        held(est.owner, estimated)
        held(ctl.owner, controlled)
