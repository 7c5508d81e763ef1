"""The fit: the regression of :mod:`.regression` solved by weighted least squares, the Stribeck velocities by
variable projection, with confidence intervals and the checks that say which parameter the data do not
determine.

**The scale.** Every term of eq. 40-41 but the load's is linear in (M_A, K_r, G, D, F, c): scaled together by
any factor they give the same motion for the same reported torques. Without a known torque the fit can only
give ratios (K_r / g2, M_A / g1, ...). The known output load fixes the scale (``reference="load"``, the
default when the record has one: its rows' right-hand side Jᵀ E); without one a reference value must be
taken as known: ``"spring"`` (K_r of the nominal parameter set, or ``reference_value``: springs calibrated on
a spring tester, a force reference) or ``"gains"`` (g1 = g2 = 1: the torque constants of the data sheet). The
reference parameter is then not identified; the others are relative to it.

**Weights and intervals.** Each row is weighted by the reciprocal of its row type's error from the encoders'
quantisation (:func:`_weights`). Parameter covariances are sigma² (Aᵀ A)⁻¹ of the weighted rows with the
Stribeck velocities' own columns (dA / d log v_S) appended, inflated by the residuals' autocorrelation
(neighbouring windows share samples: their errors correlate, and the rows hold fewer independent errors
than they number). Intervals are ±1.96 standard deviations (95 %).

**Checks** (:class:`ExcitationError`, naming each parameter and why): a column with too few rows (no window
where its point slips, no load), a column the others explain almost wholly (its variance inflation factor,
and the scaled regressor's condition number), and a 95 % interval wider than ``PRECISION`` of the value (a
friction parameter's reaching zero, a Stribeck velocity's beyond a factor 2); a friction parameter determined
within ``IMPRECISE`` to ``PRECISION`` is a warning.
Dry-friction parameters that come out negative are physical nonsense from data that do not show them: the
column is dropped (the breakaway then equals the Coulomb level) and said so. ROS-free.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt
from scipy.optimize import minimize_scalar

from rdja_control.calibration.data import CalibrationData, DataError
from rdja_control.calibration.regression import COLUMNS, Regression, Windows
from rdja_description.rdja.model import RdjaModel

__all__ = ["IMPRECISE", "PRECISION", "REFERENCES", "ExcitationError", "FitOptions", "FitResult", "fit_record"]

Vec = npt.NDArray[np.float64]

REFERENCES = ("auto", "load", "spring", "gains")
#: Largest relative 95 % interval a parameter may have, by kind (beyond: the excitation is too poor for it; for
#: friction: its interval reaches zero, not even its presence is determined).
PRECISION = {"mechanism": 0.05, "friction": 1.0}
#: Relative 95 % interval of a friction parameter beyond which the result warns that it is imprecise.
IMPRECISE = 0.3
#: Fewest rows a column must appear in.
MIN_ROWS = 200
#: Largest variance inflation factor of a column (1 / (1 - R²) of it against the others).
MAX_VIF = 1e4
_NAMES = [c[0] for c in COLUMNS]
_KIND = {n: ("mechanism" if n in ("M_A11", "M_A12", "M_A22", "K_r", "g1", "g2") else
             "offset" if n in ("c1", "c2") else "friction") for n in _NAMES}
#: The Stribeck columns and their v_S index.
_STRIBECK = {"dF1": 0, "dF2": 1, "dFout": 2}
#: Search range of the Stribeck velocities (rad/s): at the motor shafts, at the output.
_VS_RANGE = ((0.3, 300.0), (0.3, 300.0), (0.003, 3.0))


class ExcitationError(ValueError):
    """The record does not determine some parameters; ``problems`` maps each to why."""

    def __init__(self, source: str, problems: dict[str, str]) -> None:
        self.problems = problems
        lines = "; ".join(f"{k}: {v}" for k, v in problems.items())
        super().__init__(f"{source}: the excitation is too poor for {', '.join(problems)}: {lines}")


@dataclass(frozen=True)
class FitOptions:
    """``reference``: what fixes the scale (module); ``reference_value``: its value (None: nominal);
    ``slip_counts``: the least interval travel of a slipping point, in encoder steps; ``check``: raise
    ExcitationError for poorly determined parameters (False: report them only); ``half_width``: the windows'
    half-width m, samples; ``stride``: samples from one window's centre to the next (1: a window at every
    sample, overlapping: where a point slips one way only over a few windows' length, as actuator 2 near its
    spring mode does for 10 ms of each half-period, every position of the window in that stretch counts;
    a stride of m gave motor 2's viscous friction by a few windows a half-period, at the positions the stride
    happened to fall on, 5-18 % off on two plants)."""

    reference: str = "auto"
    reference_value: float | None = None
    slip_counts: float = 2.5
    check: bool = True
    half_width: int = 4
    stride: int = 1

    def __post_init__(self) -> None:
        if self.reference not in REFERENCES:
            raise ValueError(f"reference must be one of {', '.join(REFERENCES)}, got {self.reference!r}")
        if self.reference_value is not None and not (math.isfinite(self.reference_value) and self.reference_value > 0):
            raise ValueError(f"the reference value must be finite and > 0, got {self.reference_value}")
        if not (math.isfinite(self.slip_counts) and self.slip_counts >= 1.0):
            raise ValueError(f"slip_counts must be >= 1, got {self.slip_counts}")
        if not (1 <= self.half_width <= 50 and 1 <= self.stride <= 2 * self.half_width):
            raise ValueError(f"half_width must be in [1, 50] samples and stride in [1, 2 half_width], got "
                             f"{self.half_width} and {self.stride}")


@dataclass(frozen=True)
class FitResult:
    """The linear parameters (``values``, ``std``: standard deviations, by :data:`COLUMNS` name; a dropped or
    reference parameter has std 0), the Stribeck velocities (rad/s, None where not identified) with their
    std in log, the covariance of (linear, log v_S), residuals, and what was decided on the way."""

    values: dict[str, float]
    std: dict[str, float]
    v_S: tuple[float | None, float | None, float | None]
    v_S_log_std: tuple[float, float, float]
    covariance: Vec
    order: tuple[str, ...]                 # the covariance's rows: free linear names, then log v_S present
    residual_rms: tuple[float, float]      # N m, row 1 and row 2
    residual_share: tuple[float, float]    # residual RMS / RMS of the rows' torque
    rows: tuple[int, int]
    reference: str
    reference_value: float | None
    resolution: tuple[float, float]        # rad, the encoders' step at the actuators (from the data)
    notes: tuple[str, ...] = ()
    problems: dict[str, str] = field(default_factory=dict)
    warnings: dict[str, str] = field(default_factory=dict)     # parameters determined, imprecisely
    inflation: tuple[float, float] = (1.0, 1.0)
    condition: float = 0.0


def _resolution(q: Vec) -> tuple[float, float]:
    """The encoder's step at each actuator, rad: the smallest position change that occurs often."""
    out = []
    for i in range(2):
        d = np.abs(np.diff(q[:, i]))
        d = d[d > 0.0]
        if len(d) == 0:
            raise DataError(f"actuator{i + 1} never moves in the record")
        step = float(np.percentile(d, 1))
        # the steps are whole multiples of the resolution: refine as the mean of the changes near the smallest
        near = d[d < 1.5 * step]
        out.append(float(np.mean(near)) if len(near) else step)
    return out[0], out[1]


def _weights(model: RdjaModel, res: tuple[float, float], period: float, m: int) -> tuple[float, float]:
    """Each row type's weight: the reciprocal of its a-priori error, the encoders' quantisation through the
    window's acceleration term, M_Aii x step / sqrt(12) x sqrt(6) / (m T)² (N m; nominal M_A). Not from the
    fit's own residuals: a row type that the data determine only up to its scale (actuator 1 without a load,
    whose equation has no spring) would fit its zero solution, its residual vanish and its weight grow
    without bound."""
    factor = math.sqrt(6.0 / 12.0) / (m * period) ** 2
    return (1.0 / (float(model.M_A[0, 0]) * res[0] * factor), 1.0 / (float(model.M_A[1, 1]) * res[1] * factor))


def _autocorrelation_factor(r: Vec, lags: int = 4) -> float:
    """1 + 2 sum_k rho_k over the first ``lags`` lags of a residual series (at least 1)."""
    if len(r) < 10 * lags:
        return 1.0
    r = r - r.mean()
    var = float(r @ r)
    if var <= 0.0:
        return 1.0
    rho = [float(r[:-k] @ r[k:]) / var for k in range(1, lags + 1)]
    return max(1.0, 1.0 + 2.0 * sum(rho))


class _Problem:
    """One least-squares problem of the record: the regression, the reference and the free columns."""

    def __init__(self, reg: Regression, fixed: dict[str, float], weights: tuple[float, float]) -> None:
        self.reg = reg
        self.fixed = dict(fixed)
        self.free = [i for i, n in enumerate(_NAMES) if n not in self.fixed]
        self.weights = weights

    def weighted(self, v_S: tuple[float, float, float]) -> tuple[Vec, Vec, Vec, Vec]:
        A, b, dA = self.reg.matrix(v_S)
        for name, value in self.fixed.items():
            b = b - A[:, _NAMES.index(name)] * value
        n1 = self.reg.n1
        w = np.concatenate([np.full(n1, self.weights[0]), np.full(self.reg.n2, self.weights[1])])
        return A[:, self.free] * w[:, None], b * w, dA * w[:, None], w

    def solve(self, v_S: tuple[float, float, float]) -> tuple[Vec, float]:
        """The weighted least-squares solution (normal equations of the column-scaled rows: the scaled
        regressor is well conditioned, see FitResult.condition) and its residual sum of squares."""
        Aw, bw, _, _ = self.weighted(v_S)
        scale = np.sqrt(np.einsum("ij,ij->j", Aw, Aw))
        scale[scale == 0.0] = 1.0
        Z = Aw / scale
        G = Z.T @ Z
        try:
            x = np.linalg.solve(G, Z.T @ bw)
        except np.linalg.LinAlgError:
            x, *_ = np.linalg.lstsq(Z, bw, rcond=None)
        r = bw - Z @ x
        return x / scale, float(r @ r)


def _search_v_S(problem: _Problem, start: list[float]) -> list[float]:
    """Variable projection: each Stribeck velocity in turn by a bounded search in log, twice round."""
    v = list(start)
    for _ in range(2):
        for i in range(3):
            lo, hi = _VS_RANGE[i]

            def cost(x: float, i: int = i) -> float:
                trial = list(v)
                trial[i] = math.exp(x)
                return problem.solve((trial[0], trial[1], trial[2]))[1]

            res = minimize_scalar(cost, bounds=(math.log(lo), math.log(hi)), method="bounded",
                                  options={"xatol": 1e-3})
            v[i] = math.exp(float(res.x))
    return v


def fit_record(data: CalibrationData, model: RdjaModel, options: FitOptions | None = None) -> FitResult:
    """Identify the joint of ``data``; ``model`` the nominal joint (J, N, the spring geometry, the reference
    values). Raises DataError (unusable data) or ExcitationError (see the module)."""
    opts = options or FitOptions()
    res = _resolution(data.q_A)
    T = data.period
    J1, J2 = model.J1, model.J2
    slip = (opts.slip_counts * res[0] / T, opts.slip_counts * res[1] / T,
            opts.slip_counts * (J1 * res[0] + J2 * res[1]) / T)
    windows = Windows.of(data, model, slip, opts.half_width, opts.stride)
    reg = Regression(windows, model)
    if reg.n1 < MIN_ROWS or reg.n2 < MIN_ROWS:
        raise ExcitationError(data.source, {
            name: f"{n} windows where its actuator and the output slip (at least {MIN_ROWS} are needed)"
            for name, n in (("actuator1", reg.n1), ("actuator2", reg.n2)) if n < MIN_ROWS})
    reference = opts.reference
    used = np.concatenate([windows.E[reg.index1], windows.E[reg.index2]])
    load_rms = float(np.sqrt(np.mean(used**2)))
    if reference == "auto":
        reference = "load" if data.has_load and load_rms > 0.0 else "spring"
    notes: list[str] = []
    fixed: dict[str, float] = {}
    ref_value: float | None = None
    if reference == "load":
        if not data.has_load:
            raise ExcitationError(data.source, {"scale": "no known output load in the record (--reference spring "
                                                "or gains takes a known value instead)"})
        if load_rms <= 0.0:
            raise ExcitationError(data.source, {"scale": "the known output load is zero in every window the fit "
                                                "can use (where the joint slips and the drives follow the "
                                                "commands); --reference spring or gains takes a known value"})
        notes.append(f"scale from the known output load {data.load_source} (RMS {load_rms:.3g} N m)")
    elif reference == "spring":
        ref_value = opts.reference_value if opts.reference_value is not None else float(model.K_r)
        fixed["K_r"] = ref_value
        notes.append(f"scale from the spring: K_r = {ref_value:g} N m/rad taken as known (not identified)")
    else:
        ref_value = opts.reference_value if opts.reference_value is not None else 1.0
        fixed["g1"] = fixed["g2"] = ref_value
        notes.append(f"scale from the torque constants: g1 = g2 = {ref_value:g} taken as known (not identified)")
    problem = _Problem(reg, fixed, _weights(model, res, T, opts.half_width))
    v_S = _search_v_S(problem, [10.0, 10.0, 0.05])
    # dry friction that comes out negative: drop the column (no breakaway above Coulomb, or no dry friction)
    for _ in range(4):
        x, _ = problem.solve((v_S[0], v_S[1], v_S[2]))
        values = dict(zip([_NAMES[i] for i in problem.free], x.tolist(), strict=True))
        negative = [n for n in ("dF1", "dF2", "dFout", "F_C1", "F_C2", "F_Cout", "b1", "b2", "b_out")
                    if n in values and values[n] < 0.0]
        if not negative:
            break
        for n in negative:
            fixed[n] = 0.0
            notes.append(f"{n} came out negative ({values[n]:.3g}): taken as 0")
        problem = _Problem(reg, fixed, problem.weights)
        v_S = _search_v_S(problem, v_S)
    return _result(data, model, problem, v_S, reference, ref_value, res, notes, opts)


def _result(data: CalibrationData, model: RdjaModel, problem: _Problem, v_S: Sequence[float], reference: str,
            ref_value: float | None, res: tuple[float, float], notes: list[str], opts: FitOptions) -> FitResult:
    reg = problem.reg
    vs = (v_S[0], v_S[1], v_S[2])
    x, _ = problem.solve(vs)
    Aw, bw, dAw, w = problem.weighted(vs)
    free_names = [_NAMES[i] for i in problem.free]
    values = {n: float(problem.fixed.get(n, 0.0)) for n in _NAMES}
    values.update(dict(zip(free_names, x.tolist(), strict=True)))
    # the Stribeck velocities present: where the breakaway above Coulomb is in the fit
    stribeck = [(name, i) for name, i in _STRIBECK.items() if name in free_names]
    extra = np.column_stack([dAw[:, i] * values[name] for name, i in stribeck]) if stribeck else np.zeros((len(bw), 0))
    Jfull = np.hstack([Aw, extra])
    r = bw - Aw @ x
    n1 = reg.n1
    lags = max(3, -(-2 * opts.half_width // opts.stride))   # windows sharing samples: 2m / stride apart at most
    inflation = (_autocorrelation_factor(r[:n1], lags), _autocorrelation_factor(r[n1:], lags))
    dof = max(1, len(bw) - Jfull.shape[1])
    sigma2 = float(r @ r) / dof * max(inflation)
    scale = np.linalg.norm(Jfull, axis=0)
    scale[scale == 0.0] = 1.0
    Z = Jfull / scale
    ZtZ = Z.T @ Z
    try:
        inv = np.linalg.inv(ZtZ)
        cov = inv * sigma2 / np.outer(scale, scale)
        vif = np.diag(inv) * np.diag(ZtZ)
    except np.linalg.LinAlgError:
        cov = np.full((Jfull.shape[1], Jfull.shape[1]), math.inf)
        vif = np.full(Jfull.shape[1], math.inf)
    sv = np.linalg.svd(Z, compute_uv=False)
    condition = float(sv[0] / sv[-1]) if sv[-1] > 0.0 else math.inf
    std = {n: 0.0 for n in _NAMES}
    for k, n in enumerate(free_names):
        std[n] = float(math.sqrt(max(cov[k, k], 0.0)))
    vs_std = [0.0, 0.0, 0.0]
    v_out: list[float | None] = [None, None, None]
    for k, (_, i) in enumerate(stribeck):
        vs_std[i] = float(math.sqrt(max(cov[len(free_names) + k, len(free_names) + k], 0.0)))
        v_out[i] = float(v_S[i])
    order = (*free_names, *(f"log_v_S{i}" for _, i in stribeck))
    raw = (bw - Aw @ x) / w
    rms = (float(np.sqrt(np.mean(raw[:n1] ** 2))), float(np.sqrt(np.mean(raw[n1:] ** 2))))
    u = reg.windows.u
    torque_rms = (float(np.sqrt(np.mean(u[reg.index1, 0] ** 2))), float(np.sqrt(np.mean(u[reg.index2, 1] ** 2))))
    share = (rms[0] / max(torque_rms[0], 1e-12), rms[1] / max(torque_rms[1], 1e-12))
    problems = _problems(problem, Jfull, vif, condition, values, std, free_names, stribeck, vs_std)
    warnings = {n: f"imprecise: its 95 % interval is ±{100.0 * 1.96 * std[n] / abs(values[n]):.0f} % of the value"
                for n in free_names if _KIND[n] == "friction" and n not in problems and values[n] != 0.0
                and 1.96 * std[n] > IMPRECISE * abs(values[n])}
    result = FitResult(values=values, std=std, v_S=(v_out[0], v_out[1], v_out[2]),
                       v_S_log_std=(vs_std[0], vs_std[1], vs_std[2]), covariance=cov, order=order,
                       residual_rms=rms, residual_share=share, rows=(reg.n1, reg.n2), reference=reference,
                       reference_value=ref_value, resolution=res, notes=tuple(notes), problems=problems,
                       inflation=inflation, condition=condition, warnings=warnings)
    if problems and opts.check:
        raise ExcitationError(data.source, problems)
    return result


def _problems(problem: _Problem, Jfull: Vec, vif: Vec, condition: float, values: dict[str, float],
              std: dict[str, float], free: list[str], stribeck: list[tuple[str, int]],
              vs_std: list[float]) -> dict[str, str]:
    """Each parameter the record does not determine, and why (see the module)."""
    out: dict[str, str] = {}
    used = np.count_nonzero(Jfull, axis=0)
    for k, name in enumerate(free):
        kind = _KIND[name]
        if used[k] < MIN_ROWS:
            out[name] = f"its column is non-zero in {int(used[k])} rows (at least {MIN_ROWS} needed)"
            continue
        if vif[k] > MAX_VIF:
            out[name] = (f"its column is {100.0 * (1.0 - 1.0 / vif[k]):.3f} % explained by the others (variance "
                         f"inflation {vif[k]:.3g}; condition number of the scaled regressor {condition:.3g})")
            continue
        if kind in PRECISION and values[name] != 0.0:
            rel = 1.96 * std[name] / abs(values[name])
            if rel > PRECISION[kind]:
                out[name] = (f"its 95 % interval is ±{100.0 * rel:.1f} % of the value (at most "
                             f"{100.0 * PRECISION[kind]:.0f} % for a {kind} parameter; variance inflation "
                             f"{vif[k]:.3g})")
    for name, i in stribeck:
        if 1.96 * vs_std[i] > math.log(2.0) and name not in out:
            out[f"v_S of {('motor1', 'motor2', 'output')[i]}"] = (
                f"its 95 % interval is a factor {math.exp(1.96 * vs_std[i]):.3g} either way")
    return out
