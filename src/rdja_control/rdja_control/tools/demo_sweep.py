"""The demo's external-torque sweep: which eq. 43 frequencies, how long each dwell lasts, the torque at any time.

eq. 43 gives w_i = 2^(-(14-i)/4) rad/s, i = 1..53 (0.105 .. 861 rad/s), with tau_E amplitudes of 50 N m for
w <= 1 rad/s and 50 / w above (:func:`rdja_control.rdja.sweep.sweep_excitation`). The simulated joint runs
in (simulated or wall-clock) real time, so a dwell costs its length: the demo drives a subset.

* ``default``: every third frequency from i = 19 to 46, 2.38 .. 256 rad/s (10 dwells, 29.4 s of sweep: in
  lockstep on a two-core host, which runs the simulated joint at 0.15 .. 0.3 of real time, about two
  minutes);
* ``quick``: every third from i = 31 to 46, 19.0 .. 256 rad/s (6 dwells, 6.3 s), for a test;
* ``full``: all 53 (1511 s = 25 min of sweep; at 861 rad/s the output moves by |Y| tau_E ~ 6e-6 rad, close
  to the encoders' resolution).

Each dwell holds ``a_i sin(w_i (t - t_i))`` for :data:`SETTLE_PERIODS` period of settling plus
:data:`MEASURE_PERIODS` measured periods, and at least ``min_dwell`` seconds (whole periods), so it starts
and ends at zero torque and the signal is continuous — the dwells :func:`rdja_control.validation.frf.
detect_dwells` finds again in the recording.

:class:`SweepSender` turns a plan into the torques of successive SYNC periods, each stamped with the start
of its period and sent ahead of the joint's present (the simulated plant applies a wrench stamped ahead
from its stamp), whoever calls it: the demo's process on the joint's samples, or the graph's own process
on a ticker (:mod:`rdja_control.composed.excitation`).
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Callable
from dataclasses import dataclass
from functools import cached_property
from typing import Protocol

import numpy as np
import numpy.typing as npt

from rdja_control.rdja.sweep import sweep_excitation
from rdja_control.validation.frf import Dwell
from rdja_description.params import RdjaParams

__all__ = ["MEASURE_PERIODS", "MIN_DWELL", "SETTLE_PERIODS", "SUBSETS", "SweepPlan", "SweepSender", "TorquePlan",
           "plan_sweep"]

Vec = npt.NDArray[np.float64]

#: eq. 43 indices i of each subset.
SUBSETS: dict[str, tuple[int, ...]] = {
    "default": tuple(range(19, 47, 3)),
    "quick": tuple(range(31, 47, 3)),
    "full": tuple(range(1, 54)),
}
#: Periods of each dwell left to settle (the validation skips as much), and periods measured after them.
SETTLE_PERIODS = 1
MEASURE_PERIODS = 3
#: Shortest dwell, s.
MIN_DWELL = 1.0


@dataclass(frozen=True)
class SweepPlan:
    """A stepped sine over some eq. 43 frequencies, in seconds from its start."""

    subset: str
    indices: tuple[int, ...]   # eq. 43 index i of each dwell
    w: Vec                     # rad/s
    a: Vec                     # N m
    dwells: tuple[Dwell, ...]  # t_start, t_end in s from the start of the sweep

    @property
    def duration(self) -> float:
        """Seconds from the start of the first dwell to the end of the last."""
        return self.dwells[-1].t_end if self.dwells else 0.0

    def torque(self, t: float) -> float:
        """tau_E at t seconds from the start, N m (zero before and after the sweep)."""
        if t < 0.0 or t >= self.duration:
            return 0.0
        k = bisect.bisect_right(self._starts, t) - 1
        d = self.dwells[k]
        return float(self.a[k]) * math.sin(d.w * (t - d.t_start))

    @cached_property
    def _starts(self) -> tuple[float, ...]:
        return tuple(d.t_start for d in self.dwells)

    def to_dict(self) -> dict[str, object]:
        """The plan for report.json."""
        return {
            "subset": self.subset, "duration_s": self.duration,
            "settle_periods": SETTLE_PERIODS, "measure_periods": MEASURE_PERIODS,
            "dwells": [{"i": i, "w": float(w), "amplitude": float(a), "t_start": d.t_start, "t_end": d.t_end}
                       for i, w, a, d in zip(self.indices, self.w, self.a, self.dwells, strict=True)],
            "units": {"w": "rad/s", "amplitude": "N m", "t_start": "s", "t_end": "s"},
        }


def plan_sweep(params: RdjaParams, subset: str = "default", min_dwell: float = MIN_DWELL) -> SweepPlan:
    """The dwells of ``subset`` (:data:`SUBSETS`) of the eq. 43 sweep of a parameter set."""
    if subset not in SUBSETS:
        raise ValueError(f"unknown sweep subset {subset!r}: expected one of {', '.join(SUBSETS)}")
    if not (math.isfinite(min_dwell) and min_dwell >= 0.0):
        raise ValueError(f"min_dwell must be finite and >= 0 s, got {min_dwell}")
    spec = params.sweep
    w_all, a_all = sweep_excitation(spec)
    indices = tuple(i for i in SUBSETS[subset] if spec.i_first <= i <= spec.i_last)
    if not indices:
        raise ValueError(f"parameter set {params.name} sweeps i = {spec.i_first}..{spec.i_last}: no frequency of "
                         f"the {subset!r} subset")
    pick = np.array([i - spec.i_first for i in indices])
    w, a = w_all[pick], a_all[pick]
    dwells: list[Dwell] = []
    t = 0.0
    for wi in w:
        period = 2.0 * math.pi / float(wi)
        n = max(SETTLE_PERIODS + MEASURE_PERIODS, math.ceil(min_dwell / period - 1e-9))
        dwells.append(Dwell(w=float(wi), t_start=t, t_end=t + n * period))
        t += n * period
    return SweepPlan(subset=subset, indices=indices, w=w, a=a, dwells=tuple(dwells))


class TorquePlan(Protocol):
    """What :class:`SweepSender` sends: a torque at any time (N m, s from the start) over ``duration`` s
    (a :class:`SweepPlan`, or the calibration experiment's known load)."""

    @property
    def duration(self) -> float: ...

    def torque(self, t: float) -> float: ...


class SweepSender:
    """The torques of a plan, period by period, sent ahead of the joint's present (ROS-free).

    :meth:`advance` at the present ``now`` (s, the stamps' time base) sends the torque of every period of
    ``period`` s up to ``now + ahead``, each through ``publish(stamp_ns, torque N m)`` stamped with the start
    of its period, once at least ``batch`` periods are due; the first dwell starts ``lead`` s after the first
    period sent, and the sweep is over once ``now`` is ``tail`` s past its end (the torques after it are
    zero)."""

    def __init__(self, plan: TorquePlan, publish: Callable[[int, float], None], *, period: float = 1e-3,
                 ahead: float = 0.5, batch: int = 25, lead: float = 0.2, tail: float = 0.3) -> None:
        if not (math.isfinite(period) and period > 0.0 and math.isfinite(ahead) and ahead >= 0.0):
            raise ValueError(f"period must be > 0 s and ahead >= 0 s, got {period} and {ahead}")
        if not 1 <= batch <= max(1, round(ahead / period)):
            raise ValueError(f"batch must be in [1, ahead / period = {round(ahead / period)}], got {batch}")
        self.plan = plan
        self.publish = publish
        self.period, self.ahead, self.batch, self.lead, self.tail = period, ahead, batch, lead, tail
        self.t0: float | None = None       # s in the stamps' time base: the start of the first dwell
        self.t_now = math.nan              # the present at the last call, s
        self.samples = 0                   # torques sent
        self.peak = 0.0                    # largest |torque| sent, N m
        self.finished = False
        self._next: int | None = None      # the index (stamp / period) of the next period to send
        self._first = 0                    # ... and of the first one sent
        self._period_ns = round(period * 1e9)

    def advance(self, now: float) -> bool:
        """Send what is due at the present ``now`` (s); whether the sweep is over."""
        if self.finished:
            return True
        self.t_now = now
        if self.t0 is not None and now - self.t0 >= self.plan.duration + self.tail:
            self.finished = True
            return True
        last = round((now + self.ahead) / self.period)
        first = last if self._next is None else self._next
        if last - first + 1 < self.batch and self._next is not None:
            return False                    # the torques sent still reach far enough ahead
        if self.t0 is None:
            self._first = first
            self.t0 = first * self.period + self.lead
        for j in range(first, last + 1):     # (stamps in whole ns, times from the first period: exact)
            u = self.plan.torque((j - self._first) * self.period - self.lead)
            self.publish(j * self._period_ns, u)
            self.samples += 1
            self.peak = max(self.peak, abs(u))
        self._next = max(first, last + 1)
        return False

    def progress(self) -> float:
        """Seconds of the sweep done at the last call (negative before the first dwell, at most its end)."""
        if self.t0 is None or not math.isfinite(self.t_now):
            return -self.lead
        return min(self.t_now - self.t0, self.plan.duration + self.tail)
