"""The measurement algorithms on a synthetic arm (ROS-free): the force-polygon search finds a known polygon,
the ± pushes a known stiffness, Table II its rows; profiles and the yield criterion on their own."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import numpy.typing as npt
import pytest

from rdja_control.arm.measure.planning import loaded_stiffness, measured_directions, stability_margin, yield_plan
from rdja_control.arm.measure.polygon import MeasuredPolygon, convex_hull, directions
from rdja_control.arm.measure.profiles import Constant, Piecewise, Profile, Transition, YieldRamp, smootherstep
from rdja_control.arm.measure.rig import settle
from rdja_control.arm.measure.session import MeasurementPlan, PoseMeasurement, measure_yield
from rdja_control.arm.measure.stiffness import Push, StiffnessPlan, StiffnessResult, measure_stiffness
from rdja_control.arm.measure.table2 import PAPER_TABLE2, table2, table2_text
from rdja_control.arm.measure.yielding import YieldCriterion, detect_yield, measure_max_force
from rdja_description.arm.inputs import Structure
from rdja_description.arm.inverse import holding_torque
from rdja_description.arm.kinematics import jacobian
from rdja_description.arm.structure import arm_structure
from rdja_description.params import load_arm

Vec = npt.NDArray[np.float64]


class SyntheticArm:
    """A known arm as a :class:`~rdja_control.arm.measure.rig.Rig`, sampled at 1 kHz.

    Statics: the end effector rests at x_eq + C (F − L) + Q(F − L), C = K⁻¹ (m/N), Q an even (quadratic)
    nonlinearity, F the external force, L the controller's equilibrium load (the force itself when applied
    with ``load``); it follows that rest with a first-order lag ``tau``. The forces it can hold are the
    polygon n_i · F <= h_i (facets ``normals``, ``distances``): with F beyond it the end effector runs away at
    ``runaway`` m/s per N of the excess (the distance of F outside the polygon).
    """

    def __init__(self, K: Vec, normals: Vec, distances: Vec, *, tau: float = 0.05, runaway: float = 0.5,
                 quadratic: float = 0.0, lead: float = 0.02) -> None:
        self.C = np.linalg.inv(K)
        self.normals, self.distances = normals, distances
        self.tau, self.runaway, self.quadratic, self.lead = tau, runaway, quadratic, lead
        self.t = 0.0
        self.x = np.zeros(2)
        self.drift = np.zeros(2)
        self.profile: Profile = Constant((0.0, 0.0))
        self.load = False
        self.ts: list[float] = []
        self.xs: list[Vec] = []
        self.co_contraction = 5.0
        self.move_speed = 2.0
        self.advance(0.3)                       # at rest, with samples to start from

    def excess(self, F: Vec) -> Vec:
        """F less its nearest point of the polygon (zero inside), N (a few projections onto the facets)."""
        G = F.copy()
        for _ in range(20):
            out = self.normals @ G - self.distances
            i = int(np.argmax(out))
            if out[i] <= 1e-12:
                break
            G = G - out[i] * self.normals[i]
        return F - G

    def now(self) -> float:
        return self.ts[-1] if self.ts else 0.0

    def positions(self, since: float, until: float = math.inf) -> tuple[Vec, Vec]:
        t = np.array(self.ts)
        sel = (t > since) & (t <= until)
        return t[sel], np.array(self.xs).reshape(-1, 2)[sel]

    def free_from(self) -> float:
        return self.t + self.lead

    def profile_force(self) -> Vec:
        return np.asarray(self.profile.force(self.free_from()))

    def apply(self, profile: Profile, load: bool = False) -> None:
        self.profile, self.load = profile, load

    def advance(self, until: float) -> None:
        h = 1e-3
        while self.t < until - 1e-12:
            self.t += h
            F = self.profile.force(self.t)
            rel = F - (F if self.load else np.zeros(2))
            q = self.quadratic * float(rel @ rel) * np.array([1.0, 1.0])
            rest = self.C @ rel + q + self.drift
            self.drift = self.drift + self.runaway * self.excess(F) * h
            self.x = self.x + (rest - self.x) * (h / self.tau)
            self.ts.append(self.t)
            self.xs.append(self.x.copy())

    def move_to(self, xy: tuple[float, float]) -> None:
        self.drift = np.zeros(2)

    def set_co_contraction(self, f_cc: float) -> None:
        self.co_contraction = f_cc

    def set_move_speed(self, speed: float) -> None:
        self.move_speed = speed

    def recover(self) -> str:
        return ""


def parallelogram(A: Vec) -> tuple[Vec, Vec]:
    """Facets (unit normals, distances) of {A u : |u|_inf <= 1}: n_i = row_i(A⁻¹)/|row_i|, h_i = 1/|row_i|."""
    G = np.linalg.inv(A)
    rows = np.vstack([G, -G])
    norms = np.linalg.norm(rows, axis=1)
    return rows / norms[:, None], 1.0 / norms


def true_max(normals: Vec, distances: Vec, d: Vec) -> float:
    """The largest force along the unit d inside the polygon: min over facets facing d of h_i / (n_i · d)."""
    c = normals @ d
    return float(np.min(np.where(c > 1e-12, distances / np.where(c > 1e-12, c, 1.0), np.inf)))


K_TRUE = np.array([[40.0, 25.0], [25.0, 300.0]])       # N/m, cn ~ 8.5
A_TRUE = np.array([[9.0, -4.0], [3.0, 6.0]])           # N: a skewed parallelogram of forces


def test_profiles_are_smooth_and_join_without_a_kink() -> None:
    assert smootherstep(-1.0) == 0.0 and smootherstep(2.0) == 1.0 and smootherstep(0.5) == 0.5
    tr = Transition((0.0, 0.0), (2.0, -1.0), 1.0, 2.0)
    np.testing.assert_allclose(tr.force(2.0), [1.0, -0.5])
    np.testing.assert_allclose(tr.force(9.0), [2.0, -1.0])
    pw = Piecewise((tr, Transition((2.0, -1.0), (0.0, 0.0), 3.5, 1.0)))
    np.testing.assert_allclose(pw.force(3.2), [2.0, -1.0])
    np.testing.assert_allclose(pw.force(0.0), [0.0, 0.0])
    with pytest.raises(ValueError, match="follow one another"):
        Piecewise((tr, Transition((0.0, 0.0), (1.0, 1.0), 2.0, 1.0)))
    ramp = YieldRamp((0.6, 0.8), 10.0, 0.0, approach=0.8, approach_time=3.0, rate=0.05)
    t = np.linspace(0.0, 12.0, 24001)
    mag = np.array([ramp.magnitude(x) for x in t])
    rate = np.diff(mag) / np.diff(t)
    assert np.all(rate >= -1e-9) and float(np.max(np.abs(np.diff(rate)))) < 0.01     # monotone, no rate jump
    assert mag[-1] == pytest.approx(min(15.0, 8.0 + 0.5 * (12.0 - 1.8 - 1.2)), rel=1e-6)
    assert ramp.magnitude(ramp.end() + 1.0) == pytest.approx(15.0)
    with pytest.raises(ValueError, match="unit"):
        YieldRamp((1.0, 1.0), 10.0, 0.0)


def test_the_yield_criterion_takes_the_last_slow_moment_and_ignores_creep_and_ringing() -> None:
    c = YieldCriterion()
    t = np.arange(0.0, 4.0, 1e-3)
    creep = np.stack([4e-3 * np.sin(0.8 * t), 1e-3 * np.sin(2.0 * t)], axis=1)          # <= 3.2 mm/s
    assert detect_yield(t, creep, c) is None
    ringing = np.stack([3e-3 * np.sin(9.0 * t), np.zeros_like(t)], axis=1)             # 27 mm/s, 6 mm apart
    assert detect_yield(t, ringing, c) is None
    onset = 2.5
    run = np.where(t > onset, 0.5 * 0.4 * (t - onset) ** 2, 0.0)                       # accelerates away
    found = detect_yield(t, creep + np.stack([run, run], axis=1), c)
    assert found is not None
    i, k = found
    assert onset <= t[i] < onset + 0.06 and t[k] > t[i]


def test_the_polygon_search_finds_a_known_polygon() -> None:
    """16 yields of the synthetic arm, planned 10 % off the truth: each within 1 % of the polygon's boundary;
    the hull's nearest edge is the weakest facet, and the yield along its normal |FSmin| within 1 %."""
    normals, dist = parallelogram(A_TRUE)
    arm = SyntheticArm(K_TRUE, normals, dist)
    dirs = directions(16)
    forces = []
    for d in dirs:
        plan = 1.1 * true_max(normals, dist, np.array(d))
        r = measure_max_force(arm, d, plan, approach_time=2.0, rate=0.05)
        assert r.yielded and r.held_within < 1e-3          # m: held until the onset (its own drift as it starts)
        forces.append(r.force)
        settle(arm, window=0.5, motion=1e-4)
    truth = np.array([true_max(normals, dist, np.array(d)) for d in dirs])
    np.testing.assert_allclose(forces, truth, rtol=0.01)
    poly = MeasuredPolygon.of(dirs, forces)
    h, n = poly.nearest_edge()
    i = int(np.argmin(dist))
    assert min(abs(float(n @ normals[i])), 1.0) == pytest.approx(1.0, abs=1e-3)      # the weakest facet's line
    assert h == pytest.approx(dist[i], rel=0.01)
    r = measure_max_force(arm, (float(n[0]), float(n[1])), 1.2 * h, approach_time=2.0, rate=0.03)
    assert r.force == pytest.approx(float(dist.min()), rel=0.01)


def test_half_the_circle_mirrored_is_the_symmetric_polygon() -> None:
    """The boundary points over half the circle and their mirror images: the whole polygon's hull, its nearest
    edge the weakest facet (the session measures a symmetric set so)."""
    normals, dist = parallelogram(A_TRUE)
    for offset in (0.0, 0.3, 2.0):
        half = [(math.cos(offset + k * math.pi / 16), math.sin(offset + k * math.pi / 16)) for k in range(16)]
        poly = MeasuredPolygon.of(half, [true_max(normals, dist, np.array(d)) for d in half], mirrored=True)
        assert poly.mirrored and len(poly.points) == 16
        assert np.all(normals @ poly.hull.T <= dist[:, None] + 1e-9)                 # inside the true polygon
        x, y = poly.hull[:, 0], poly.hull[:, 1]
        area = 0.5 * abs(float(x @ np.roll(y, -1) - y @ np.roll(x, -1)))
        assert area == pytest.approx(4.0 * abs(float(np.linalg.det(A_TRUE))), rel=0.05)
        assert {tuple(v) for v in poly.hull.round(9)} == {tuple(-v) for v in poly.hull.round(9)}   # symmetric
        h, n = poly.nearest_edge()
        assert h == pytest.approx(float(dist.min()), rel=0.01)
        assert abs(float(n @ normals[int(np.argmin(dist))])) == pytest.approx(1.0, abs=1e-3)
    with pytest.raises(ValueError, match="at least 3"):
        MeasuredPolygon.of(half[:2], [1.0, 1.0])
    assert len(MeasuredPolygon.of(half[:2], [1.0, 1.0], mirrored=True).hull) == 4


class RunsOffOnce(SyntheticArm):
    """The synthetic arm whose first yield ramp it runs off at the start of (0.3-0.8 s in, at 0.1 m/s, with
    the force still a few percent of the plan), as the 4m arm did on a loaded host in a few of its ramps."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        self.ramps: list[float] = []
        super().__init__(*args, **kwargs)

    def apply(self, profile: Profile, load: bool = False) -> None:
        if isinstance(profile, YieldRamp):
            self.ramps.append(profile.start)
        super().apply(profile, load)

    def advance(self, until: float) -> None:
        while self.t < until - 1e-12:
            super().advance(self.t + 1e-3)
            if len(self.ramps) == 1 and 0.3 < self.t - self.ramps[0] < 0.8:
                self.drift = self.drift + np.array([0.0, 0.1e-3])


def test_a_yield_far_below_the_analysis_is_measured_again_and_a_run_off_does_not_stand() -> None:
    """measure_yield: a run-off at the start of the ramp (a yield at a few percent of the plan) is measured
    again and the repeat, at the true limit, stands, both kept; a limit truly below half the plan is found
    twice and stands; a yield near the plan is measured once."""
    normals, dist = parallelogram(A_TRUE)
    d = (1.0, 0.0)
    truth = true_max(normals, dist, np.array(d))
    plan = MeasurementPlan(approach_time=2.0, rate=0.05, settle_window=0.5, settle_timeout=5.0)
    pose = PoseMeasurement(theta=np.zeros(2), xy=np.zeros(2))
    runs_off = RunsOffOnce(K_TRUE, normals, dist)
    r = measure_yield(runs_off, plan, pose, d, 1.1 * truth, plan.rate)
    assert len(pose.repeated) == 1
    first, again = pose.repeated[0]
    assert first.yielded and first.force < 0.1 * truth and again is r
    assert r.force == pytest.approx(truth, rel=0.01)
    pose = PoseMeasurement(theta=np.zeros(2), xy=np.zeros(2))
    arm = SyntheticArm(K_TRUE, normals, dist)
    r = measure_yield(arm, plan, pose, d, 3.0 * truth, plan.rate)                  # the limit at a third of it
    assert len(pose.repeated) == 1 and r.force == pytest.approx(truth, rel=0.05)
    assert pose.repeated[0][0].force == pytest.approx(truth, rel=0.05)
    pose = PoseMeasurement(theta=np.zeros(2), xy=np.zeros(2))
    r = measure_yield(arm, plan, pose, d, 1.1 * truth, plan.rate)
    assert pose.repeated == [] and r.force == pytest.approx(truth, rel=0.01)


def test_a_limit_below_the_plan_is_still_found_and_none_is_reported_as_none() -> None:
    normals, dist = parallelogram(A_TRUE)
    arm = SyntheticArm(K_TRUE, normals, dist)
    d = (1.0, 0.0)
    r = measure_max_force(arm, d, 3.0 * true_max(normals, dist, np.array(d)), approach_time=2.0)
    assert r.yielded and r.force == pytest.approx(true_max(normals, dist, np.array(d)), rel=0.05)
    settle(arm, window=0.5, motion=1e-4)
    strong = SyntheticArm(K_TRUE, normals, 100.0 * dist)
    r = measure_max_force(strong, d, 1.0, approach_time=1.0, rate=0.2, ceiling=1.2)
    assert not r.yielded and r.force == pytest.approx(1.2)


def test_the_pushes_give_a_known_stiffness_and_cancel_the_even_nonlinearity() -> None:
    normals, dist = parallelogram(100.0 * A_TRUE)
    arm = SyntheticArm(K_TRUE, normals, dist, quadratic=2e-3)          # 2 mm at 1 N: 10 % of a 20 mm deflection
    lam, V = np.linalg.eigh(K_TRUE)
    plan = StiffnessPlan((Push(tuple(V[:, 1]), 2.0, 1.0, 0.5, 0.4), Push(tuple(V[:, 0]), 0.3, 1.0, 0.5, 0.4)))
    m = measure_stiffness(arm, plan)
    np.testing.assert_allclose(m.K, K_TRUE, rtol=1e-3)
    np.testing.assert_allclose(m.eigenvalues, lam, rtol=1e-3)
    assert m.condition_number == pytest.approx(lam[1] / lam[0], rel=1e-3) and m.asymmetry < 1e-3
    # Along x and y it is the same stiffness (any two independent directions give it).
    xy = measure_stiffness(arm, StiffnessPlan((Push((1.0, 0.0), 0.5, 1.0, 0.5, 0.4),
                                               Push((0.0, 1.0), 0.5, 1.0, 0.5, 0.4))))
    np.testing.assert_allclose(xy.K, K_TRUE, rtol=1e-3)
    with pytest.raises(ValueError, match="parallel"):
        StiffnessPlan((Push((1.0, 0.0), 1.0), Push((-1.0, 0.0), 1.0)))
    with pytest.raises(ValueError, match="positive definite"):
        StiffnessResult.of([[1.0, 0.0], [0.0, -1.0]])


def test_the_hull_drops_inner_points() -> None:
    pts = np.array([[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0], [0.0, -1.0], [0.1, 0.1], [0.5, 0.5]])
    hull = convex_hull(pts)
    assert len(hull) == 4 and [0.1, 0.1] not in hull.tolist()


def _report(structure: str, actuators: int, fsmin: list[float], cn_min: list[float], cn_max: list[float],
            shift: float = 1e-4) -> dict[str, Any]:
    theta2 = [30.0, 60.0, 90.0, 120.0, 150.0]
    poses = []
    for k, deg in enumerate(theta2):
        poses.append({"theta2_deg": deg, "equilibrium_shift_m": shift,
                      "stiffness": {"min": {"measured": {"condition_number": cn_min[k], "eigenvalues": [5.0, 50.0]}},
                                    "max": {"measured": {"condition_number": cn_max[k], "eigenvalues": [9.0, 90.0]}}},
                      "force": {"fsmin": {"measured": fsmin[k]}}})
    return {"structure": structure, "actuators": actuators, "poses": poses}


def test_table_ii_from_measurements_agrees_with_the_paper_and_says_so() -> None:
    r1 = _report("1m2b", 3, [9.5, 9.52, 9.49, 9.5, 9.51], [16.0, 4.0, 2.2, 4.0, 16.0], [55.0, 17.0, 12.0, 17.0, 55.0])
    r4 = _report("4m", 4, [4.9, 5.5, 6.7, 9.5, 9.5], [87.0, 19.0, 6.8, 3.0, 4.2], [87.0, 19.0, 6.8, 3.0, 4.2])
    t = table2(r1, r4)
    rows = {r["row"]: r for r in t["rows"]}
    assert [r["row"] for r in t["rows"]] == [r[0] for r in PAPER_TABLE2]
    assert t["agrees"], table2_text(t)
    assert rows["Number of actuators"]["wins"] == "1m2b"
    assert rows["Maximum force isotropy"]["1m2b"] == "higher"
    crossing = rows["Minimum end effector stiffness isotropy"]["crossings_deg"]
    assert len(crossing) == 1 and 90.0 < crossing[0] < 120.0
    # Data that disagree say so: a 4m arm stronger everywhere, a 1m2b that moves with its stiffness.
    bad = table2(_report("1m2b", 3, [4.0] * 5, [16.0] * 5, [55.0] * 5, shift=5e-3), r4)
    bad_rows = {r["row"]: r for r in bad["rows"]}
    assert not bad["agrees"] and not bad_rows["Maximum force isotropy"]["agrees"]
    assert bad_rows["Independent position-stiffness control of end effector"]["1m2b"] == "not possible"
    assert "DOES NOT agree" in table2_text(bad)


@pytest.mark.parametrize(("structure", "name"), [("1m2b", "salvucci2013"), ("4m", "salvucci2013_4m")])
def test_the_loaded_stiffness_is_the_arms_and_the_half_circle_keeps_it_stable(structure: Structure, name: str
                                                                                ) -> None:
    """The stiffness of the arm holding F (loaded springs and the geometric term) is −d(T + Jᵀ F)/dtheta at the
    loaded motors; a push along the nearly extended arm buckles it before the actuators' limit, and the
    measured half circle leaves that out."""
    p = load_arm(name)
    s = arm_structure(structure)
    theta = np.array([0.2, math.radians(60.0)])
    F = np.array([-3.0, 2.0])
    m = s.loaded_motor_angles(p, theta, 5.0, holding_torque(p, theta, F))
    K = np.zeros((2, 2))
    for j in range(2):
        e = np.zeros(2)
        e[j] = 1e-6
        gen = [np.asarray(s.joint_torque(p, theta + sg * e, m)) + jacobian(p, theta + sg * e).T @ F
               for sg in (1.0, -1.0)]
        K[:, j] = -(gen[0] - gen[1]) / 2e-6
    np.testing.assert_allclose(loaded_stiffness(p, structure, theta, 5.0, F), K, rtol=1e-6, atol=1e-6)
    extended = np.array([0.0, math.radians(10.0)])
    push = (-1.0, 0.0)                      # towards the base, along the arm
    assert stability_margin(p, structure, extended, 5.0, push) < 0.0
    assert yield_plan(p, structure, extended, push) > 50.0                         # N: the actuators' limit
    dirs, margins = measured_directions(p, structure, extended, 16)
    angles = np.degrees(np.arctan2([d[1] for d in dirs], [d[0] for d in dirs]))
    assert len(dirs) == 16 and min(margins) >= 0.2
    assert np.allclose(np.diff(np.unwrap(np.radians(angles))), math.pi / 16)          # 11.25 deg apart
    assert all(180.0 - abs(a) > 10.0 for a in angles)                               # the push along the arm left out


def test_the_end_effector_row_asks_the_stiffness_to_grow_not_every_eigenvalue() -> None:
    """The 1m2b's smaller eigenvalue at theta2 = 90 deg is its SEA's, the same at both levels (the analysis's
    ratio is 1.000): the row still reads "possible" when the rest is kept and the stiffness (its trace) grew,
    and "not possible" when the stiffness did not grow at a pose."""
    r1 = _report("1m2b", 3, [9.5] * 5, [16.0, 4.0, 2.2, 4.0, 16.0], [55.0, 17.0, 12.0, 17.0, 55.0])
    r4 = _report("4m", 4, [4.9, 5.5, 6.7, 9.5, 9.5], [87.0, 19.0, 6.8, 3.0, 4.2], [87.0, 19.0, 6.8, 3.0, 4.2])
    mid = r1["poses"][2]["stiffness"]
    mid["min"]["measured"]["eigenvalues"] = [9.94, 22.4]
    mid["max"]["measured"]["eigenvalues"] = [9.93, 119.2]          # the smaller one 0.1 % lower: noise
    row = {r["row"]: r for r in table2(r1, r4)["rows"]}["Independent position-stiffness control of end effector"]
    assert row["1m2b"] == "possible" and row["agrees"]
    mid["max"]["measured"]["eigenvalues"] = [9.93, 22.3]           # nothing grew
    row = {r["row"]: r for r in table2(r1, r4)["rows"]}["Independent position-stiffness control of end effector"]
    assert row["1m2b"] == "not possible"
