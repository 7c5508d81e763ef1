"""The measured frequency response output/input of recorded time series (here q / tau_E, rad/(N m)).

Two estimators, chosen by the excitation found in the input (:func:`estimate_frf`):

* **stepped sine**: the input dwells on one frequency at a time (the eq. 43 sweep, or any list of
  frequencies). Dwells are found from the input's upward zero crossings (noise chattering across zero
  merged away): a run of at least ``min_cycles`` periods that agree within ``tol``. A slow chirp reads
  as a string of short dwells and is analysed as one, which holds because input and output share each
  run's frequency. After a settling time the input and the output are
  each fitted, on their own time stamps, by least squares with ``a cos(w t) + b sin(w t) + c0 + c1 t``
  over a whole number of periods; the frequency is refined on the input first. The response is the
  ratio of the two phasors, its quality the product of the fractions of (detrended) variance the two
  sinusoids explain.
* **H1** for broadband input (noise, chirps): both series are interpolated on the output's median
  sample period, ``H1 = S_uy / S_uu`` and the coherence ``|S_uy|^2 / (S_uu S_yy)`` from Welch averages
  (Hann window, 50 % overlap); bins with coherence below ``min_coherence`` or little input power are
  dropped and the rest averaged in logarithmic bands.

A phasor P means the sinusoid ``Re(P e^(j w t))``. Nothing here corrects for sampling or delay: that is
:mod:`.identify`'s job, which knows how the data were taken.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from scipy import signal
from scipy.optimize import minimize_scalar

__all__ = [
    "Dwell",
    "Frf",
    "FrfError",
    "detect_dwells",
    "estimate_frf",
    "h1_frf",
    "sine_phasor",
    "stepped_sine_frf",
]

Vec = npt.NDArray[np.float64]
CVec = npt.NDArray[np.complex128]

METHODS = ("auto", "sine", "h1")


class FrfError(ValueError):
    """Time series from which no frequency response can be estimated, with the reason."""


@dataclass(frozen=True)
class Dwell:
    """One frequency of a stepped sine: w in rad/s, held from t_start to t_end (s)."""

    w: float
    t_start: float
    t_end: float


@dataclass(frozen=True)
class Frf:
    """A measured frequency response at the frequencies w (rad/s), in the order of w."""

    method: str               # "stepped_sine" or "h1"
    w: Vec
    H: CVec                   # output phasor / input phasor
    coherence: Vec            # 0..1 quality of each point
    dwells: tuple[Dwell, ...]  # the dwells found (stepped sine)
    notes: tuple[str, ...]    # what was skipped and why


def _check_series(t: Vec, x: Vec, what: str) -> None:
    if t.ndim != 1 or x.shape != t.shape:
        raise FrfError(f"{what}: times and values must be 1-D arrays of one length")
    if len(t) < 8:
        raise FrfError(f"{what}: {len(t)} samples are too few for a frequency response")
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(x))):
        raise FrfError(f"{what}: NaN or infinite samples")
    if np.any(np.diff(t) < 0.0):
        raise FrfError(f"{what}: times must not decrease")


def sine_phasor(t: Vec, y: Vec, w: float) -> tuple[complex, float]:
    """(P, r2): least-squares y ~ Re(P e^(j w t)) + c0 + c1 t, and the fraction of the detrended
    variance of y that the sinusoid explains."""
    tm = t - 0.5 * (t[0] + t[-1])
    wt = w * t
    trend = np.column_stack([np.ones_like(tm), tm])
    A = np.column_stack([np.cos(wt), np.sin(wt), trend])
    coef, *_ = np.linalg.lstsq(A, y, rcond=None)
    resid = y - A @ coef
    tcoef, *_ = np.linalg.lstsq(trend, y, rcond=None)
    detrended = y - trend @ tcoef
    ss_trend = float(detrended @ detrended)
    r2 = 1.0 - float(resid @ resid) / ss_trend if ss_trend > 0.0 else 0.0
    return complex(coef[0], -coef[1]), max(0.0, min(1.0, r2))


def _residual(t: Vec, y: Vec, w: float) -> float:
    tm = t - 0.5 * (t[0] + t[-1])
    A = np.column_stack([np.cos(w * t), np.sin(w * t), np.ones_like(tm), tm])
    coef, *_ = np.linalg.lstsq(A, y, rcond=None)
    r = y - A @ coef
    return float(r @ r)


def _refine(t: Vec, u: Vec, w0: float, tol: float) -> float:
    """The frequency near w0 whose sinusoid fits u best (least residual)."""
    res = minimize_scalar(lambda w: _residual(t, u, float(w)),
                          bounds=(w0 * (1.0 - tol), w0 * (1.0 + tol)), method="bounded",
                          options={"xatol": w0 * 1e-7})
    return float(res.x)


def _crossings(t: Vec, x: Vec, chatter: float, reach: int = 8) -> tuple[Vec, npt.NDArray[np.bool_]]:
    """Zero-crossing times of x and whether each goes upward, with noise chatter removed.

    The half-cycles between raw sign changes are genuine when their peak reaches ``chatter`` times the
    smaller of the largest peaks within ``reach`` half-cycles on either side (so a change of amplitude
    between dwells is no chatter); the others are chatter. Between two genuine half-cycles of opposite
    sign lies one crossing, at the middle of the raw crossings there."""
    s = x >= 0.0
    k = np.flatnonzero(s[1:] != s[:-1])  # raw crossing between samples k and k + 1
    if len(k) < 3:
        return np.empty(0), np.empty(0, dtype=bool)
    x0, x1 = x[k], x[k + 1]
    step = np.where(x1 != x0, x1 - x0, 1.0)
    raw = t[k] + (t[k + 1] - t[k]) * np.where(x1 != x0, -x0 / step, 0.0)
    peaks = np.maximum.reduceat(np.abs(x[: k[-1] + 1]), k[:-1] + 1)  # half-cycle j: raw crossings j, j + 1
    m = len(peaks)
    padded = np.concatenate([np.zeros(reach), peaks, np.zeros(reach)])
    left = np.max([padded[reach - i: reach - i + m] for i in range(1, reach + 1)], axis=0)
    right = np.max([padded[reach + i: reach + i + m] for i in range(1, reach + 1)], axis=0)
    ref = np.where(left == 0.0, right, np.where(right == 0.0, left, np.minimum(left, right)))
    genuine = np.flatnonzero(peaks >= chatter * ref)
    positive = s[k[genuine] + 1]  # the sign of each genuine half-cycle
    flips = np.flatnonzero(positive[1:] != positive[:-1])
    a, b = genuine[flips] + 1, genuine[flips + 1]  # raw crossings a..b lie between the two half-cycles
    return 0.5 * (raw[a] + raw[b]), positive[flips + 1]


def detect_dwells(t: Vec, u: Vec, tol: float = 0.02, min_cycles: int = 3, chatter: float = 0.2) -> list[Dwell]:
    """The constant-frequency dwells of a stepped-sine input (see the module docstring)."""
    _check_series(t, u, "input")
    times, up = _crossings(t, u - float(np.median(u)), chatter)
    T = times[up]
    if len(T) < min_cycles + 1:
        return []
    P = np.diff(T)
    dwells: list[Dwell] = []
    a = 0
    total = float(P[0])
    lo = hi = float(P[0])
    for i in range(1, len(P) + 1):
        if i < len(P):
            p = float(P[i])
            mean = total / (i - a)
            if abs(p - mean) <= tol * mean and max(hi, p) <= (1.0 + 2.0 * tol) * min(lo, p):
                total += p
                lo, hi = min(lo, p), max(hi, p)
                continue
        cycles = i - a
        if cycles >= min_cycles:
            span = float(T[i] - T[a])
            dwells.append(Dwell(w=2.0 * math.pi * cycles / span, t_start=float(T[a]), t_end=float(T[i])))
        if i < len(P):
            a = i
            total = lo = hi = float(P[i])
    return dwells


def stepped_sine_frf(t_u: Vec, u: Vec, t_y: Vec, y: Vec, dwells: list[Dwell], settle_time: float,
                     settle_cycles: float = 1.0, min_fit_cycles: int = 2, tol: float = 0.02) -> Frf:
    """Phasor ratios y/u per dwell after ``max(settle_time, settle_cycles periods)`` of settling."""
    _check_series(t_u, u, "input")
    _check_series(t_y, y, "output")
    if not (math.isfinite(settle_time) and settle_time >= 0.0):
        raise FrfError(f"settling time must be finite and >= 0 s, got {settle_time}")
    ws: list[float] = []
    Hs: list[complex] = []
    cohs: list[float] = []
    notes: list[str] = []
    for d in dwells:
        period = 2.0 * math.pi / d.w
        start = d.t_start + max(settle_time, settle_cycles * period)
        cycles = math.floor((d.t_end - start) / period + 1e-9)
        if cycles < min_fit_cycles:
            notes.append(f"dwell at {d.w:.4g} rad/s skipped: {cycles} whole periods after settling "
                         f"({min_fit_cycles} needed)")
            continue
        a, b = d.t_end - cycles * period, d.t_end
        iu = (t_u >= a) & (t_u < b)
        iy = (t_y >= a) & (t_y < b)
        if iu.sum() < 4 * cycles or iy.sum() < 4 * cycles:
            notes.append(f"dwell at {d.w:.4g} rad/s skipped: fewer than 4 samples per period")
            continue
        w = _refine(t_u[iu], u[iu], d.w, tol)
        Pu, r2u = sine_phasor(t_u[iu], u[iu], w)
        Py, r2y = sine_phasor(t_y[iy], y[iy], w)
        if abs(Pu) == 0.0:
            notes.append(f"dwell at {d.w:.4g} rad/s skipped: no input at its frequency")
            continue
        ws.append(w)
        Hs.append(Py / Pu)
        cohs.append(r2u * r2y)
    order = np.argsort(ws)
    return Frf(method="stepped_sine", w=np.asarray(ws)[order], H=np.asarray(Hs, dtype=complex)[order],
               coherence=np.asarray(cohs)[order], dwells=tuple(dwells), notes=tuple(notes))


def h1_frf(t_u: Vec, u: Vec, t_y: Vec, y: Vec, min_coherence: float = 0.8, bands_per_decade: int = 10,
           min_power: float = 1e-4) -> Frf:
    """H1 = S_uy / S_uu with coherence from Welch averages, in logarithmic bands (module docstring)."""
    _check_series(t_u, u, "input")
    _check_series(t_y, y, "output")
    t0, t1 = max(t_u[0], t_y[0]), min(t_u[-1], t_y[-1])
    h = float(np.median(np.diff(t_y)))
    if not (h > 0.0) or t1 - t0 < 64 * h:
        raise FrfError("input and output overlap for too short a time for an H1 estimate")
    grid = np.arange(t0, t1, h)
    ug = np.interp(grid, t_u, u)
    yg = np.interp(grid, t_y, y)
    n = len(grid)
    nperseg = 2 ** int(math.log2(max(256, n // 8)))
    nperseg = min(nperseg, n)
    f, S_uu = signal.welch(ug, fs=1.0 / h, nperseg=nperseg, detrend="linear")
    _, S_yy = signal.welch(yg, fs=1.0 / h, nperseg=nperseg, detrend="linear")
    _, S_uy = signal.csd(ug, yg, fs=1.0 / h, nperseg=nperseg, detrend="linear")
    with np.errstate(divide="ignore", invalid="ignore"):
        H = S_uy / S_uu
        coh = np.abs(S_uy) ** 2 / (S_uu * S_yy)
    ok = (f > 0.0) & np.isfinite(H) & np.isfinite(coh) & (coh >= min_coherence) & (S_uu >= min_power * S_uu.max())
    notes = [] if np.any(ok) else [f"no frequency bin has coherence >= {min_coherence:g} and input power"]
    w = 2.0 * math.pi * f[ok]
    H, coh = H[ok], coh[ok]
    ws: list[float] = []
    Hs: list[complex] = []
    cohs: list[float] = []
    if len(w):
        lo = math.floor(math.log10(w[0]) * bands_per_decade)
        hi = math.ceil(math.log10(w[-1]) * bands_per_decade) + 1
        edges = 10.0 ** (np.arange(lo, hi + 1) / bands_per_decade)
        band = np.digitize(w, edges)
        for b in np.unique(band):
            sel = band == b
            c = coh[sel]
            ws.append(float(np.sum(c * w[sel]) / np.sum(c)))
            Hs.append(complex(np.sum(c * H[sel]) / np.sum(c)))
            cohs.append(float(np.mean(c)))
    return Frf(method="h1", w=np.asarray(ws), H=np.asarray(Hs, dtype=complex), coherence=np.asarray(cohs),
               dwells=(), notes=tuple(notes))


def estimate_frf(t_u: Vec, u: Vec, t_y: Vec, y: Vec, method: str = "auto", settle_time: float = 0.1,
                 min_coherence: float = 0.8) -> Frf:
    """The frequency response y/u: ``sine`` (stepped sine), ``h1``, or ``auto``: stepped sine when dwells
    cover at least half of the input's duration, H1 otherwise."""
    if method not in METHODS:
        raise FrfError(f"unknown method {method!r}: expected one of {', '.join(METHODS)}")
    _check_series(t_u, u, "input")
    dwells = detect_dwells(t_u, u) if method in ("auto", "sine") else []
    covered = sum(d.t_end - d.t_start for d in dwells)
    span = float(t_u[-1] - t_u[0])
    if method == "sine" or (method == "auto" and dwells and covered >= 0.5 * span):
        if not dwells:
            raise FrfError("the input holds no stepped-sine dwell (3 or more periods of one frequency)")
        return stepped_sine_frf(t_u, u, t_y, y, dwells, settle_time)
    return h1_frf(t_u, u, t_y, y, min_coherence=min_coherence)
