"""One structure measured over the poses and both stiffness levels ([1m2b] section IV, through the arm).

At every pose theta = (theta1, theta2) the arm is sent to its equilibrium (:func:`move_to_pose`: one
equilibrium, at the rate limit the controller's reach guard accepts for the move from the pose before,
:func:`~rdja_control.arm.measure.planning.move_speed`) and, once at rest:

1. the Cartesian stiffness at the minimum co-contraction (:mod:`~rdja_control.arm.measure.stiffness`);
2. the maximum force along ``directions`` directions evenly spread over the half circle where the loaded arm
   stays stable (:func:`~rdja_control.arm.measure.planning.measured_directions`) at it (the paper's condition
   of the maximum force: the minimum stiffness), each from where the arm yields
   (:mod:`~rdja_control.arm.measure.yielding`), the measured polygon (mirrored: the set is symmetric), and
   |FSmin| measured along the normal of its edge nearest the origin, on its stable side
   (:mod:`~rdja_control.arm.measure.polygon`);
3. the co-contraction raised to the high level, the rest position before and after (the equilibrium is
   kept: section V), and the stiffness there.

The high level is f_cc_max less ``high_reserve`` (10 N): at f_cc_max = 100 N every motor already holds its
limit (r_m f_cc = tau_motor_max, Table I), so a push of any size makes one slip; 10 N left gives the pushes
room (:mod:`~rdja_control.arm.measure.planning`). The analysis is evaluated at the levels measured (and the
paper's 100 N beside it in the report). Progress is reported as the planned share of the arm's time.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from rdja_control.arm.measure.planning import (
    measured_directions,
    move_speed,
    plan_stiffness,
    stability_margin,
    yield_plan,
)
from rdja_control.arm.measure.polygon import MeasuredPolygon
from rdja_control.arm.measure.profiles import Transition
from rdja_control.arm.measure.rig import ArmError, Rig, settle
from rdja_control.arm.measure.stiffness import StiffnessResult, measure_stiffness
from rdja_control.arm.measure.yielding import YieldCriterion, YieldResult, measure_max_force
from rdja_description.arm.inputs import Structure
from rdja_description.arm.kinematics import forward_kinematics, inverse_kinematics
from rdja_description.arm.structure import arm_structure
from rdja_description.params import ArmParams

__all__ = ["DEFAULT_POSES_DEG", "MeasurementPlan", "PoseMeasurement", "StructureMeasurement", "measure_structure",
           "measure_yield", "move_to_pose"]

Vec = npt.NDArray[np.float64]
Progress = Callable[[float, str], None]

#: theta2 of the measured poses, deg: 12 over 1…179 deg, the paper's 30 and 150 among them. Not beyond 160:
#: the 1m2b arm folded further buckles both ways along a pair of directions (planning.measured_directions).
DEFAULT_POSES_DEG: tuple[float, ...] = (10.0, 20.0, 30.0, 45.0, 60.0, 75.0, 90.0, 105.0, 120.0, 135.0, 150.0,
                                        160.0)


@dataclass(frozen=True)
class MeasurementPlan:
    """What is measured: the poses (theta2, deg, at theta1 rad), the number of force directions, the levels."""

    poses_deg: tuple[float, ...] = DEFAULT_POSES_DEG
    theta1: float = 0.0
    directions: int = 16                # over the half circle (the polygon mirrored)
    stability_threshold: float = 0.2    # a direction's least stability margin to be measured
    high_reserve: float = 10.0          # N below f_cc_max: the high level
    deflection: float = 0.01            # m, what a stiffness push aims at
    push_cap: float = 1.0               # N, the largest push
    stiff_push: tuple[float, float, float] = (2.0, 1.0, 0.8)   # s: transition, hold, average of the stiff push
    soft_push: tuple[float, float, float] = (3.5, 1.6, 1.3)    # s: the same of the soft push
    approach_time: float = 3.0          # s, the yield ramp's approach
    rate: float = 0.08                  # the yield ramp's slow part, share of the plan per s
    fsmin_rate: float = 0.03            # the same along the FSmin direction
    release: float = 1.0                # s, the force back to zero after a yield
    move_speed: float = 0.5             # rad/s per motor, the controller's rate limit from pose to pose at most
    move_share: float = 0.7             # of the fastest rate limit the controller's reach guard accepts for it
    hold_speed: float = 2.0             # rad/s, the rate limit while measuring (the controller's default)
    move_time: float = 8.0              # s, about how long a move and its settling take (for the progress)
    # s, the controllers' damping the measurement runs with (the controller bounds it on a stiff mode by the
    # sampled loop's stability: rdja_control.arm.damping; with 0.2 s, before that bound, the 4m arm at
    # theta2 = 10 deg and 90 N limit-cycled). 0.1 s: the damping the figures of 2026-12-25 were measured with.
    damping_time: float = 0.1
    confirm_share: float = 0.5          # a yield below this share of the analysis's force is measured again
    settle_window: float = 1.0          # s: at rest when the end effector moved less than settle_motion over it
    settle_motion: float = 2e-4         # m
    settle_timeout: float = 15.0        # s, the longest wait for rest
    criterion: YieldCriterion = field(default_factory=YieldCriterion)

    def __post_init__(self) -> None:
        if not self.poses_deg or not all(0.0 < d < 180.0 for d in self.poses_deg):
            raise ValueError(f"poses: theta2 must lie in (0, 180) deg, got {list(self.poses_deg)}")
        if self.directions < 4:
            raise ValueError(f"directions: need at least 4, got {self.directions}")

    @classmethod
    def quick(cls, poses_deg: tuple[float, ...], directions: int) -> MeasurementPlan:
        """A short run for the report's shape (a test, a look): pushes and ramps several times faster than the
        arm's slow modes allow for the tolerances, rest taken at a millimetre."""
        return cls(poses_deg=poses_deg, directions=directions, stiff_push=(0.6, 0.3, 0.2),
                   soft_push=(1.0, 0.4, 0.3), approach_time=1.0, rate=0.3, fsmin_rate=0.3, release=0.5,
                   move_time=4.0, settle_window=0.3, settle_motion=1e-3, settle_timeout=3.0,
                   damping_time=0.2)   # its short waits need the stronger damping (not nearly extended: see above)

    def theta(self, deg: float) -> Vec:
        return np.array([self.theta1, math.radians(deg)])

    def levels(self, p: ArmParams) -> dict[str, float]:
        """The co-contraction (N) of the "min" and "max" levels measured."""
        return {"min": p.f_cc_min, "max": max(p.f_cc_min, p.f_cc_max - self.high_reserve)}

    def pose_time(self) -> float:
        """About how long one pose takes, s of the arm's time (for progress)."""
        stiffness = 2.0 * sum(3.0 * push[0] + 2.0 * push[1] for push in (self.stiff_push, self.soft_push))
        one_yield = self.approach_time + 0.25 / self.rate + self.release + 1.0
        return stiffness + self.directions * one_yield + 0.25 / self.fsmin_rate + self.move_time + 4.0


@dataclass
class PoseMeasurement:
    """What was measured at one pose."""

    theta: Vec
    xy: Vec
    stiffness: dict[str, tuple[float, StiffnessResult]] = field(default_factory=dict)   # level: (f_cc, K)
    yields: list[YieldResult] = field(default_factory=list)
    polygon: MeasuredPolygon | None = None
    skipped: list[tuple[float, float]] = field(default_factory=list)   # (direction deg, stability margin)
    fsmin: YieldResult | None = None
    rest_shift: float = math.nan        # m, the rest position moved by the change to the high level
    move_speed: float = math.nan        # rad/s per motor, the rate limit of the move to the pose
    repeated: list[tuple[YieldResult, YieldResult]] = field(default_factory=list)   # (first, again): see measure_yield
    recoveries: list[str] = field(default_factory=list)
    error: str = ""                     # why the pose's measurement stopped short ("" when it did not)


@dataclass
class StructureMeasurement:
    """One structure's measurement: the parameters, the plan, a record per pose."""

    structure: Structure
    params: ArmParams
    plan: MeasurementPlan
    poses: list[PoseMeasurement] = field(default_factory=list)


def move_to_pose(rig: Rig, p: ArmParams, structure: Structure, plan: MeasurementPlan, theta_from: Vec,
                 theta_to: Vec) -> float:
    """Move the arm, at rest at theta_from (rad), to its equilibrium theta_to at the minimum co-contraction:
    one equilibrium, sent with the controller's rate limit lowered to what its reach guard accepts for the
    move (:func:`~rdja_control.arm.measure.planning.move_speed`), the rate limit of the measurements set
    again once the arm rests there. The rate limit of the move, rad/s per motor; ArmError when the move fits
    at no speed or the arm does not come to rest at its equilibrium."""
    try:
        speed = move_speed(p, structure, theta_from, theta_to, plan.levels(p)["min"], limit=plan.move_speed,
                           share=plan.move_share)
    except ValueError as exc:
        raise ArmError(str(exc)) from None
    xy = forward_kinematics(p, theta_to)
    rig.set_move_speed(speed)
    rig.move_to((float(xy[0]), float(xy[1])))
    rest = _settle(rig, plan, 1.5)
    if float(np.linalg.norm(rest - xy)) > 5e-3:
        why = rig.recover()
        raise ArmError(f"the arm did not come to its equilibrium {xy.round(4).tolist()} m (rests at "
                       f"{rest.round(4).tolist()} m, moved at {speed:.3g} rad/s per motor)" +
                       (f"; the drives had stopped: {why}" if why else
                        "; was the equilibrium refused? see the controller's log"))
    rig.set_move_speed(plan.hold_speed)
    return speed


def _settle(rig: Rig, plan: MeasurementPlan, scale: float = 1.0) -> Vec:
    """:func:`settle` with the plan's window and motion (``scale`` times its timeout)."""
    return settle(rig, window=plan.settle_window, motion=plan.settle_motion, timeout=scale * plan.settle_timeout)


def _back(rig: Rig, xy: Vec, tolerance: float, window: float, timeout: float) -> Vec:
    """Wait until the end effector has stayed within ``tolerance`` m of xy for ``window`` s (or ``timeout`` s
    passed, of the arm's time); its mean position over the last window."""
    start = rig.now()
    while True:
        rig.advance(rig.now() + 0.5 * window)
        now = rig.now()
        _, path = rig.positions(now - window, now)
        if len(path) and (float(np.max(np.linalg.norm(path - xy, axis=1))) <= tolerance or now - start >= timeout):
            return np.asarray(path.mean(axis=0))


def _back_at_rest(rig: Rig, pose: PoseMeasurement, plan: MeasurementPlan, tolerance: float = 5e-3) -> None:
    """After a yield: wait for the arm to come back to the pose; if it does not, a stop is recovered and the
    equilibrium sent again (ArmError if the arm does not come back then either)."""
    rest = _back(rig, pose.xy, 0.5 * tolerance, plan.settle_window, plan.settle_timeout)
    if float(np.linalg.norm(rest - pose.xy)) <= tolerance:
        return
    why = rig.recover()
    if why:
        pose.recoveries.append(why)
    rig.move_to((float(pose.xy[0]), float(pose.xy[1])))
    rest = _back(rig, pose.xy, 0.5 * tolerance, plan.settle_window, 2.0 * plan.settle_timeout)
    if float(np.linalg.norm(rest - pose.xy)) > tolerance:
        raise ArmError(f"the arm did not come back to {pose.xy.tolist()} m after a yield (rests at "
                       f"{rest.tolist()} m)")


def measure_yield(rig: Rig, plan: MeasurementPlan, pose: PoseMeasurement, d: tuple[float, float], plan_force: float,
                  rate: float) -> YieldResult:
    """The maximum force along ``d`` (:func:`measure_max_force` at ``rate``, the slow part about the analysis's
    ``plan_force`` N), the arm back at rest after it. A yield below ``confirm_share`` of it is measured again
    and the second measurement stands, both kept in :attr:`PoseMeasurement.repeated`: an actuator's limit that
    low shows again, while a run-off at the start of a ramp (seen on a loaded host, a few in a hundred ramps,
    never twice in a row) does not, and would otherwise stand for the polygon's point or for |FSmin| itself."""

    def once() -> YieldResult:
        result = measure_max_force(rig, d, plan_force, criterion=plan.criterion, approach_time=plan.approach_time,
                                   rate=rate, release=plan.release, held_at=pose.xy)
        _back_at_rest(rig, pose, plan)
        return result

    first = once()
    if not (first.yielded and first.force < plan.confirm_share * plan_force):
        return first
    again = once()
    pose.repeated.append((first, again))
    return again


def _stable_side(p: ArmParams, structure: Structure, theta: Vec, n: Vec, middle: Vec) -> tuple[float, float]:
    """±n, the sign with the larger stability margin (a tie: the one nearer ``middle``, the measured half's)."""
    def rank(u: Vec) -> tuple[float, float]:
        margin = stability_margin(p, structure, theta, p.f_cc_min, (float(u[0]), float(u[1])))
        return round(margin, 9), float(u @ middle)
    u = max((n, -n), key=rank)
    return float(u[0]), float(u[1])


def measure_pose(rig: Rig, p: ArmParams, structure: Structure, plan: MeasurementPlan, deg: float,
                 progress: Callable[[str], None] | None = None, came_from: Vec | None = None) -> PoseMeasurement:
    """The measurements of the module at theta2 = ``deg`` (the arm is moved there first by :func:`move_to_pose`,
    from ``came_from`` (rad, where it rests; None: the pose of its measured position)). A measurement the arm
    cannot go on with (ArmError, a refused setting) ends the pose's short, with the reason in
    :attr:`PoseMeasurement.error` and the force, the co-contraction and the rate limit back where they were."""
    theta = plan.theta(deg)
    pose = PoseMeasurement(theta=theta, xy=forward_kinematics(p, theta))
    try:
        _measure(rig, p, structure, plan, pose, progress or (lambda text: None), came_from)
    except (ArmError, ValueError) as exc:
        pose.error = str(exc)
        rig.apply(Transition(tuple(rig.profile_force().tolist()), (0.0, 0.0), rig.free_from(), plan.release),
                  load=True)
        rig.advance(rig.free_from() + plan.release)
        why = rig.recover()
        if why:
            pose.recoveries.append(why)
        rig.set_co_contraction(plan.levels(p)["min"])
        rig.set_move_speed(plan.hold_speed)
    return pose


def _measure(rig: Rig, p: ArmParams, structure: Structure, plan: MeasurementPlan, pose: PoseMeasurement,
             say: Callable[[str], None], came_from: Vec | None) -> None:
    """:func:`measure_pose`'s measurements, into ``pose``."""
    theta = pose.theta
    levels = plan.levels(p)
    rig.set_co_contraction(levels["min"])
    rest = _settle(rig, plan, 1.5)
    start = came_from if came_from is not None else inverse_kinematics(p, rest)
    pose.move_speed = move_to_pose(rig, p, structure, plan, np.asarray(start, dtype=float), theta)

    def stiffness(level: str) -> None:
        f_cc = levels[level]
        sp = plan_stiffness(p, structure, theta, f_cc, deflection=plan.deflection, cap=plan.push_cap,
                            stiff=plan.stiff_push, soft=plan.soft_push)
        pose.stiffness[level] = (f_cc, measure_stiffness(rig, sp))
        say(f"stiffness at {f_cc:g} N")

    stiffness("min")
    _settle(rig, plan)
    planned, margins = measured_directions(p, structure, theta, plan.directions)
    dirs = [d for d, m in zip(planned, margins, strict=True) if m >= plan.stability_threshold]
    pose.skipped = [(math.degrees(math.atan2(d[1], d[0])), m) for d, m in zip(planned, margins, strict=True)
                    if m < plan.stability_threshold]
    if len(dirs) < 2:
        raise ArmError(f"only {len(dirs)} of {len(planned)} directions keep the loaded arm stable")
    for k, d in enumerate(dirs):
        result = measure_yield(rig, plan, pose, d, yield_plan(p, structure, theta, d), plan.rate)
        pose.yields.append(result)
        say(f"force {k + 1}/{len(dirs)} along {result.angle_deg:.1f} deg: {result.force:.3f} N")
    pose.polygon = MeasuredPolygon.of(dirs, [y.force for y in pose.yields], mirrored=True)
    _, normal = pose.polygon.nearest_edge()
    d_min = _stable_side(p, structure, theta, normal, np.mean(np.array(planned), axis=0))
    pose.fsmin = measure_yield(rig, plan, pose, d_min, yield_plan(p, structure, theta, d_min), plan.fsmin_rate)
    say(f"|FSmin| along {pose.fsmin.angle_deg:.1f} deg: {pose.fsmin.force:.3f} N")
    before = _settle(rig, plan)
    rig.set_co_contraction(levels["max"])
    after = _settle(rig, plan)
    pose.rest_shift = float(np.linalg.norm(after - before))
    stiffness("max")
    rig.set_co_contraction(levels["min"])


def measure_structure(rig: Rig, p: ArmParams, structure: str, plan: MeasurementPlan,
                      progress: Progress | None = None, start: Vec | None = None,
                      on_pose: Callable[[StructureMeasurement], None] | None = None) -> StructureMeasurement:
    """Every pose of ``plan`` on the arm of ``structure`` (see the module), from the arm's pose ``start``
    (rad, at rest; None: the first pose is sent at once); ``progress(share done, text)``, ``on_pose(so far)``
    after each pose."""
    s = arm_structure(structure)
    s.check(p)
    out = StructureMeasurement(structure=s.name, params=p, plan=plan)
    n = len(plan.poses_deg)
    came_from: Vec | None = start
    for i, deg in enumerate(plan.poses_deg):
        def say(text: str, i: int = i, deg: float = deg) -> None:
            if progress is not None:
                progress(i / n, f"{s.name} pose {i + 1}/{n} (theta2 {deg:g} deg): {text}")
        say("moving there")
        pose = measure_pose(rig, p, s.name, plan, deg, say, came_from)
        out.poses.append(pose)
        if pose.error:
            say(f"stopped short: {pose.error}")
        if on_pose is not None:
            on_pose(out)
        came_from = pose.theta if not pose.error else None
    if progress is not None:
        progress(1.0, f"{s.name}: {n} poses measured")
    return out
