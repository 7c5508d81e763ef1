"""Stepped-sine excitations: one frequency at a time, as the eq. 43 sweep drives the joint.

Dwell i holds ``a_i sin(w_i (t - t_i))`` for a settling time plus ``cycles`` periods, rounded up to a
whole number of periods, so each dwell starts and ends at zero torque and the signal is continuous.
:func:`rdja_control.rdja.sweep.sweep_excitation` gives the frequencies and amplitudes of eq. 43; these
dwells are what :func:`rdja_control.validation.frf.detect_dwells` finds again in a recording.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from rdja_control.validation.frf import Dwell

__all__ = ["SteppedSine", "stepped_sine"]

Vec = npt.NDArray[np.float64]


@dataclass(frozen=True)
class SteppedSine:
    """Samples u (N m) at t = k h (s) and the dwells they hold."""

    t: Vec
    u: Vec
    dwells: tuple[Dwell, ...]

    @property
    def duration(self) -> float:
        return float(self.t[-1] + (self.t[1] - self.t[0])) if len(self.t) > 1 else 0.0


def stepped_sine(w: npt.ArrayLike, amplitude: npt.ArrayLike, h: float, settle_time: float = 0.2,
                 cycles: int = 4, t_start: float = 0.0) -> SteppedSine:
    """The stepped sine over the frequencies w (rad/s) with the amplitudes (N m, one or one per
    frequency), sampled every h seconds from ``t_start``; each dwell lasts ``settle_time`` + ``cycles``
    periods, rounded up to whole periods."""
    wv = np.asarray(w, dtype=float).reshape(-1)
    av = np.broadcast_to(np.asarray(amplitude, dtype=float), wv.shape)
    if len(wv) == 0 or not (np.all(np.isfinite(wv)) and np.all(wv > 0.0) and np.all(np.isfinite(av))):
        raise ValueError("frequencies must be finite and > 0 rad/s, amplitudes finite")
    if not (math.isfinite(h) and h > 0.0) or np.any(wv * h > math.pi / 2.0):
        raise ValueError(f"sample period h = {h} s must be finite, > 0 and give >= 4 samples per period")
    if not (math.isfinite(settle_time) and settle_time >= 0.0) or cycles < 1:
        raise ValueError("settle_time must be finite and >= 0 s, cycles >= 1")
    ts: list[Vec] = []
    us: list[Vec] = []
    dwells: list[Dwell] = []
    t_i = float(t_start)
    k0 = 0
    for wi, ai in zip(wv, av, strict=True):
        period = 2.0 * math.pi / wi
        n_periods = cycles + math.ceil(settle_time / period)
        t_end = t_i + n_periods * period
        k1 = math.ceil((t_end - t_start) / h - 1e-9)
        t = t_start + h * np.arange(k0, k1)
        ts.append(t)
        us.append(ai * np.sin(wi * (t - t_i)))
        dwells.append(Dwell(w=float(wi), t_start=t_i, t_end=t_end))
        t_i, k0 = t_end, k1
    return SteppedSine(t=np.concatenate(ts), u=np.concatenate(us), dwells=tuple(dwells))
