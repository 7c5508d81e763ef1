"""The measurement's plan on the simulated arms' closed loop, ROS-free: the moves from pose to pose that the
controller's reach guard accepts (tests/rdja_arm_loop.py: the plant and drives of the hardware file, the
master's set-point profile, the real ArmSetpointStep and ReachGuard, one SYNC late as in the graph)."""

from __future__ import annotations

import itertools
import math

import numpy as np
import numpy.typing as npt
import pytest
from rdja_arm_loop import LoopRig

from rdja_control.arm.measure.planning import move_guard, move_speed, yield_plan
from rdja_control.arm.measure.profiles import Profile
from rdja_control.arm.measure.session import DEFAULT_POSES_DEG, MeasurementPlan, move_to_pose
from rdja_control.arm.measure.yielding import measure_max_force
from rdja_control.arm.reach_guard import UnsafeMoveError
from rdja_description.arm.inputs import Structure
from rdja_description.arm.kinematics import forward_kinematics
from rdja_description.arm.structure import arm_structure
from rdja_description.params import load_arm

START_DEG = 90.0        # theta2 of the hardware files' theta0, where a measurement starts


class LateEquilibria(LoopRig):
    """The loop whose controller takes up the newest equilibrium only every ``period`` s of the arm's time: a
    loaded host's executor in lockstep, where the arm's time does not wait for the subscriptions."""

    period = 0.6

    def __init__(self, hardware: str, damping_time: float) -> None:
        self.pending: tuple[float, float] | None = None
        self.taken = 0.0
        super().__init__(hardware, damping_time=damping_time)

    def move_to(self, xy: tuple[float, float]) -> None:
        self.pending = xy

    def sync(self) -> None:
        super().sync()
        if self.pending is not None and self.t - self.taken >= self.period:
            super().move_to(self.pending)
            self.pending, self.taken = None, self.t


class Delayed:
    """``profile`` ``lag`` s late."""

    def __init__(self, profile: Profile, lag: float) -> None:
        self.profile, self.lag = profile, lag

    def force(self, t: float) -> npt.NDArray[np.float64]:
        return np.asarray(self.profile.force(t - self.lag))

    def end(self) -> float:
        return self.profile.end() + self.lag


class LateLoads(LoopRig):
    """The loop whose controller holds each equilibrium load ``lag`` s after its stamp, while the plant feels the
    force at its stamp: a controller that took its loads through a lagging executor (the plant takes its
    forces on the driver's hot path)."""

    lag = 0.3

    def _sample(self) -> None:
        profile = self.profile
        if self.load:
            force = np.asarray(profile.force(self.t), dtype=float)
            self.profile = Delayed(profile, self.lag)     # (the load of the sample from the lagging profile)
            try:
                super()._sample()
            finally:
                self.profile = profile
            self.plant.set_external(force, np.zeros(3))      # the force acts at its stamp
        else:
            super()._sample()


@pytest.mark.parametrize(("parameter_set", "structure"), [("salvucci2013", "1m2b"), ("salvucci2013_4m", "4m")])
def test_every_move_of_the_default_plan_is_one_the_reach_guard_accepts(parameter_set: str, structure: Structure
                                                                       ) -> None:
    """From the start pose through the default poses, each move at the plan's rate limit fits the URDF range by
    the controller's own check, from rest at the minimum co-contraction; at the controller's default 2 rad/s
    the 1m2b arm's first move (90 -> 10 deg: joint 2 may swing to -0.60 rad) and its next (10 -> 20 deg) do not."""
    p = load_arm(parameter_set, structure=structure)
    s = arm_structure(structure)
    plan = MeasurementPlan()
    f_cc = plan.levels(p)["min"]
    guard = move_guard(p, structure)
    poses = (START_DEG, *plan.poses_deg)
    refused_at_default = []
    for a, b in itertools.pairwise(poses):
        th_a, th_b = plan.theta(a), plan.theta(b)
        speed = move_speed(p, structure, th_a, th_b, f_cc, limit=plan.move_speed, share=plan.move_share)
        assert 0.0 < speed <= plan.move_speed
        m0, m1 = s.motor_angles(p, th_a, f_cc), s.motor_angles(p, th_b, f_cc)
        guard.measure(th_a, (0.0, 0.0))
        reach = guard.check(m0, m1, speed)
        assert reach.low[1] > 0.0 and reach.high[1] < math.pi
        try:
            guard.check(m0, m1, plan.hold_speed)
        except UnsafeMoveError:
            refused_at_default.append((a, b))
    assert plan.poses_deg == DEFAULT_POSES_DEG
    if structure == "1m2b":
        assert refused_at_default == [(90.0, 10.0), (10.0, 20.0)]


def test_a_move_that_fits_at_no_speed_is_an_error() -> None:
    """A pose beyond joint 2's lower limit (theta2 = -5 deg): no rate limit fits; a share of 0 is no share."""
    p = load_arm("salvucci2013")
    with pytest.raises(ValueError, match="no rate limit"):
        move_speed(p, "1m2b", (0.0, math.pi / 2), (0.0, math.radians(-5.0)), 5.0, limit=0.5)
    with pytest.raises(ValueError, match="share"):
        move_speed(p, "1m2b", (0.0, math.pi / 2), (0.0, 1.0), 5.0, limit=0.5, share=0.0)


def test_the_plan_reaches_the_nearly_extended_poses_through_the_guard_with_late_equilibria() -> None:
    """The 1m2b arm's theta2 = 10, 20, 30 deg, which the controller refused to a chain of small equilibrium steps
    once its executor took them late (jumps of the equilibrium moved at 2 rad/s while the arm still swung):
    the plan's one equilibrium per pose at the guard's rate limit is accepted and the arm rests within 1 mm."""
    plan = MeasurementPlan()
    rig = LateEquilibria("salvucci2013", damping_time=plan.damping_time)
    rig.advance(0.5)
    came = plan.theta(START_DEG)
    for deg in (10.0, 20.0, 30.0):
        theta = plan.theta(deg)
        move_to_pose(rig, rig.p, "1m2b", plan, came, theta)
        assert rig.refusals == []
        assert rig.step.max_speed == plan.hold_speed
        assert float(np.linalg.norm(forward_kinematics(rig.p, rig.plant.theta) - forward_kinematics(rig.p, theta))
                     ) < 1e-3
        came = theta

    # The way it was refused: the same move to 10 deg as a 4 s path of equilibria 20 ms apart.
    rig = LateEquilibria("salvucci2013", damping_time=plan.damping_time)
    rig.advance(0.5)
    a, b = plan.theta(START_DEG), plan.theta(10.0)
    t0 = rig.now()
    for k in range(1, 201):
        u = k / 200
        th = a + u * u * u * (10.0 + u * (6.0 * u - 15.0)) * (b - a)
        xy = forward_kinematics(rig.p, th)
        rig.move_to((float(xy[0]), float(xy[1])))
        rig.advance(t0 + 0.02 * k)
    rig.advance(rig.now() + 2.0)
    assert rig.refusals and "joint2 may swing down" in rig.refusals[0]


def test_a_load_held_after_its_stamp_makes_the_soft_arm_run_off_at_the_start_of_the_ramp() -> None:
    """The 4m arm at theta2 = 120 deg, 5 N, along 135 deg (damping_time 0.2 s), one of the ramps that ran off in
    the graph on a loaded host (0.131 N of 9.84 N, detected at 1.39 N 0.55 s later): with the load at its
    stamps the yield is the analysis's within 2 %; with the load held 0.3 s late the arm, as soft as 15 N/m,
    runs off within the ramp's first half second, at a force and a detection as the graph's."""
    plan = MeasurementPlan()
    theta = plan.theta(120.0)
    d = (math.cos(math.radians(135.0)), math.sin(math.radians(135.0)))
    results = []
    for rig in (LoopRig("salvucci2013_4m", damping_time=0.2), LateLoads("salvucci2013_4m", damping_time=0.2)):
        rig.advance(0.3)
        move_to_pose(rig, rig.p, "4m", plan, plan.theta(START_DEG), theta)
        want = yield_plan(rig.p, "4m", theta, d)
        start = rig.free_from()
        r = measure_max_force(rig, d, want, criterion=plan.criterion, approach_time=plan.approach_time,
                              rate=plan.rate, release=plan.release, held_at=forward_kinematics(rig.p, theta))
        results.append((r, want, start))
    (on_time, want, _), (late, _, start) = results
    assert want == pytest.approx(9.835, abs=1e-3)
    assert on_time.force == pytest.approx(want, rel=0.02)
    assert late.yielded and late.force < 0.03 * want and late.t_onset - start < 0.5
    assert late.force == pytest.approx(0.131, abs=0.02) and late.force_detected < 2.5
