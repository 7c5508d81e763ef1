"""The maximum end-effector force along a direction, from where the arm yields ([1m2b] section III).

The force F d along the unit direction d is ramped (:class:`~rdja_control.arm.measure.profiles.YieldRamp`)
as an external force on the arm and, at the same moments, as the controller's equilibrium load: the
controller then holds the pose with each pair's slacker spring at the co-contraction force and the other
taking the load, the paper's condition for the maximum force (the pair gives r (f − f_cc) with f up to
tau_motor_max / r_m). Without the load (motors fixed) the arm would deflect by 0.26 rad before a motor
reached its limit, and the antagonist would go slack (its least force 1.9 N, not f_cc = 5 N): neither the
pose nor the condition of the analysis.

Criterion (:class:`YieldCriterion`). While every motor holds, the end effector only creeps: the load
feed-forward keeps the pose, and what moves it is the drives' position loops lagging behind the changing
load (a few millimetres, at a few mm/s, over the ramps used; the controllers' damping keeps the arm from
ringing). Once a motor is at its torque limit its spring takes no more force: the next increments of force
have no actuator to answer them and move the arm at the compliance of the springs left, an order of
magnitude faster and accelerating, where the holding arm's creep is bounded by the drives' lag. The arm has
**yielded** when its end effector, having last moved slower than ``speed`` (m/s, over ``speed_window``
s), has since moved faster than that all the way and covered more than ``leave`` m: creep never goes that
fast, ringing turns back within half a period. The **yield force** is the force at the onset, that last
slow moment. Its resolution is the ramp's rate times the time the arm takes to speed up past ``speed``
(about a tenth of a second): below 1 % at the ramps' slow rates. During the ramp's fast approach the
creep is larger (it grows with the load's rate: 10 mm at 12 mm/s along a stiff direction approached in
2.5 s), so a yield whose onset lies before the slow part (a push that buckles the arm, a limit far below
the plan) must have run ``leave_early`` m; its onset then has the approach's coarse resolution.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from rdja_control.arm.measure.profiles import Transition, YieldRamp
from rdja_control.arm.measure.rig import Rig, mean_position

__all__ = ["YieldCriterion", "YieldResult", "detect_yield", "measure_max_force", "speeds"]

Vec = npt.NDArray[np.float64]


@dataclass(frozen=True)
class YieldCriterion:
    """Speed (m/s), its window (s) and distance (m) of the yield criterion (see the module)."""

    speed: float = 0.01
    speed_window: float = 0.02
    leave: float = 5e-3
    leave_early: float = 0.03

    def __post_init__(self) -> None:
        for name in ("speed", "speed_window", "leave", "leave_early"):
            if not (math.isfinite(getattr(self, name)) and getattr(self, name) > 0.0):
                raise ValueError(f"{name}: must be > 0, got {getattr(self, name)}")


@dataclass(frozen=True)
class YieldResult:
    """One direction's measurement: the yield force (N) at the onset and what the detection saw."""

    direction: tuple[float, float]
    plan: float                  # N, where the ramp's slow part was centred
    yielded: bool
    force: float                 # N at the onset (the ramp's top if it did not yield)
    force_detected: float        # N when the yield was detected
    t_onset: float               # s, the arm's time
    t_detected: float
    held_within: float           # m, the farthest the end effector was from its held position before the onset

    @property
    def angle_deg(self) -> float:
        return math.degrees(math.atan2(self.direction[1], self.direction[0]))

    def as_json(self) -> dict[str, Any]:
        return {"direction_deg": self.angle_deg, "force": self.force, "yielded": self.yielded,
                "force_detected": self.force_detected, "t_onset": self.t_onset, "t_detected": self.t_detected,
                "held_within_m": self.held_within, "plan": self.plan}


def speeds(t: Vec, xy: Vec, window: float) -> Vec:
    """|dx/dt| (m/s) at each sample: the displacement over the ``window`` s centred on it (one-sided at the
    ends)."""
    n = len(t)
    lo = np.searchsorted(t, t - 0.5 * window, side="left")
    hi = np.minimum(np.searchsorted(t, t + 0.5 * window, side="right") - 1, n - 1)
    dt = t[hi] - t[lo]
    with np.errstate(divide="ignore", invalid="ignore"):
        v = np.linalg.norm(xy[hi] - xy[lo], axis=1) / dt
    return np.where(dt > 0.0, v, 0.0)


def detect_yield(t: Vec, xy: Vec, criterion: YieldCriterion, slow_from: float = -math.inf
                 ) -> tuple[int, int] | None:
    """(onset, detection) sample indices of a yield in the end effector's path xy (m) at times t (s), or
    None (see the module; ``slow_from``, s: where the ramp's slow part begins)."""
    c = criterion
    if len(t) < 3:
        return None
    v = speeds(t, xy, c.speed_window)
    slow = np.flatnonzero(v <= c.speed)
    if len(slow) == 0:
        return None
    onset = int(slow[-1])                 # the last slow sample: the arm has been fast since
    leave = c.leave if t[onset] >= slow_from else c.leave_early
    far = np.flatnonzero(np.linalg.norm(xy[onset:] - xy[onset], axis=1) > leave)
    if len(far) == 0:
        return None
    return onset, onset + int(far[0])


def measure_max_force(rig: Rig, direction: tuple[float, float], plan: float, *,
                      criterion: YieldCriterion = YieldCriterion(), approach_time: float = 3.5,
                      rate: float = 0.05, ceiling: float = 1.5, release: float = 1.5, poll: float = 0.05,
                      held_at: Vec | None = None) -> YieldResult:
    """Ramp the force along ``direction`` (unit) with the slow part around ``plan`` N until the arm yields
    (or the ramp reaches ``ceiling`` x plan), then take the force (and the load) back to zero over
    ``release`` s. The arm is to be at rest at its equilibrium, ``held_at`` (m; default: its mean position
    over the last 0.2 s)."""
    now = rig.now()
    x0 = np.asarray(held_at) if held_at is not None else mean_position(rig, now - 0.2, now)
    start = rig.free_from()
    ramp = YieldRamp(direction, plan, start, approach_time=approach_time, rate=rate, ceiling=ceiling)
    rig.apply(ramp, load=True)
    ts, xys = np.empty(0), np.empty((0, 2))
    seen = start
    found: tuple[int, int] | None = None
    while found is None and seen < ramp.end() + 1.0:
        rig.advance(rig.now() + poll)
        t, xy = rig.positions(seen)
        if len(t):
            seen = float(t[-1])
            ts, xys = np.concatenate([ts, t]), np.concatenate([xys, xy])
            found = detect_yield(ts, xys, criterion, slow_from=ramp.slow_from())
    t_r = rig.free_from()
    rig.apply(Transition(tuple(ramp.force(t_r).tolist()), (0.0, 0.0), t_r, release), load=True)
    rig.advance(t_r + release)
    ds = np.linalg.norm(xys - x0, axis=1) if len(ts) else np.zeros(1)
    if found is None:
        top = ramp.magnitude(ramp.end())
        return YieldResult(direction, plan, False, top, top, math.nan, math.nan, float(ds.max()))
    onset, k = found
    return YieldResult(direction, plan, True, ramp.magnitude(float(ts[onset])), ramp.magnitude(float(ts[k])),
                       float(ts[onset]), float(ts[k]), float(ds[:onset + 1].max()))
