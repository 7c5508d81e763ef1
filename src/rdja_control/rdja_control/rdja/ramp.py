"""Bumpless gain changes of the impedance controller: targets move to new values along a smoothstep.

A live change of Kd, zeta or zeta1 does not switch the gains: they travel from where they are to the new
targets over ``duration`` seconds of message time (the stamps of the samples the controller steps on, so
a replayed stream ramps identically). The path is the smoothstep s(u) = 3u² - 2u³ of u = (t - t0) /
duration, whose slope is zero at both ends and at most 1.5 / duration in the middle: with the state held,
each control step changes the commanded torque by at most 1.5 h / duration of the step that switching
would give (h the sample interval).

:class:`GainSchedule` is the impedance step's part that owns the gains: the targets asked for last, where
the gains are now, the ramp between them and the law whose gains it sets (eq. 29-30, 50).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

from rdja_control.rdja.impedance import ImpedanceGains, ImpedanceLaw
from rdja_description.rdja.model import RdjaModel

__all__ = ["GainRamp", "GainSchedule", "GainTargets", "Retarget", "smoothstep"]

#: Largest slope of :func:`smoothstep`, ds/du at u = 1/2.
SMOOTHSTEP_MAX_SLOPE = 1.5


def smoothstep(u: float) -> float:
    """3u² - 2u³ on [0, 1], clamped outside."""
    if u <= 0.0:
        return 0.0
    if u >= 1.0:
        return 1.0
    return u * u * (3.0 - 2.0 * u)


@dataclass(frozen=True)
class GainTargets:
    """What a user sets: output stiffness Kd (N m/rad) and damping ratios zeta, zeta1."""

    Kd: float
    zeta: float
    zeta1: float

    def towards(self, other: GainTargets, s: float) -> GainTargets:
        """The point s in [0, 1] of the straight path from self to other."""
        return GainTargets(Kd=self.Kd + s * (other.Kd - self.Kd),
                           zeta=self.zeta + s * (other.zeta - self.zeta),
                           zeta1=self.zeta1 + s * (other.zeta1 - self.zeta1))


@dataclass(frozen=True)
class GainRamp:
    """A ramp from ``start`` to ``end`` over ``duration`` s, anchored at the first sample time t0 after it began."""

    start: GainTargets
    end: GainTargets
    duration: float
    t0: float | None = None

    def __post_init__(self) -> None:
        if not (math.isfinite(self.duration) and self.duration > 0.0):
            raise ValueError(f"ramp duration must be finite and > 0 s, got {self.duration}")

    def anchored(self, t: float) -> GainRamp:
        """The ramp with t0 = t if it has not started yet."""
        return self if self.t0 is not None else replace(self, t0=t)

    def progress(self, t: float) -> float:
        """u = (t - t0) / duration clamped to [0, 1] (0 before the ramp is anchored)."""
        if self.t0 is None:
            return 0.0
        u = (t - self.t0) / self.duration
        return 1.0 if u >= 1.0 - 1e-9 else max(0.0, u)   # the last sample ends it despite rounding

    def value(self, t: float) -> GainTargets:
        """The targets at message time t."""
        return self.start.towards(self.end, smoothstep(self.progress(t)))

    def done(self, t: float) -> bool:
        return self.progress(t) >= 1.0


@dataclass(frozen=True)
class Retarget:
    """A live gain change: ramp to ``targets`` over ``ramp_time`` s of message time."""

    targets: GainTargets
    ramp_time: float


class GainSchedule:
    """The gains of an impedance step: a :meth:`retarget` is an immutable :class:`Retarget` the next sample
    turns into a :class:`GainRamp` from wherever the gains are then, and each sample moves the law's gains
    along it (:meth:`advance`). ``M_d``, ``M1d``: the desired inertias, kg m^2 (None: eq. 30's defaults);
    ``law``: the law to drive (default: eq. 42's at the targets' gains, with springs if the model has them)."""

    def __init__(self, model: RdjaModel, targets: GainTargets, ramp_time: float, M_d: float | None = None,
                 M1d: float | None = None, law: ImpedanceLaw | None = None) -> None:
        self.model = model
        self.M_d, self.M1d = M_d, M1d
        self.law = law if law is not None else ImpedanceLaw(model, self.gains_for(targets), springs=model.K_r > 0.0)
        self.ramp_time = float(ramp_time)
        self.targets = targets          # what was asked for last
        self.current = targets          # where the gains are now
        self.ramp: GainRamp | None = None
        self._request: Retarget | None = None
        self._taken: Retarget | None = None

    def gains_for(self, t: GainTargets) -> ImpedanceGains:
        """The gains of targets t (eq. 29-30, 50); raises ValueError when they are not admissible."""
        return ImpedanceGains.from_targets(self.model, t.Kd, t.zeta, t.zeta1, M_d=self.M_d, M1d=self.M1d)

    def retarget(self, targets: GainTargets, ramp_time: float | None = None) -> None:
        """Ramp the gains to ``targets`` from the next sample on (checked here: ValueError, nothing changes)."""
        self.gains_for(targets)
        request = Retarget(targets, self.ramp_time if ramp_time is None else float(ramp_time))
        GainRamp(start=targets, end=targets, duration=request.ramp_time)   # checks the duration
        self.targets = targets
        self._request = request

    @property
    def ramping(self) -> bool:
        return self.ramp is not None or (self._request is not None and self._request is not self._taken)

    def settle(self) -> None:
        """The ramp (or a pending request) taken at once: the gains at their targets."""
        if self.ramping:
            self._taken = self._request
            self.current, self.ramp = self.targets, None
            self.law.set_gains(self.gains_for(self.current))

    def advance(self, t: float) -> None:
        """The gains at the sample at message time t s (a pending request starts its ramp here)."""
        request = self._request
        if request is not None and request is not self._taken:
            self._taken = request
            # from where the gains are now (mid-ramp included) to the new targets, anchored at this sample
            self.ramp = GainRamp(start=self.current, end=request.targets, duration=request.ramp_time)
        if self.ramp is None:
            return
        self.ramp = self.ramp.anchored(t)
        self.current = self.ramp.value(t)
        self.law.set_gains(self.gains_for(self.current))
        if self.ramp.done(t):
            self.current = self.ramp.end
            self.ramp = None
