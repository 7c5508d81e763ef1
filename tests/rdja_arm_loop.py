"""A ROS-free closed loop of a simulated arm, as the measurement's :class:`~rdja_control.arm.measure.rig.Rig`.

The parts are the graph's own, without the graph: the plant and CiA 402 drive emulators of a hardware file
(:class:`~rdja_drivers.sim.simulated_hardware.SimulatedHardware`, its servo gains and joint friction),
stepped one SYNC at a time; the master's set-point profile (:func:`~rdja_drivers.limits.limit_setpoint`);
and the controller's :class:`~rdja_control.arm.setpoint_step.ArmSetpointStep` with the reach guard the node
builds (:class:`~rdja_control.arm.reach_guard.ReachGuard`, the URDF's limits), fed per sample as the
composed loop feeds it (the joints to the guard and the damping, then the motors to the step).

The timing is the lockstep graph's: the sample of SYNC k (the state at t_k) gives the set-points that latch
at SYNC k+1 (one SYNC late); a force of the profile at t_k acts on the plant over [t_k, t_k+1), and as the
equilibrium load on the sample at t_k. The end effector's position is the plant's true joint angles through
the forward kinematics (the graph rig's ``sim/ground_truth``). An equilibrium the guard refuses is kept in
:attr:`LoopRig.refusals` and changes nothing, as the controller logs it and goes on.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt
from rdja_sim_arm import arm_in_csp

from rdja_control.arm.measure.profiles import Constant, Profile
from rdja_control.arm.reach_guard import ReachGuard
from rdja_control.arm.setpoint_step import ArmSetpointStep, MotorSample, Setpoints
from rdja_description.arm.kinematics import forward_kinematics
from rdja_description.arm.structure import arm_structure
from rdja_description.params import ArmParams
from rdja_drivers.hardware import HardwareSpec, load_hardware
from rdja_drivers.limits import limit_setpoint
from rdja_drivers.sim.drive import SimDrive

__all__ = ["LoopRig"]

Vec = npt.NDArray[np.float64]

#: The master's set-point speed limit, a share of the drives' (1 - the safety's soft-limit margin).
SPEED_FRACTION = 0.95


class LoopRig:
    """The simulated arm of hardware ``hardware`` under its controller's set-point step (see the module)."""

    def __init__(self, hardware: str, *, damping_time: float = 0.1, f_cc: float = 5.0, guard: bool = True) -> None:
        self.hw: HardwareSpec = load_hardware(hardware)
        p = self.hw.params
        assert isinstance(p, ArmParams)
        self.p: ArmParams = p
        self.T = self.hw.sync_period if self.hw.sync_period is not None else 1e-3
        self.sim, self.plant = arm_in_csp(self.hw, "loop-rig", self.T)
        structure = arm_structure(p.structure)
        self.guard = ReachGuard.of_arm(p, structure) if guard else None
        self.step = ArmSetpointStep(p, f_cc, structure=structure.name, damping_time=damping_time, guard=self.guard)
        self.t = 0.0
        self.sent = self.plant.m.tolist()                 # the master's set-points sent last, rad
        self.sent_v = [0.0] * len(self.sent)
        self.command: list[float] | None = None     # the controller's set-points of the last sample
        self.joints = self._encoders()
        self.speeds = [0.0, 0.0]
        self.profile: Profile = Constant((0.0, 0.0))
        self.load = False
        self.refusals: list[str] = []
        self.loads_refused = 0
        self._refused_load: tuple[float, float] | None = None
        self.ts: list[float] = []
        self.xys: list[tuple[float, float]] = []
        self.theta_log: list[tuple[float, float]] = []
        self.tau_log: list[tuple[float, ...]] = []
        self.step.hold_pose(self.joints)
        self._sample()

    # ----------------------------------------------------------------------------------- the loop

    def _encoders(self) -> list[float]:
        return [e.to_angle(e.to_counts(float(x))) for e, x in zip(self.hw.joint_encoders, self.plant.theta,
                                                                  strict=True)]

    def _sample(self) -> None:
        """The sample at t: the joints to the guard and the damping, the load due, the motors to the step."""
        self.joints_before, self.joints = self.joints, self._encoders()
        if self.guard is not None:
            self.guard.measure(self.joints, self.speeds)
        if self.step.damping_time > 0.0:
            self.step.observe_joints(self.t, self.joints)
        force = np.asarray(self.profile.force(self.t), dtype=float)
        load = (float(force[0]), float(force[1])) if self.load else (0.0, 0.0)
        if load not in (self.step.load, self._refused_load):
            try:
                self.step.set_load(load)
            except ValueError:              # (the node refuses it likewise and keeps the last valid load)
                self._refused_load = load
                self.loads_refused += 1
        out = self.step.step(MotorSample(self.t, round(self.t * 1e9), np.array(self.plant.m)))
        if isinstance(out, Setpoints):
            self.command = out.position.tolist()
        self.plant.set_external(force, np.zeros(3))
        x, y = forward_kinematics(self.p, self.plant.theta).tolist()
        self.ts.append(self.t)
        self.xys.append((x, y))
        self.theta_log.append((float(self.plant.theta[0]), float(self.plant.theta[1])))
        self.tau_log.append(tuple(float(v) for v in self.plant.tau_motor))

    def sync(self) -> None:
        """One SYNC period: the last sample's set-points through the master's profile, the plant one period on
        under the set-points latched before, the new ones latched at the SYNC, and its sample."""
        if self.command is not None:
            for i, (d, spec) in enumerate(zip(self.sim.drives, self.hw.drives, strict=True)):
                self.sent[i], self.sent_v[i], _ = limit_setpoint(spec, self.command[i], self.sent[i], self.T,
                                                                 SPEED_FRACTION, self.sent_v[i])
                assert isinstance(d, SimDrive)
                d.device.motion.target_position = spec.to_counts(self.sent[i])
        self.sim.advance(self.T)
        self.t = round((self.t + self.T) / self.T) * self.T
        self.sim._handle_sync(self.t)
        before = self.joints
        self._sample()
        self.speeds = [(b - a) / self.T for a, b in zip(before, self.joints, strict=True)]

    # ----------------------------------------------------------------------------------- the Rig

    def now(self) -> float:
        return self.t

    def positions(self, since: float, until: float = math.inf) -> tuple[Vec, Vec]:
        t = np.array(self.ts)
        i, j = int(np.searchsorted(t, since, side="right")), int(np.searchsorted(t, until, side="right"))
        return t[i:j], np.array(self.xys[i:j]).reshape(-1, 2)

    def advance(self, until: float) -> None:
        while self.t < until - 1e-9:
            self.sync()

    def free_from(self) -> float:
        return self.t + self.T

    def profile_force(self) -> Vec:
        return np.asarray(self.profile.force(self.free_from()))

    def apply(self, profile: Profile, load: bool = False) -> None:
        self.profile, self.load = profile, load

    def move_to(self, xy: tuple[float, float]) -> None:
        try:
            self.step.set_equilibrium(xy)
        except ValueError as exc:
            self.refusals.append(f"at {self.t:.3f} s, equilibrium {xy}: {exc}")

    def set_co_contraction(self, f_cc: float) -> None:
        self.step.check_co_contraction(f_cc)
        self.step.set_co_contraction(f_cc)

    def set_move_speed(self, speed: float) -> None:
        self.step.check_speed(speed)
        self.step.max_speed = float(speed)

    def recover(self) -> str:
        return ""
