"""The arm set-point step: one drive sample -> motor set-points towards the equilibrium (rate limited).

One step serves either structure of [1m2b] (``structure``: the 1m2b arm's SEA and bi-articular pair, three
motors alpha1, phi12, epsilon12; the 4m arm's two pairs, four motors phi1, epsilon1, phi2, epsilon2; see
:class:`~rdja_description.arm.structure.ArmStructure`). The target is an immutable :class:`ArmTarget`
(equilibrium joint angles theta and end-effector point, rad and m), swapped in one assignment by
:meth:`ArmSetpointStep.set_equilibrium` (inverse kinematics, elbow branch ``elbow``) or
:meth:`ArmSetpointStep.hold_pose` (the measured pose until an equilibrium arrives); the co-contraction
force ``f_cc`` (N) is a float likewise. The target's motor angles make that pose the arm's equilibrium with
every antagonistic spring at f_cc and the SEA relaxed (:func:`rdja_description.arm.inverse.motor_angles_1m2b`,
``motor_angles_4m``).

The equilibrium load (:meth:`ArmSetpointStep.set_load`, N, base frame) is an external end-effector force
the equilibrium is to be held against: the target's motor angles then give the springs the joint torques
T = −Jᵀ F at the target pose with each pair's slacker spring at f_cc
(:func:`rdja_description.arm.inverse.loaded_motor_angles`; zero by default). A load whose holding needs a
motor beyond its torque limit, and an equilibrium or co-contraction that would need one with the load in
force, are refused (:class:`~rdja_description.arm.inverse.LoadError`) and change nothing. A load stamped
ahead of the samples (at most ``LOAD_HORIZON`` s) waits for the first sample at or after its stamp, so that
a load scheduled with a force on the simulated plant (whose stamped wrenches act from their stamps alike)
acts in the same SYNC; any other stamp acts at once and drops what was scheduled.

Damping (``damping_time`` tau_d, s; 0, the default, is off). The springs of either structure are lightly
damped (the simulated arm's slowest mode, near 3 rad/s at the minimum co-contraction, rings at ζ ≈ 0.05).
With tau_d > 0 the equilibrium leads the arm's motion: theta_eq = theta_target − tau_d theta', theta' the
joint speed from the joint angles given to :meth:`ArmSetpointStep.observe_joints` (differences low-passed
over ``VELOCITY_FILTER`` s). The springs' torque about it, −Kj (theta − theta_eq), is then the pose's
restoring torque plus −tau_d Kj theta': stiffness-proportional damping, each mode damped at ζ = tau_d ω / 2,
the statics (theta' = 0) unchanged. The motor angles are affine in the equilibrium (m = (dl − D theta) / r_m,
the elongations dl fixed by f_cc and the load), so the shift is m + D tau_d theta' / r_m, exactly. The lead
reaches the motors a SYNC after the joint angles it comes from, and its loop gain grows with the mode's
stiffness (tau_d ω²): each mode's tau_d is bounded by that sampled loop's stability
(:mod:`rdja_control.arm.damping`, eq. 4: a gain margin of 2 with the delay of two sample intervals and the
speed's low-pass), so no damping_time makes a stiff mode limit-cycle; :attr:`ArmSetpointStep.damping_taus`
are the tau_i in use (slowest mode first).

With a :class:`~rdja_control.arm.reach_guard.ReachGuard` the step refuses (:class:`UnsafeMoveError`,
nothing changes) an equilibrium, a co-contraction or a rate limit whose move from the set-points sent last
to the target's could swing a joint beyond its URDF range (the overshoot model of
:mod:`rdja_description.arm.overshoot`, from the joints' measured state; the move of the equilibrium, its
load aside: a load is held where the equilibrium is, against the force it declares, and were that force to
go the arm would move as under a push, which the driver's limits, its link hold and the end stops take);
:attr:`ArmSetpointStep.reach` is the accepted move's. While the driver holds the drives (a stop:
:meth:`ArmSetpointStep.driver_holds`) the set-points follow the measured motor angles, so the first one
applied after the recovery is where the motors are; then the move back to the target starts from there,
slowed (:attr:`ArmSetpointStep.slowed`) until its reach fits, or, when none does, the step holds the
measured pose (clamped into the URDF range).

Per sample (stamp, measured motor angles (n,) rad) the set-points move towards the target's motor angles
by at most ``max_speed`` rad/s times the sample interval (capped at ``max_interval`` s), all motors along
the straight line between the old and new angles (:func:`rate_limited`); the first set-points start from
the measured angles. Returns the set-points, ``None`` while there is no target, or a
:class:`~rdja_control.step.Drop` for a stale stamp or a malformed sample.

At 1 kHz the step works on Python floats: the sample's values are read and checked once, the rate limit
is scalar arithmetic on the motors, and the set-points are built without the frozen dataclass's
per-field ``object.__setattr__`` (:func:`frozen_instance`).
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
import numpy.typing as npt

from rdja_control.arm.damping import DampingLead
from rdja_control.arm.reach_guard import ReachGuard, UnsafeMoveError
from rdja_control.step import Drop
from rdja_description.arm.inputs import vector
from rdja_description.arm.inverse import holding_torque
from rdja_description.arm.kinematics import forward_kinematics, inverse_kinematics
from rdja_description.arm.overshoot import MoveReach
from rdja_description.arm.structure import ArmStructure, arm_structure
from rdja_description.fast import all_finite, frozen_instance
from rdja_description.params import ArmParams

__all__ = ["LOAD_HORIZON", "SINGULARITY_MARGIN", "VELOCITY_FILTER", "ArmSetpointStep", "ArmTarget", "MotorSample",
           "Setpoints", "UnsafeMoveError", "rate_limited"]

Vec = npt.NDArray[np.float64]


#: Default closest approach of theta2 to a singularity (0 or 180 deg), rad: theta2 in [1, 179] deg.
SINGULARITY_MARGIN = math.radians(1.0)
#: Longest a stamped load may wait for its sample, s (the simulated plant's schedule horizon).
LOAD_HORIZON = 1.0
#: Time constant of the low-pass on the joint speed of the damping, s.
VELOCITY_FILTER = 0.01
#: The damping's bound is recomputed when the load moves by this much, N (the springs' stiffness barely moves).
LEAD_LOAD_STEP = 0.5
#: A joint reading further apart than this from the previous one restarts the speed estimate, s.
VELOCITY_GAP = 0.05
_NO_LOAD = (0.0, 0.0)


def rate_limited(current: Vec, target: Vec, max_step: float) -> Vec:
    """``current`` moved towards ``target`` by at most ``max_step`` in every component, all together.

    The step is the full difference scaled down so that its largest component is ``max_step``: the
    components arrive together and the path is the straight line between the two vectors. The vectors
    (1-D) hold a few values, so the arithmetic is on Python floats, elementwise the same as numpy's.
    """
    now = current.tolist()
    delta = [b - a for a, b in zip(now, target.tolist(), strict=True)]
    if not delta:
        largest = 0.0
    elif all_finite(delta):
        hi, lo = max(delta), min(delta)
        largest = hi if hi >= -lo else -lo             # max |delta|, exactly
    else:                        # a NaN propagates into the largest component as numpy's max has it
        largest = float(np.max(np.abs(np.array(delta))))
    if largest <= max_step:
        return target.copy()
    scale = max_step / largest
    return np.array([a + d * scale for a, d in zip(now, delta, strict=True)])


@dataclass(frozen=True)
class ArmTarget:
    """An equilibrium: joint angles theta (2,) rad, end-effector point xy (2,) m, and where it came from."""

    theta: Vec
    xy: Vec
    source: str


@dataclass(frozen=True)
class MotorSample:
    """One sample of the arm's drives: stamp (s and exactly in ns), motor angles (n,) rad."""

    t: float
    stamp_ns: int
    motors: Vec


@dataclass(frozen=True)
class Setpoints:
    """The motor position set-points (rad, the structure's motor order) of one sample."""

    stamp_ns: int
    position: Vec


class ArmSetpointStep:
    """Equilibrium + co-contraction -> rate-limited motor set-points (see the module)."""

    def __init__(self, params: ArmParams, f_cc: float, *, elbow: Literal["positive", "negative"] = "positive",
                 max_speed: float = 2.0, max_interval: float = 0.01,
                 singularity_margin: float = SINGULARITY_MARGIN, structure: str = "1m2b",
                 source: str = "arm/equilibrium", damping_time: float = 0.0, guard: ReachGuard | None = None) -> None:
        self.structure: ArmStructure = arm_structure(structure)
        self.p = self.structure.check(params)
        #: Checks every move against the URDF ranges (None: no check).
        self.guard = guard
        #: The reach of the move accepted last (None: none checked).
        self.reach: MoveReach | None = None
        #: The rate limit of the move back after a stop, rad/s, while it is below ``max_speed`` (None: not slowed).
        self.slowed: float | None = None
        #: Whether the driver holds the drives (the set-points follow the measured motors).
        self.held = False
        self.damping_time = float(damping_time)   # s, tau_d of the damping (0: off)
        self._lead = DampingLead(self.p, self.structure, VELOCITY_FILTER)
        #: (key, lead matrix) of the damping at the current target, tau_d and sample interval.
        self._lead_cache: tuple[tuple[object, ...], Vec] | None = None
        self._period = 0.0                        # s, the joint readings' interval the damping is bounded for
        self._joints: tuple[float, float, float] | None = None   # (t, theta1, theta2) of the last joint reading
        self.joint_speed: tuple[float, float] = (0.0, 0.0)       # rad/s, low-passed
        #: Closest |theta2| (rad) to a singularity (0 or pi) of an accepted equilibrium: the README's [1, 179] deg.
        self.singularity_margin = float(singularity_margin)
        self.elbow: Literal["positive", "negative"] = elbow
        self.source = source                      # where equilibria come from (a topic name, for the target)
        self.load: tuple[float, float] = _NO_LOAD   # N, the external end-effector force held
        self._scheduled: list[tuple[int, tuple[float, float]]] = []   # (stamp ns, load), by stamp
        self.load_skipped = 0      # scheduled loads skipped when due: the target could not hold them
        self.f_cc = 0.0
        self.target: ArmTarget | None = None
        self.check_co_contraction(f_cc)
        self.f_cc = float(f_cc)
        self.max_speed = float(max_speed)
        self.max_interval = float(max_interval)
        self.setpoint: Vec | None = None          # motor angles sent last
        self.measured_motors: Vec | None = None
        self.last_t: float | None = None
        self.last_ns: int | None = None
        self._cache: tuple[tuple[float, float, float, tuple[float, float]], Vec] | None = None

    # ------------------------------------------------------------------------------ settings

    def _motors(self, theta: npt.ArrayLike, f_cc: float, load: tuple[float, float]) -> Vec:
        """Motor angles (rad) of the equilibrium theta at f_cc holding ``load`` (N); LoadError or ValueError."""
        s = self.structure
        if load == _NO_LOAD:
            return s.motor_angles(self.p, theta, f_cc)
        return s.loaded_motor_angles(self.p, theta, f_cc, holding_torque(self.p, theta, load))

    @property
    def speed(self) -> float:
        """The rate limit the set-points move at now, rad/s: ``max_speed``, or less on a slowed move back."""
        slowed = self.slowed
        return self.max_speed if slowed is None else min(slowed, self.max_speed)

    def _move(self, theta: Vec, f_cc: float, load: tuple[float, float], speed: float,
              check: bool = True) -> MoveReach | None:
        """The reach of the move of the equilibrium from the set-points to (theta, f_cc) at ``speed``; with
        ``check``, UnsafeMoveError when it leaves the URDF range (None without a guard, or unchecked before
        the first drive sample). LoadError when ``load`` cannot be held there. (The reach is the unloaded
        move's: a load is held where the equilibrium is, against the force it declares.)"""
        if load != _NO_LOAD:
            self._motors(theta, f_cc, load)
        end = self._motors(theta, f_cc, _NO_LOAD)
        guard = self.guard
        if guard is None:
            return None
        start = self.setpoint if self.setpoint is not None else self.measured_motors
        if not check:
            return None if start is None else guard.reach(start, end, speed)
        if start is None:
            raise UnsafeMoveError("no actuator_states sample yet: the move cannot be checked")
        return guard.check(start, end, speed)

    def check_co_contraction(self, f_cc: float) -> MoveReach | None:
        """Raises ValueError when no equilibrium exists at co-contraction f_cc (N), LoadError when the current
        target cannot hold the current load with it, UnsafeMoveError when the move to the target at f_cc would
        swing a joint beyond its range; the move's reach."""
        self.structure.motor_angles(self.p, (0.0, math.pi / 2), float(f_cc))
        target = self.target
        return None if target is None else self._move(target.theta, float(f_cc), self.load, self.speed)

    def set_co_contraction(self, f_cc: float) -> None:
        """Co-contraction f_cc (N) from now on (its move checked by :meth:`check_co_contraction` before); a
        co-contraction with no equilibrium, or one the current target cannot hold the load with, raises
        (ValueError, LoadError) and changes nothing."""
        self.structure.motor_angles(self.p, (0.0, math.pi / 2), float(f_cc))
        target = self.target
        if target is not None:
            self._motors(target.theta, float(f_cc), self.load)
        self.f_cc = float(f_cc)
        if target is not None:
            self.reach = self._move(target.theta, self.f_cc, self.load, self.speed, check=False)

    def check_speed(self, max_speed: float) -> MoveReach | None:
        """UnsafeMoveError when the move to the target at the rate limit ``max_speed`` (rad/s) would swing a
        joint beyond its range; the move's reach."""
        target = self.target
        slowed = self.slowed
        speed = float(max_speed) if slowed is None else min(slowed, float(max_speed))
        return None if target is None else self._move(target.theta, self.f_cc, self.load, speed)

    def set_equilibrium(self, xy: npt.ArrayLike) -> ArmTarget:
        """Aim at end-effector point xy (m); raises UnreachableError, UnsafeMoveError, LoadError (the load in
        force cannot be held there) or ValueError and keeps the old target."""
        point = np.array(xy, dtype=float)[:2]
        theta = inverse_kinematics(self.p, point, elbow=self.elbow, margin=self.singularity_margin)
        reach = self._move(theta, self.f_cc, self.load, self.max_speed)
        self.target = ArmTarget(theta=theta, xy=point, source=self.source)
        self.reach, self.slowed = reach, None
        return self.target

    def driver_holds(self, reason: str) -> str:
        """The driver's drives hold by themselves (``reason``, a stop) or follow commands again (""). While
        they hold, the set-points follow the measured motors; when the hold ends the move back to the target
        starts there, slowed until its reach fits (or the measured pose is held). What it did, for the log."""
        if reason:
            self.held = True
            return ""
        if not self.held:
            return ""
        self.held = False
        guard, target, start = self.guard, self.target, self.setpoint
        if guard is None or target is None or start is None:
            return ""
        end = self._motors(target.theta, self.f_cc, _NO_LOAD)
        speed = guard.fitting_speed(start, end, self.max_speed)
        if speed is None and guard.measured is not None:
            theta = guard.clamped(guard.measured[:2])
            self.set_load((0.0, 0.0))
            self.hold_pose(theta, "holding the pose measured after a stop (the move back does not fit)")
            return (f"after the stop: the move back to theta = {target.theta.round(4).tolist()} rad does not fit "
                    f"at any speed; holding the measured pose theta = {[round(x, 4) for x in theta]} rad "
                    f"(inside the URDF range)")
        self.slowed = None if speed is None or speed >= self.max_speed else speed
        self.reach = guard.reach(start, end, self.speed)
        return (f"after the stop: back to theta = {target.theta.round(4).tolist()} rad at {self.speed:.3g} rad/s "
                f"per motor" + ("" if self.slowed is None else f" (slowed from {self.max_speed:g}: its reach fits)"))

    def hold_pose(self, theta: npt.ArrayLike, source: str = "holding the pose measured at start-up") -> ArmTarget:
        """Hold the measured joint angles theta (rad) as the equilibrium."""
        th = np.array(theta, dtype=float)
        self.target = ArmTarget(theta=th, xy=forward_kinematics(self.p, th), source=source)
        self.slowed = None
        return self.target

    def check_load(self, force: npt.ArrayLike) -> tuple[float, float]:
        """``force`` (N, x and y) as a load the current target can hold at f_cc: LoadError (a motor beyond its
        limit) or ValueError."""
        fx, fy = (float(v) for v in vector(force, 2, "load"))
        load = (fx + 0.0, fy + 0.0)
        if self.target is not None:
            self._motors(self.target.theta, self.f_cc, load)
        return load

    def set_load(self, force: npt.ArrayLike, stamp_ns: int | None = None) -> bool:
        """Hold the equilibrium against the external end-effector force ``force`` (N, base frame) from now, or,
        stamped ahead of the last sample (at most LOAD_HORIZON), from the first sample at or after
        ``stamp_ns``. Returns whether it was scheduled. Raises LoadError (a motor beyond its limit) or
        ValueError (not two finite numbers) and changes nothing."""
        load = self.check_load(force)
        last = self.last_ns
        if stamp_ns is not None and last is not None and last < stamp_ns <= last + int(LOAD_HORIZON * 1e9):
            bisect.insort(self._scheduled, (int(stamp_ns), load), key=lambda item: item[0])
            return True
        self._scheduled.clear()
        self.load = load
        return False

    def _apply_scheduled(self, stamp_ns: int) -> None:
        """The newest scheduled load due by ``stamp_ns`` takes effect, if the target can hold it (else it is
        skipped: refused as it would have been at once)."""
        due = None
        while self._scheduled and self._scheduled[0][0] <= stamp_ns:
            due = self._scheduled.pop(0)[1]
        if due is None:
            return
        try:
            if self.target is not None:
                self._motors(self.target.theta, self.f_cc, due)
        except ValueError:
            self.load_skipped += 1
            return
        self.load = due

    def observe_joints(self, t: float, theta: npt.ArrayLike) -> None:
        """A joint reading (stamp t s, theta rad) for the damping's joint speed (finite, later than the last;
        others are ignored)."""
        t1, t2 = (float(x) for x in np.asarray(theta, dtype=float).reshape(2))
        if not (math.isfinite(t) and math.isfinite(t1) and math.isfinite(t2)):
            return
        last = self._joints
        if last is not None and t <= last[0]:
            return
        self._joints = (t, t1, t2)
        if last is None or t - last[0] > VELOCITY_GAP:
            self.joint_speed = (0.0, 0.0)         # (a first reading, or after a gap: start again)
            return
        dt = t - last[0]
        self._note_period(dt)
        a = dt / (dt + VELOCITY_FILTER)
        v1, v2 = self.joint_speed
        self.joint_speed = (v1 + a * ((t1 - last[1]) / dt - v1), v2 + a * ((t2 - last[2]) / dt - v2))

    @property
    def damping_taus(self) -> tuple[float, float]:
        """The damping's tau_i per mode (s, slowest mode first) at the current target: damping_time, or less
        where the sampled loop's stability bounds it (:mod:`rdja_control.arm.damping`)."""
        return self._lead.taus if self._lead_cache is not None else (self.damping_time, self.damping_time)

    def _note_period(self, dt: float) -> None:
        """The interval of the joint readings (the drive samples') the damping is bounded for: the longest
        lately (a peak decaying at 1 % a reading; :meth:`_damped` takes it in steps of 0.1 ms up, so the lead
        is recomputed only when it moves by one)."""
        if dt > 0.0:
            self._period = max(dt, self._period - 0.01 * (self._period - dt))

    def _damped(self, motors: Vec) -> Vec:
        """The target's motor angles with the equilibrium moved by −tau_i theta' per mode (see the module)."""
        tau = self.damping_time
        target = self.target
        if tau <= 0.0 or self._joints is None or target is None or self._period <= 0.0:
            return motors
        period = math.ceil(self._period / 1e-4 - 1e-9) * 1e-4
        fx, fy = self.load
        theta1, theta2 = target.theta.tolist()
        key = (theta1, theta2, self.f_cc, round(fx / LEAD_LOAD_STEP), round(fy / LEAD_LOAD_STEP), tau, period)
        cached = self._lead_cache
        if cached is None or cached[0] != key:
            cached = self._lead_cache = (key, self._lead.matrix(target.theta, motors, tau, period))
        v1, v2 = self.joint_speed
        return motors + cached[1] @ np.array([v1, v2])

    def target_motors(self) -> Vec | None:
        """Motor angles of the current target, rad, with its load (cached per target, f_cc and load)."""
        target = self.target
        if target is None:
            return None
        theta1, theta2 = target.theta.tolist()
        key = (theta1, theta2, self.f_cc, self.load)
        if self._cache is None or self._cache[0] != key:
            try:
                motors = self._motors(target.theta, self.f_cc, self.load)
            except ValueError:           # (a pose held from start-up that cannot carry the load: hold unloaded)
                motors = self.structure.motor_angles(self.p, target.theta, self.f_cc)
            self._cache = (key, motors)
        return self._cache[1]

    # ------------------------------------------------------------------------------ the step

    def step(self, s: MotorSample) -> Setpoints | Drop | None:
        """The set-points of one drive sample, None without a target, or why the sample is dropped."""
        motors, t = s.motors, s.t
        n = self.structure.n_motors
        if motors.shape != (n,) or not (all_finite(motors.tolist()) and math.isfinite(t)):
            return Drop("malformed", f"expected {n} finite motor angles, got {motors.tolist()} at {t}")
        last_t = self.last_t
        if last_t is not None and t <= last_t:
            return Drop("stale", f"stamp {t:.6f} s is not later than the last sample's {last_t:.6f} s")
        dt = 0.0 if last_t is None else min(t - last_t, self.max_interval)
        self.last_t = t
        self.last_ns = s.stamp_ns
        if self._scheduled:
            self._apply_scheduled(s.stamp_ns)
        if self.setpoint is None or self.held:
            self.measured_motors = motors.copy()
        target = self.target_motors()
        if target is None:
            return None
        if self.held:                            # the drives hold: where the motors are
            self.setpoint = self.measured_motors
        else:
            if self.setpoint is None:
                self.setpoint = self.measured_motors if self.measured_motors is not None else target
            slowed = self.slowed
            speed = self.max_speed if slowed is None else min(slowed, self.max_speed)
            self.setpoint = rate_limited(self.setpoint, self._damped(target), speed * dt)
            if slowed is not None and float(np.max(np.abs(self.setpoint - target))) <= 1e-12:
                self.slowed = None               # arrived: the next move goes at max_speed again
        return frozen_instance(Setpoints, {"stamp_ns": s.stamp_ns, "position": self.setpoint})
