"""The second-order output admittance of eq. 1 and its identification from a measured response.

    Y(s) = q(s) / tau_E(s) = 1 / (M s² + D s + Kd),    wn = sqrt(Kd / M),    zeta = D / (2 sqrt(Kd M))

**Sampling.** Recorded data are samples, and the way they were taken shapes the measured response:

* a plant that holds each input sample for ``hold`` seconds (a simulated joint applying the published
  torque with a zero-order hold) sees the sinusoid's fundamental scaled by ``sinc(w hold / 2)`` and
  delayed by ``hold / 2``;
* any further pure delay from the recorded input to the recorded output (transport, a filter) is
  ``e^(-j w T)``.

So ``Y_measured = Y sinc(w hold / 2) e^(-j w delay)`` with ``delay`` the *total* delay (by default
``hold / 2``). :class:`Sampling` divides it out before the fit.

**Fit.** ``1 / Y(j w) = Kd - M w² + j D w`` is linear in (Kd, M, D): weighted linear least squares on
the real and imaginary parts, each frequency weighted by ``sqrt(quality) / |1 / Y|`` so every point
counts by its relative error. Parameter standard deviations come from the residual and the normal
matrix.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from scipy import signal

from rdja_control.rdja.admittance import second_order_admittance
from rdja_description.rdja.dynamics import discretize

__all__ = ["IdentificationError", "Sampling", "SecondOrder", "SecondOrderFit", "fit_second_order"]

Vec = npt.NDArray[np.float64]
CVec = npt.NDArray[np.complex128]


class IdentificationError(ValueError):
    """A response from which no physical second-order admittance can be identified."""


def _positive(name: str, value: float) -> float:
    x = float(value)
    if not (math.isfinite(x) and x > 0.0):
        raise ValueError(f"{name} must be finite and > 0, got {value}")
    return x


@dataclass(frozen=True)
class SecondOrder:
    """Y(s) = 1 / (M s² + D s + K): M in kg m^2, D in N m s/rad, K in N m/rad (eq. 1)."""

    M: float
    D: float
    K: float

    def __post_init__(self) -> None:
        _positive("M", self.M)
        _positive("K", self.K)
        if not (math.isfinite(self.D) and self.D >= 0.0):
            raise ValueError(f"D must be finite and >= 0, got {self.D}")

    @classmethod
    def from_targets(cls, Kd: float, zeta: float, M: float) -> SecondOrder:
        """The admittance of stiffness Kd, damping ratio zeta and inertia M: D = 2 zeta sqrt(Kd M)."""
        Kd, M = _positive("Kd", Kd), _positive("M", M)
        if not (math.isfinite(zeta) and zeta >= 0.0):
            raise ValueError(f"zeta must be finite and >= 0, got {zeta}")
        return cls(M=M, D=2.0 * zeta * math.sqrt(Kd * M), K=Kd)

    @property
    def wn(self) -> float:
        """Natural frequency sqrt(K / M), rad/s."""
        return math.sqrt(self.K / self.M)

    @property
    def zeta(self) -> float:
        """Damping ratio D / (2 sqrt(K M))."""
        return self.D / (2.0 * math.sqrt(self.K * self.M))

    def response(self, w: npt.ArrayLike) -> CVec:
        """Y(j w), rad/(N m), at the frequencies w (rad/s)."""
        return second_order_admittance(self.M, self.D, self.K, 1j * np.asarray(w, dtype=float))

    def simulate(self, u: npt.ArrayLike, h: float) -> tuple[Vec, Vec]:
        """(q, q'): the exact response at t_k = k h, from rest, to the torques u_k each held over
        [t_k, t_k + h) (zero-order hold); q_k does not yet feel u_k."""
        uu = np.asarray(u, dtype=float)
        A = np.array([[0.0, 1.0], [-self.K / self.M, -self.D / self.M]])
        B = np.array([[0.0], [1.0 / self.M]])
        Phi, Gamma = discretize(A, B, h)
        out = []
        for C in (np.array([[1.0, 0.0]]), np.array([[0.0, 1.0]])):
            num, den = signal.ss2tf(Phi, Gamma, C, np.zeros((1, 1)))
            out.append(np.asarray(signal.lfilter(num[0], den, uu), dtype=float))
        return out[0], out[1]


@dataclass(frozen=True)
class Sampling:
    """How the data were taken: the input hold (s, 0 for a continuous input) and the total delay (s)."""

    hold: float
    delay: float

    def __post_init__(self) -> None:
        for name in ("hold", "delay"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f"{name} must be finite and >= 0 s, got {value}")

    @classmethod
    def zoh(cls, hold: float) -> Sampling:
        """A zero-order hold of ``hold`` seconds and no other delay: delay = hold / 2."""
        return cls(hold=hold, delay=0.5 * hold)

    def factor(self, w: npt.ArrayLike) -> CVec:
        """Y_measured / Y at the frequencies w (rad/s): sinc(w hold / 2) e^(-j w delay)."""
        wv = np.asarray(w, dtype=float)
        return np.asarray(np.sinc(wv * self.hold / (2.0 * math.pi)) * np.exp(-1j * wv * self.delay), dtype=complex)

    def correct(self, w: npt.ArrayLike, H: npt.ArrayLike) -> CVec:
        """The joint's own response from a measured one: H / factor(w)."""
        return np.asarray(np.asarray(H, dtype=complex) / self.factor(w), dtype=complex)


@dataclass(frozen=True)
class SecondOrderFit:
    """An identified admittance with its relative standard deviations and the relative residual."""

    model: SecondOrder
    rel_std: dict[str, float]   # "M", "D", "K": standard deviation / value
    residual: float             # weighted RMS misfit of 1/Y, relative

    @property
    def Kd(self) -> float:
        return self.model.K

    @property
    def M(self) -> float:
        return self.model.M

    @property
    def D(self) -> float:
        return self.model.D

    @property
    def zeta(self) -> float:
        return self.model.zeta

    @property
    def wn(self) -> float:
        return self.model.wn


def fit_second_order(w: npt.ArrayLike, Y: npt.ArrayLike, quality: npt.ArrayLike | None = None) -> SecondOrderFit:
    """Kd, M, D of 1 / (M s² + D s + Kd) from the response Y (rad/(N m), sampling already corrected) at w
    (rad/s), by weighted linear least squares on 1/Y (module docstring); ``quality`` in [0, 1] per point."""
    wv = np.asarray(w, dtype=float).reshape(-1)
    Yv = np.asarray(Y, dtype=complex).reshape(-1)
    q = np.ones_like(wv) if quality is None else np.asarray(quality, dtype=float).reshape(-1)
    if not (wv.shape == Yv.shape == q.shape):
        raise IdentificationError("frequencies, response and quality must have one length")
    ok = np.isfinite(wv) & (wv > 0.0) & np.isfinite(Yv) & (Yv != 0) & np.isfinite(q) & (q > 0.0)
    wv, Yv, q = wv[ok], Yv[ok], q[ok]
    if len(wv) < 3:
        raise IdentificationError(f"{len(wv)} usable frequencies; a second-order fit needs at least 3")
    Z = 1.0 / Yv
    weight = np.sqrt(q) / np.abs(Z)
    n = len(wv)
    A = np.zeros((2 * n, 3))  # unknowns (K, M, D)
    A[:n, 0] = 1.0
    A[:n, 1] = -wv**2
    A[n:, 2] = wv
    b = np.concatenate([Z.real, Z.imag])
    ww = np.concatenate([weight, weight])
    Aw, bw = A * ww[:, None], b * ww
    scale = np.linalg.norm(Aw, axis=0)
    if np.any(scale == 0.0):
        raise IdentificationError("the frequencies do not determine all of Kd, M, D")
    coef_s, *_ = np.linalg.lstsq(Aw / scale, bw, rcond=None)
    coef = coef_s / scale
    K, M, D = (float(c) for c in coef)
    r = bw - Aw @ coef
    dof = max(1, 2 * n - 3)
    sigma2 = float(r @ r) / dof
    try:
        cov = np.linalg.inv((Aw / scale).T @ (Aw / scale)) * sigma2 / np.outer(scale, scale)
        std = np.sqrt(np.maximum(np.diag(cov), 0.0))
    except np.linalg.LinAlgError:
        std = np.full(3, math.inf)
    if not (K > 0.0 and M > 0.0 and D >= 0.0):
        raise IdentificationError(
            f"the measured response is not a passive second-order admittance: the fit gives Kd = {K:.4g} "
            f"N m/rad, M = {M:.4g} kg m^2, D = {D:.4g} N m s/rad (frequencies {wv.min():.3g}..{wv.max():.3g} "
            "rad/s; the band must reach below and above the natural frequency)")
    residual = math.sqrt(float(r @ r) / (2 * n))
    return SecondOrderFit(model=SecondOrder(M=M, D=D, K=K),
                          rel_std={"K": float(std[0]) / K, "M": float(std[1]) / M,
                                   "D": float(std[2]) / D if D > 0.0 else math.inf},
                          residual=residual)
