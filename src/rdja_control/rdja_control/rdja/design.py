"""The design problem of section IV: choose alpha, N1, N2 for the highest bandwidth that stays feasible.

Objective. The output admittance has the natural frequency w_n = sqrt(Kd / M) (eq. 1, M_d = M); the design
maximises w_n at Kd_max, sqrt(Kd_max / M), the bandwidth the paper seeks. Since Kd is a target, not a design
parameter, this is the same as minimising the output inertia M (eq. 15); w_n at Kd_min moves alike.

Constraints. Under the external-torque sweep of eq. 43 at Kd_min (where the motors work hardest), with
zeta = zeta1 from the parameter set and M1d = M~1 (eq. 29-30; ``m1d="M1"`` uses M_A1 / J1² as the paper's
figures do), every limit of eq. 44-47 must hold (:mod:`rdja_control.rdja.sweep`).

Candidates. For each (alpha, N1, N2) the actuator inertias follow the parameter set's motor + gearhead model
(:meth:`~rdja_description.params.MotorModel.reflected_inertia`) on the bench pulleys (M_A0i, M_J0, M_I0 and
J_I = alpha (1 - alpha) (r1 + r2) beta of eq. 32-33), and the springs are sized for the design rule
K2 = K1d_max = 2 Kd_max (eq. 48-49), i.e. K_r = K2 J2² (eq. 39); their stroke L_s / (2 R_k) stays.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace
from typing import Literal

import numpy as np
import numpy.typing as npt

from rdja_control.rdja.admittance import second_order_admittance
from rdja_control.rdja.impedance import ImpedanceGains
from rdja_control.rdja.sweep import (
    PEAK_KEYS,
    SweepLimits,
    SweepPeaks,
    SweepResult,
    run_sweep,
    sweep_excitation,
    sweep_peaks,
)
from rdja_description.params import RdjaParams, SpringPack
from rdja_description.rdja.model import RdjaModel

__all__ = [
    "DesignEvaluation",
    "DesignGrid",
    "DesignSearch",
    "M1dRule",
    "design_params",
    "design_springs",
    "evaluate_candidates",
    "evaluate_design",
    "search_designs",
]

Vec = npt.NDArray[np.float64]
BoolArr = npt.NDArray[np.bool_]

#: Desired actuator-1 inertia: "tilde" M~1 of eq. 29-30 (the controller's default), "M1" = M_A1 / J1².
M1dRule = Literal["tilde", "M1"]


def design_springs(params: RdjaParams, alpha: float) -> SpringPack:
    """The parameter set's spring pack with its rate K resized so that K2 = 2 Kd_max at this alpha.

    K2 = K_r / J2² = K1d_max = 2 Kd_max (eq. 48-49), K_r = count R_k² K (eq. 39); count, R_k and L_s stay.
    """
    if params.springs is None:
        raise ValueError(f"{params.source}: the parameter set has no spring pack to size (springs: null)")
    J2 = params.beta * float(alpha)
    if not (math.isfinite(J2) and J2 != 0.0):
        raise ValueError(f"alpha = {alpha} gives J2 = 0: no spring can act at the output")
    K_r = 2.0 * params.Kd_max * J2 * J2
    pack = params.springs
    return replace(pack, K=K_r / (pack.count * pack.R_k**2))


def design_params(params: RdjaParams, *, alpha: float | None = None, N1: float | None = None,
                  N2: float | None = None, springs: Literal["keep", "resize", "none"] = "keep") -> RdjaParams:
    """A parameter set with another design: springs kept as built, resized by eq. 48-49, or removed.

    Raises ParameterError (a ValueError) on an invalid design, such as alpha 0 or 1 (J~ singular), N < 1 or a
    non-finite value.
    """
    for name, value in (("alpha", alpha), ("N1", N1), ("N2", N2)):
        if value is not None and not math.isfinite(value):
            raise ValueError(f"{name} must be finite, got {value}")
    new = params.with_design(alpha=alpha, N1=N1, N2=N2)
    if springs == "resize":
        return new.with_design(springs=design_springs(new, new.alpha))
    if springs == "none":
        return new.with_design(springs=None)
    return new


def _gains(model: RdjaModel, Kd: float, m1d: M1dRule) -> ImpedanceGains:
    p = model.params
    return ImpedanceGains.from_targets(model, Kd, p.zeta, p.zeta1, M1d=model.M1 if m1d == "M1" else None)


@dataclass(frozen=True)
class DesignEvaluation:
    """One design: its inertias, natural frequencies over [Kd_min, Kd_max], and its sweep at ``Kd``."""

    params: RdjaParams
    model: RdjaModel
    m1d: M1dRule
    Kd: float                # N m/rad, stiffness of the sweep
    gains: ImpedanceGains    # at Kd
    K1d_min: float           # N m/rad, eq. 50 at Kd_min
    K1d_max: float           # N m/rad, eq. 50 at Kd_max
    wn_min: float            # rad/s, sqrt(Kd_min / M)
    wn_max: float            # rad/s, sqrt(Kd_max / M)
    wn1_min: float           # rad/s, sqrt(K1d_min / M1d)
    wn1_max: float           # rad/s, sqrt(K1d_max / M1d)
    sweep: SweepResult

    @property
    def feasible(self) -> bool:
        return self.sweep.feasible

    @property
    def peaks(self) -> SweepPeaks:
        return self.sweep.peaks


def evaluate_design(params: RdjaParams, *, Kd: float | None = None, m1d: M1dRule = "tilde") -> DesignEvaluation:
    """Evaluate the design of a parameter set: eq. 15-16, 29, 50 and the eq. 43 sweep at Kd (default Kd_min)."""
    model = RdjaModel.from_params(params)
    Kd = params.Kd_min if Kd is None else float(Kd)
    gains = _gains(model, Kd, m1d)
    g_min = _gains(model, params.Kd_min, m1d)
    g_max = _gains(model, params.Kd_max, m1d)
    return DesignEvaluation(
        params=params, model=model, m1d=m1d, Kd=Kd, gains=gains,
        K1d_min=g_min.K1d, K1d_max=g_max.K1d, wn_min=g_min.wn, wn_max=g_max.wn,
        wn1_min=g_min.wn1, wn1_max=g_max.wn1, sweep=run_sweep(model, gains))


def evaluate_candidates(params: RdjaParams, alpha: npt.ArrayLike, N1: npt.ArrayLike, N2: npt.ArrayLike, *,
                        Kd: float | None = None, springs: bool = True, m1d: M1dRule = "tilde"
                        ) -> dict[str, Vec]:
    """Output inertia, sweep peaks and feasibility of many designs at once (flat arrays of equal length).

    Returns arrays keyed "M" (eq. 15, kg m^2), "M1d", :data:`~rdja_control.rdja.sweep.PEAK_KEYS`,
    "utilization" (largest peak / limit) and "feasible" (1.0 or 0.0). Springs are sized by eq. 48-49.
    """
    a = np.asarray(alpha, dtype=float).reshape(-1)
    n1 = np.asarray(N1, dtype=float).reshape(-1)
    n2 = np.asarray(N2, dtype=float).reshape(-1)
    if not (a.shape == n1.shape == n2.shape):
        raise ValueError(f"alpha, N1, N2 must have equal lengths, got {a.size}, {n1.size}, {n2.size}")
    if not (np.all(np.isfinite(a)) and np.all((a != 0.0) & (a != 1.0))):
        raise ValueError("alpha must be finite and neither 0 nor 1 (J~ singular)")
    p = params
    if springs and p.springs is None:
        raise ValueError(f"{p.source}: the parameter set has no spring pack (springs: null); search without springs")
    Kd = p.Kd_min if Kd is None else float(Kd)
    K2 = 2.0 * p.Kd_max
    if not (math.isfinite(Kd) and 0.0 < Kd < K2):
        raise ValueError(f"Kd must be in (0, K2 = {K2:g}) N m/rad, got {Kd}")
    J1 = p.beta * (1.0 - a)
    J2 = p.beta * a
    JI = p.beta * a * (1.0 - a) * p.pulley_ratio_sum
    M_A1 = p.M_A01 + p.motor1.reflected_inertia(n1)
    M_A2 = p.M_A02 + p.motor2.reflected_inertia(n2)
    M11 = M_A1 + p.M_J0 * J1 * J1 + p.M_I0 * JI * JI
    M12 = p.M_J0 * J1 * J2 - p.M_I0 * JI * JI
    M22 = M_A2 + p.M_J0 * J2 * J2 + p.M_I0 * JI * JI
    det = M11 * M22 - M12 * M12
    M = det / (J1 * J1 * M22 - 2.0 * J1 * J2 * M12 + J2 * J2 * M11)          # (J M_A⁻¹ Jᵀ)⁻¹, eq. 15
    M1d = det / (J1 * J1 * M22) if m1d == "tilde" else M_A1 / (J1 * J1)      # eq. 29 or M_A1 / J1²
    K_r = K2 * J2 * J2 if springs else np.zeros_like(a)
    K1d = 1.0 / (1.0 / Kd - 1.0 / K2)
    D_d = 2.0 * p.zeta * np.sqrt(Kd * M)
    D1d = 2.0 * p.zeta1 * np.sqrt(K1d * M1d)
    w, amp = sweep_excitation(p.sweep)
    s = 1j * w
    def col(x: npt.ArrayLike) -> Vec:
        return np.asarray(x, dtype=float)[:, None]

    Y = second_order_admittance(col(M), col(D_d), Kd, s)
    Y1 = second_order_admittance(col(M1d), col(D1d), K1d, s)
    peaks = sweep_peaks(col(M11), col(M12), col(M22), col(J1), col(J2), col(K_r), n1, n2, Y, Y1, w, amp)
    model_limits = SweepLimits(tau_m_max=np.array([p.motor1.tau_max, p.motor2.tau_max]),
                               speed_m_max=np.array([p.motor1.speed_max, p.motor2.speed_max]),
                               power_max=np.array([p.motor1.power_max, p.motor2.power_max]),
                               stroke=p.springs.stroke if (springs and p.springs is not None) else math.inf)
    util = np.zeros_like(a)
    for key in PEAK_KEYS:
        util = np.maximum(util, peaks[key] / model_limits.of(key))
    out = {"M": M, "M1d": M1d, "utilization": util, "feasible": (util <= 1.0).astype(float)}
    out.update(peaks)
    return out


@dataclass(frozen=True)
class DesignGrid:
    """The candidates: every combination of the alpha, N1 and N2 values (alpha in (0, 1), N >= 1)."""

    alpha: Vec
    N1: Vec
    N2: Vec

    def __post_init__(self) -> None:
        for name in ("alpha", "N1", "N2"):
            v = np.asarray(getattr(self, name), dtype=float).reshape(-1)
            if v.size == 0 or not np.all(np.isfinite(v)):
                raise ValueError(f"grid {name} must be a non-empty array of finite values")
            object.__setattr__(self, name, v)
        if not np.all((self.alpha > 0.0) & (self.alpha < 1.0)):
            raise ValueError("grid alpha must lie in (0, 1): the pulley build has r1, r2 > 0 (eq. 33)")
        if not (np.all(self.N1 >= 1.0) and np.all(self.N2 >= 1.0)):
            raise ValueError("grid gear ratios must be >= 1")

    @classmethod
    def regular(cls, n_alpha: int = 100, n_N1: int = 100, n_N2: int = 100, *,
                alpha: tuple[float, float] = (0.05, 0.95), N1: tuple[float, float] = (5.0, 400.0),
                N2: tuple[float, float] = (1.0, 200.0)) -> DesignGrid:
        """alpha evenly spaced, gear ratios geometrically spaced (a ratio's effect is multiplicative)."""
        for name, n in (("n_alpha", n_alpha), ("n_N1", n_N1), ("n_N2", n_N2)):
            if n < 1:
                raise ValueError(f"{name} must be >= 1, got {n}")
        return cls(alpha=np.linspace(*alpha, n_alpha), N1=np.geomspace(*N1, n_N1), N2=np.geomspace(*N2, n_N2))

    @property
    def shape(self) -> tuple[int, int, int]:
        return (self.alpha.size, self.N1.size, self.N2.size)

    @property
    def size(self) -> int:
        return self.alpha.size * self.N1.size * self.N2.size


@dataclass(frozen=True)
class DesignSearch:
    """Outcome of :func:`search_designs`. Arrays are indexed [alpha, N1, N2] like the grid."""

    grid: DesignGrid
    Kd: float
    springs: bool
    m1d: M1dRule
    M: Vec                 # output inertia, kg m^2
    utilization: Vec       # largest peak / limit over the sweep
    feasible: BoolArr
    elapsed: float         # s, the vectorised evaluation
    best: DesignEvaluation | None   # the feasible candidate of least M, re-evaluated on its own
    reference: DesignEvaluation     # the parameter set's own design under the same rules

    @property
    def n_candidates(self) -> int:
        return self.grid.size

    @property
    def n_feasible(self) -> int:
        return int(np.count_nonzero(self.feasible))

    @property
    def wn_max_per_alpha(self) -> Vec:
        """The best w_n at Kd_max over N1, N2 for each alpha, rad/s (nan where nothing is feasible)."""
        p = self.reference.params
        M = np.where(self.feasible, self.M, np.inf).reshape(self.grid.alpha.size, -1).min(axis=1)
        with np.errstate(divide="ignore"):
            return np.where(np.isfinite(M), np.sqrt(p.Kd_max / M), np.nan)

    @property
    def improvement(self) -> float:
        """Relative gain in w_n at Kd_max of the best design over the reference design (0 if none)."""
        if self.best is None:
            return 0.0
        return self.best.wn_max / self.reference.wn_max - 1.0


def search_designs(params: RdjaParams, grid: DesignGrid | None = None, *, Kd: float | None = None,
                   springs: bool = True, m1d: M1dRule = "tilde", chunk: int = 16384) -> DesignSearch:
    """Evaluate every grid candidate under the sweep at Kd (default Kd_min); keep the feasible one of least M.

    The winner and the parameter set's own design are then evaluated on their own (:func:`evaluate_design`
    on :func:`design_params`), so their figures are those a single-design run reports.
    """
    grid = DesignGrid.regular() if grid is None else grid
    if chunk < 1:
        raise ValueError(f"chunk must be >= 1, got {chunk}")
    Kd = params.Kd_min if Kd is None else float(Kd)
    A, B, C = np.meshgrid(grid.alpha, grid.N1, grid.N2, indexing="ij")
    a, n1, n2 = A.reshape(-1), B.reshape(-1), C.reshape(-1)
    M = np.empty(a.size)
    util = np.empty(a.size)
    t0 = time.perf_counter()
    for i in range(0, a.size, chunk):
        sl = slice(i, i + chunk)
        r = evaluate_candidates(params, a[sl], n1[sl], n2[sl], Kd=Kd, springs=springs, m1d=m1d)
        M[sl] = r["M"]
        util[sl] = r["utilization"]
    elapsed = time.perf_counter() - t0
    feasible = util <= 1.0
    mode: Literal["resize", "none"] = "resize" if springs else "none"
    best = None
    if np.any(feasible):
        k = int(np.argmin(np.where(feasible, M, np.inf)))
        best = evaluate_design(design_params(params, alpha=float(a[k]), N1=float(n1[k]), N2=float(n2[k]),
                                             springs=mode), Kd=Kd, m1d=m1d)
    reference = evaluate_design(design_params(params, alpha=params.alpha, springs=mode), Kd=Kd, m1d=m1d)
    return DesignSearch(
        grid=grid, Kd=Kd, springs=springs, m1d=m1d, M=M.reshape(grid.shape), utilization=util.reshape(grid.shape),
        feasible=feasible.reshape(grid.shape), elapsed=elapsed, best=best, reference=reference)
