"""Reference signals of the calibration experiment: multisines and constant-speed sweeps, each with its rates.

A :class:`Signal` gives, at time t (s from its start), the value x and its first two derivatives (rad,
rad/s, rad/s^2 for a motion; N m and its rates for a torque), so that a tracking law can add the model's
feed-forward of the acceleration. Every signal is zero outside [0, duration] and continuous with its rate
at both ends (the phases of the experiment join without a jump). ROS-free.

* :class:`Multisine`: sum of sines on the lines k f0 of a band, Schroeder phases (a low crest factor),
  each line's amplitude the least of a position bound and an acceleration bound (rad, rad/s^2) at its
  frequency: flat in position below the corner omega = sqrt(a_max / x_max), flat in acceleration above it,
  scaled so that the peaks of x and x'' over the signal stay within the bounds. Two multisines on
  interleaved lines (``offset``) are orthogonal over a common period: what they drive is decorrelated.
* :class:`SpeedSweep`: back-and-forth travel at a list of constant speeds (a triangle in position with
  smooth turns): each speed holds long enough for a steady friction reading, the travel bounded.
* :class:`Sinusoid`: one frequency, with smooth onset and end (a raised-cosine envelope).
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

__all__ = ["Multisine", "Signal", "Sinusoid", "SpeedSweep", "Zero"]

Vec = npt.NDArray[np.float64]


class Signal(ABC):
    """x(t), x'(t), x''(t) over [0, duration], zero outside."""

    duration: float

    @abstractmethod
    def at(self, t: float) -> tuple[float, float, float]:
        """(x, x', x'') at ``t`` s from the start."""


@dataclass(frozen=True)
class Zero(Signal):
    """Nothing, for ``duration`` s."""

    duration: float = 0.0

    def at(self, t: float) -> tuple[float, float, float]:
        return 0.0, 0.0, 0.0


def _ramp(t: float, length: float) -> tuple[float, float, float]:
    """The smoothstep-like envelope e(t) = (1 - cos(pi t / length)) / 2 rising over ``length`` s, and its rates."""
    if t >= length:
        return 1.0, 0.0, 0.0
    if t <= 0.0:
        return 0.0, 0.0, 0.0
    w = math.pi / length
    return 0.5 * (1.0 - math.cos(w * t)), 0.5 * w * math.sin(w * t), 0.5 * w * w * math.cos(w * t)


def _enveloped(value: tuple[float, float, float], t: float, duration: float, fade: float
               ) -> tuple[float, float, float]:
    """value (x, x', x'') times the envelope rising over ``fade`` s after 0 and falling before ``duration``."""
    x, v, a = value
    e1, d1, dd1 = _ramp(t, fade)
    e2, d2, dd2 = _ramp(duration - t, fade)
    e, de, dde = e1 * e2, d1 * e2 - e1 * d2, dd1 * e2 - 2.0 * d1 * d2 + e1 * dd2
    return e * x, de * x + e * v, dde * x + 2.0 * de * v + e * a


@dataclass(frozen=True)
class Multisine(Signal):
    """Sines on lines k f0 (Hz) for f_low <= k f0 <= f_high, every ``step``-th line from ``offset``; peak |x|
    at most ``x_max`` and peak |x''| at most ``a_max`` (see the module); faded in and out over ``fade`` s."""

    duration: float
    f0: float
    f_low: float
    f_high: float
    x_max: float
    a_max: float
    step: int = 1
    offset: int = 0
    fade: float = 0.2
    lines: Vec = field(init=False, repr=False, compare=False)
    amplitudes: Vec = field(init=False, repr=False, compare=False)
    phases: Vec = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        for name in ("duration", "f0", "f_low", "f_high", "x_max", "a_max"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0.0):
                raise ValueError(f"multisine {name} must be finite and > 0, got {v}")
        first = math.ceil(self.f_low / self.f0 - 1e-9)
        last = math.floor(self.f_high / self.f0 + 1e-9)
        k = np.array([n for n in range(first, last + 1) if (n - first) % self.step == self.offset % self.step],
                     dtype=float)
        if len(k) == 0:
            raise ValueError(f"no line of {self.f0:g} Hz in {self.f_low:g}..{self.f_high:g} Hz")
        w = 2.0 * math.pi * self.f0 * k
        raw = np.minimum(self.x_max, self.a_max / w**2)
        n = len(k)
        phases = -math.pi * np.arange(n) * (np.arange(n) + 1) / n          # Schroeder: a low crest factor
        # the peaks over one period of the lowest line (the signal's period) set the scale
        t = np.arange(0.0, 1.0 / self.f0, 1e-4)
        s = np.sin(np.outer(t, w) + phases)
        x_peak = float(np.max(np.abs(s @ raw)))
        a_peak = float(np.max(np.abs(s @ (raw * w**2))))
        scale = min(self.x_max / x_peak, self.a_max / a_peak)
        object.__setattr__(self, "lines", w)
        object.__setattr__(self, "amplitudes", raw * scale)
        object.__setattr__(self, "phases", phases)

    def at(self, t: float) -> tuple[float, float, float]:
        if not 0.0 <= t <= self.duration:
            return 0.0, 0.0, 0.0
        arg = self.lines * t + self.phases
        s, c = np.sin(arg), np.cos(arg)
        a, w = self.amplitudes, self.lines
        raw = (float(a @ s), float((a * w) @ c), float(-(a * w * w) @ s))
        return _enveloped(raw, t, self.duration, self.fade)


@dataclass(frozen=True)
class Sinusoid(Signal):
    """x = amplitude sin(w t), faded in and out over ``fade`` s."""

    duration: float
    w: float
    amplitude: float
    fade: float = 0.3

    def at(self, t: float) -> tuple[float, float, float]:
        if not 0.0 <= t <= self.duration:
            return 0.0, 0.0, 0.0
        A, w = self.amplitude, self.w
        raw = (A * math.sin(w * t), A * w * math.cos(w * t), -A * w * w * math.sin(w * t))
        return _enveloped(raw, t, self.duration, self.fade)


@dataclass(frozen=True)
class SpeedSweep(Signal):
    """Travel out and back at each of ``speeds`` (rad/s), ``hold`` s at each speed each way (at most ``travel``
    rad out), turning with acceleration ``accel`` (rad/s^2); starts and ends at rest at 0."""

    speeds: Sequence[float]
    hold: float
    travel: float
    accel: float
    legs: tuple[tuple[float, float, float, float], ...] = field(init=False, repr=False, compare=False)
    duration: float = field(init=False)

    def __post_init__(self) -> None:
        if not self.speeds or any(not (math.isfinite(v) and v > 0.0) for v in self.speeds):
            raise ValueError(f"speeds must be finite and > 0 rad/s, got {list(self.speeds)}")
        for name in ("hold", "travel", "accel"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0.0):
                raise ValueError(f"speed sweep {name} must be finite and > 0, got {v}")
        legs = []      # (t0, v, t_ramp, t_cruise): accelerate to v, cruise, decelerate to rest
        t = 0.0
        for v in self.speeds:
            t_ramp = v / self.accel
            cruise = max(0.0, min(self.hold, self.travel / v - t_ramp))
            for sign in (1.0, -1.0):       # out, and back the same distance
                legs.append((t, sign * v, t_ramp, cruise))
                t += 2.0 * t_ramp + cruise
        object.__setattr__(self, "legs", tuple(legs))
        object.__setattr__(self, "duration", t)

    def at(self, t: float) -> tuple[float, float, float]:
        if not 0.0 <= t <= self.duration:
            return 0.0, 0.0, 0.0
        x = 0.0
        for t0, v, tr, tc in self.legs:
            length = 2.0 * tr + tc
            a = v / tr
            if t >= t0 + length:
                x += v * (tr + tc)                 # the whole leg's travel
                continue
            u = t - t0
            if u < tr:
                return x + 0.5 * a * u * u, a * u, a
            if u < tr + tc:
                return x + 0.5 * a * tr * tr + v * (u - tr), v, 0.0
            r = u - tr - tc
            return x + 0.5 * a * tr * tr + v * tc + v * r - 0.5 * a * r * r, v - a * r, -a
        return x, 0.0, 0.0
