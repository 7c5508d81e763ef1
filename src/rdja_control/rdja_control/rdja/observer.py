"""External-torque observer and velocity filter of the RDJ-DA, sampled at the drives' SYNC period.

Generalised-momentum observer in q_A space. With the momentum p = M_A q_A' the equation of motion
(eq. 40-41) reads

    p' = tau_Am + tau_Ak + Jᵀ tau_E,    tau_Ak = [0, -K_r q_A2e]

and the residual r, driven by r' = K_O (p' - tau_Am - tau_Ak - r), follows Jᵀ tau_E through a first-order
low-pass of bandwidth K_O (rad/s) without differentiating the measured velocity. The external torque at
the output joint is the least-squares solution of Jᵀ tau_E = r: tau_E = J r / (J Jᵀ); the part of r that no
output torque explains (friction, model error) is kept as ``mismatch``.

Sampled form over each interval h = t_k - t_(k-1):

    d_k = (p_k - p_(k-1)) / h - mean(tau_Am) - (tau_Ak,(k-1) + tau_Ak,k) / 2     (interval mean of Jᵀ tau_E)
    r_k = a r_(k-1) + (1 - a) d_k,    a = exp(-K_O h)

The spring torque is averaged by the trapezoid rule. The motor torque of a cyclic-synchronous-torque drive
is held between SYNCs, and the effort reported at sample k is the torque it held over (t_(k-1), t_k]:
mean(tau_Am) = tau_Am,k (``held_effort=True``, the default). For a torque that varies continuously
(``held_effort=False``) it is the trapezoid (tau_Am,(k-1) + tau_Am,k) / 2. r_k is exact for a disturbance
constant over the interval. The pole a stays in (0, 1) for every bandwidth and period, so the observer is
stable at any K_O h (a forward-Euler observer diverges for K_O h > 2).

The velocity filter runs on the same model. The drives' velocity is often the position difference over the
last SYNC interval, the mean velocity over it: it lags the velocity at the sample by ``delay`` = h/2. With
the acceleration of the last interval from eq. 40-41, a = M_A⁻¹ (tau_Am + tau_Ak + Jᵀ tau_E), the measured
velocity is moved to the sample time, v_m + delay a, and the filter predicts with the model and corrects
towards that measurement with the gain of a first-order low-pass of cutoff f_c (Hz):

    v⁻_k = v_(k-1) + h a,    v_k = v⁻_k + (1 - exp(-2 pi f_c h)) (v_m + delay a - v⁻_k)

Measurement noise is filtered at f_c, while motion the model explains passes without the phase lag a plain
low-pass would add (which, with the delay of the drives, shifts the controlled natural frequency).

Everything here is a pure function of its inputs: a replayed stream of samples gives the same estimates
bit for bit. Two forms share one implementation of the equations above. The 1 kHz estimator keeps the
states as plain floats in :class:`ObserverTrack` and :class:`VelocityTrack`, updated in place by
:meth:`MomentumObserver.advance` and :meth:`VelocityFilter.advance` (no (2,) arrays, no new object per
sample); :meth:`MomentumObserver.start` / :meth:`~MomentumObserver.step` and their
:class:`VelocityFilter` counterparts take and return the small frozen dataclasses with (2,) arrays.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from rdja_description.fast import all_finite
from rdja_description.rdja.model import RdjaModel

__all__ = [
    "MomentumObserver",
    "ObserverSample",
    "ObserverState",
    "ObserverTrack",
    "VelocityFilter",
    "VelocityState",
    "VelocityTrack",
    "static_spring_zero",
]

Vec = npt.NDArray[np.float64]

_INF = math.inf


def _interval_error(h: float) -> ValueError:
    return ValueError(f"sample interval must be finite and > 0 s, got {h}")


def _check_values(t: float, q_A2e: float, v1: float, v2: float, u1: float, u2: float) -> None:
    """Raise ValueError unless the sample's values are all finite."""
    if not all_finite((t, q_A2e, v1, v2, u1, u2)):
        raise ValueError(f"observer sample holds a NaN or infinite value: {[t, q_A2e, v1, v2, u1, u2]}")


def _two(name: str, x: npt.ArrayLike) -> tuple[float, float]:
    v = np.asarray(x, dtype=float)
    if v.shape != (2,):
        raise ValueError(f"{name} must hold two values (actuator 1, actuator 2), got shape {v.shape}")
    return float(v[0]), float(v[1])


@dataclass(frozen=True)
class ObserverSample:
    """One sample of the actuators at time t (s).

    q_A2e: spring deflection from its zero, rad (eq. 39); q_A_dot: (2,) actuator velocities, rad/s;
    tau_Am: (2,) motor torques on the actuator side (tau_Am = N tau_m, eq. 35), N m.
    """

    t: float
    q_A2e: float
    q_A_dot: Vec
    tau_Am: Vec


@dataclass(frozen=True)
class ObserverState:
    """State of the momentum observer after a sample.

    p: (2,) momentum M_A q_A', kg m^2/s; tau_Am, tau_Ak: (2,) motor and spring torques of that sample, N m;
    r: (2,) residual,
    an estimate of Jᵀ tau_E; tau_E: external torque at the output, N m; mismatch: the component of r
    orthogonal to Jᵀ (what no output torque explains), N m.
    """

    t: float
    p: Vec
    tau_Am: Vec
    tau_Ak: Vec
    r: Vec
    tau_E: float
    mismatch: float


@dataclass(slots=True)
class ObserverTrack:
    """The momentum observer's state in plain floats, updated in place at every sample.

    The fields of :class:`ObserverState` per actuator (t s; p kg m^2/s; tau_Am, r, tau_E, mismatch N m);
    of tau_Ak = [0, -K_r q_A2e] only tau_Ak2 is kept. :meth:`MomentumObserver.advance` is its only writer.
    """

    t: float
    p1: float
    p2: float
    tau_Am1: float
    tau_Am2: float
    tau_Ak2: float
    r1: float
    r2: float
    tau_E: float
    mismatch: float
    _view: ObserverState | None = field(default=None, repr=False, compare=False)

    @classmethod
    def of(cls, state: ObserverState) -> ObserverTrack:
        """The track of a frozen state (tau_Ak1 is 0 in every state the observer makes)."""
        return cls(t=state.t, p1=float(state.p[0]), p2=float(state.p[1]), tau_Am1=float(state.tau_Am[0]),
                   tau_Am2=float(state.tau_Am[1]), tau_Ak2=float(state.tau_Ak[1]), r1=float(state.r[0]),
                   r2=float(state.r[1]), tau_E=state.tau_E, mismatch=state.mismatch)

    def state(self) -> ObserverState:
        """The frozen :class:`ObserverState` of the track (made once per sample, when asked for)."""
        if self._view is None:
            self._view = ObserverState(t=self.t, p=np.array((self.p1, self.p2)),
                                       tau_Am=np.array((self.tau_Am1, self.tau_Am2)),
                                       tau_Ak=np.array((0.0, self.tau_Ak2)), r=np.array((self.r1, self.r2)),
                                       tau_E=self.tau_E, mismatch=self.mismatch)
        return self._view


@dataclass(frozen=True, slots=True)
class MomentumObserver:
    """Generalised-momentum observer of tau_E for one RDJ-DA (eq. 40-41), bandwidth K_O in rad/s.

    ``held_effort``: the reported motor torque was held over the interval ending at its sample (see the
    module); False: it varies continuously and is averaged by the trapezoid rule.
    """

    model: RdjaModel
    bandwidth: float
    held_effort: bool = True
    # the model's constants as floats: M_A (row-major), J1, J2, J Jᵀ and K_r
    _M_A: tuple[float, float, float, float] = field(init=False, repr=False, compare=False)
    _J: tuple[float, float, float] = field(init=False, repr=False, compare=False)
    _K_r: float = field(init=False, repr=False, compare=False)
    # [h, exp(-K_O h)] of the last interval: a steady SYNC period costs no exp per sample
    _pole: list[float] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if not (math.isfinite(self.bandwidth) and self.bandwidth > 0.0):
            raise ValueError(f"observer bandwidth must be finite and > 0 rad/s, got {self.bandwidth}")
        M_A, J = self.model.M_A, self.model.J
        object.__setattr__(self, "_M_A", (float(M_A[0, 0]), float(M_A[0, 1]), float(M_A[1, 0]), float(M_A[1, 1])))
        object.__setattr__(self, "_J", (float(J[0]), float(J[1]), float(J @ J)))
        object.__setattr__(self, "_K_r", float(self.model.K_r))
        object.__setattr__(self, "_pole", [math.nan, math.nan])

    def spring_torque(self, sample: ObserverSample) -> Vec:
        """tau_Ak = [0, -K_r q_A2e], N m (eq. 39, 41)."""
        return np.array((0.0, -self._K_r * sample.q_A2e))

    # ------------------------------------------------------------------------------ scalar form

    def begin(self, t: float, q_A2e: float, v1: float, v2: float, u1: float, u2: float,
              tau_E: float = 0.0) -> ObserverTrack:
        """The track at a first sample (or after a gap), residual seeded with a known tau_E (N m, default 0).

        t s; q_A2e rad; v1, v2 the actuator velocities q_A' rad/s; u1, u2 the motor torques tau_Am N m.
        Raises ValueError on a non-finite value.
        """
        _check_values(t, q_A2e, v1, v2, u1, u2)
        if not math.isfinite(tau_E):
            raise ValueError(f"tau_E must be finite, got {tau_E}")
        m11, m12, m21, m22 = self._M_A
        J1, J2, _ = self._J
        tau_E = float(tau_E)
        return ObserverTrack(t=t, p1=m11 * v1 + m12 * v2, p2=m21 * v1 + m22 * v2, tau_Am1=u1, tau_Am2=u2,
                             tau_Ak2=-self._K_r * q_A2e, r1=J1 * tau_E, r2=J2 * tau_E, tau_E=tau_E, mismatch=0.0)

    def advance(self, track: ObserverTrack, t: float, q_A2e: float, v1: float, v2: float, u1: float,
                u2: float) -> None:
        """Step ``track`` in place to the next sample (arguments as :meth:`begin`; t later than track.t).

        Raises ValueError, leaving the track as it was, on a non-finite value or a non-positive interval.
        """
        _check_values(t, q_A2e, v1, v2, u1, u2)
        h = t - track.t
        if not 0.0 < h < _INF:
            raise _interval_error(h)
        m11, m12, m21, m22 = self._M_A
        p1 = m11 * v1 + m12 * v2                    # p = M_A q_A'
        p2 = m21 * v1 + m22 * v2
        tau_Ak2 = -self._K_r * q_A2e                # tau_Ak = [0, -K_r q_A2e] (eq. 39)
        if self.held_effort:
            mean1, mean2 = u1, u2
        else:
            mean1, mean2 = 0.5 * (track.tau_Am1 + u1), 0.5 * (track.tau_Am2 + u2)
        d1 = (p1 - track.p1) / h - mean1            # tau_Ak1 = 0 at both ends
        d2 = (p2 - track.p2) / h - mean2 - 0.5 * (track.tau_Ak2 + tau_Ak2)
        pole = self._pole
        if h != pole[0]:
            pole[0], pole[1] = h, math.exp(-self.bandwidth * h)
        a = pole[1]
        r1 = a * track.r1 + (1.0 - a) * d1
        r2 = a * track.r2 + (1.0 - a) * d2
        J1, J2, JJ = self._J
        tau_E = (J1 * r1 + J2 * r2) / JJ            # least squares of Jᵀ tau_E = r
        mismatch = math.hypot(r1 - J1 * tau_E, r2 - J2 * tau_E)
        track.t, track.p1, track.p2, track.tau_Am1, track.tau_Am2 = t, p1, p2, u1, u2
        track.tau_Ak2, track.r1, track.r2, track.tau_E, track.mismatch = tau_Ak2, r1, r2, tau_E, mismatch
        track._view = None

    # ------------------------------------------------------------------------------ frozen form

    def start(self, sample: ObserverSample, tau_E: float = 0.0) -> ObserverState:
        """The state at a first sample (or after a gap): residual seeded with a known tau_E (default 0)."""
        v1, v2, u1, u2 = _check_sample(sample)
        return self.begin(sample.t, sample.q_A2e, v1, v2, u1, u2, tau_E).state()

    def step(self, state: ObserverState, sample: ObserverSample) -> ObserverState:
        """The state after the next sample (its time must be later than the state's)."""
        v1, v2, u1, u2 = _check_sample(sample)
        track = ObserverTrack.of(state)
        self.advance(track, sample.t, sample.q_A2e, v1, v2, u1, u2)
        return track.state()


def _check_sample(sample: ObserverSample) -> tuple[float, float, float, float]:
    """(q_A1', q_A2', tau_Am1, tau_Am2) of a sample; ValueError unless two of each, all finite."""
    if np.shape(sample.q_A_dot) != (2,) or np.shape(sample.tau_Am) != (2,):
        raise ValueError("q_A_dot and tau_Am must each hold two values (actuator 1, actuator 2)")
    v, u = sample.q_A_dot, sample.tau_Am
    v1, v2, u1, u2 = float(v[0]), float(v[1]), float(u[0]), float(u[1])
    _check_values(sample.t, sample.q_A2e, v1, v2, u1, u2)
    return v1, v2, u1, u2


@dataclass(frozen=True)
class VelocityState:
    """Filtered actuator velocities v (2,), rad/s, at time t (s)."""

    t: float
    v: Vec


@dataclass(slots=True)
class VelocityTrack:
    """The filtered velocities v1, v2 (rad/s) at time t (s) in plain floats, updated in place by
    :meth:`VelocityFilter.advance`."""

    t: float
    v1: float
    v2: float
    _view: VelocityState | None = field(default=None, repr=False, compare=False)

    def state(self) -> VelocityState:
        """The frozen :class:`VelocityState` of the track (made once per sample, when asked for)."""
        if self._view is None:
            self._view = VelocityState(t=self.t, v=np.array((self.v1, self.v2)))
        return self._view


@dataclass(frozen=True, slots=True)
class VelocityFilter:
    """Model-based velocity filter of cutoff f_c (Hz; 0: no filtering, the delay correction only).

    See the module: the model's acceleration carries the prediction, the measurement corrects it.
    """

    model: RdjaModel
    cutoff: float
    # M_A⁻¹ (row-major), J1, J2 and K_r as floats
    _M_A_inv: tuple[float, float, float, float] = field(init=False, repr=False, compare=False)
    _J: tuple[float, float] = field(init=False, repr=False, compare=False)
    _K_r: float = field(init=False, repr=False, compare=False)
    # [h, 1 - exp(-2 pi f_c h)] of the last interval
    _gain: list[float] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if not (math.isfinite(self.cutoff) and self.cutoff >= 0.0):
            raise ValueError(f"cutoff must be finite and >= 0 Hz (0: no filter), got {self.cutoff}")
        inv = np.linalg.inv(self.model.M_A)
        object.__setattr__(self, "_M_A_inv", (float(inv[0, 0]), float(inv[0, 1]), float(inv[1, 0]),
                                              float(inv[1, 1])))
        object.__setattr__(self, "_J", (self.model.J1, self.model.J2))
        object.__setattr__(self, "_K_r", float(self.model.K_r))
        object.__setattr__(self, "_gain", [math.nan, math.nan])

    def accelerations(self, q_A2e: float, u1: float, u2: float, tau_E: float) -> tuple[float, float]:
        """(q_A1'', q_A2'') = M_A⁻¹ (tau_Am + tau_Ak + Jᵀ tau_E) under the held motor torques u1, u2 (N m),
        rad/s^2 (eq. 40-41; :func:`~rdja_description.rdja.dynamics.actuator_acceleration` with M_A⁻¹
        computed once); q_A2e rad, tau_E N m."""
        J1, J2 = self._J
        tau1 = u1 + J1 * tau_E
        tau2 = u2 - self._K_r * q_A2e + J2 * tau_E
        i11, i12, i21, i22 = self._M_A_inv
        return i11 * tau1 + i12 * tau2, i21 * tau1 + i22 * tau2

    def acceleration(self, q_A2e: float, tau_Am: Vec, tau_E: float) -> Vec:
        """q_A'' (2,), rad/s^2, of the (2,) motor torques ``tau_Am``: :meth:`accelerations` as an array."""
        return np.array(self.accelerations(q_A2e, float(tau_Am[0]), float(tau_Am[1]), tau_E))

    # ------------------------------------------------------------------------------ scalar form

    def begin(self, t: float, v1: float, v2: float, a1: float, a2: float, delay: float) -> VelocityTrack:
        """The filter on its first sample: the measured v1, v2 (rad/s) moved to the sample time with the
        accelerations a1, a2 (rad/s^2) over ``delay`` s."""
        return VelocityTrack(t=t, v1=v1 + delay * a1, v2=v2 + delay * a2)

    def advance(self, track: VelocityTrack, t: float, v1: float, v2: float, a1: float, a2: float,
                delay: float) -> None:
        """Step ``track`` in place to t from the measurement v1, v2 ``delay`` s old and the accelerations
        a1, a2 since track.t (units as :meth:`begin`). Raises ValueError unless t is later than track.t."""
        h = t - track.t
        if not 0.0 < h < _INF:
            raise _interval_error(h)
        measured1, measured2 = v1 + delay * a1, v2 + delay * a2
        if self.cutoff == 0.0:
            track.v1, track.v2 = measured1, measured2
        else:
            predicted1, predicted2 = track.v1 + h * a1, track.v2 + h * a2
            gain = self._gain
            if h != gain[0]:
                gain[0], gain[1] = h, 1.0 - math.exp(-2.0 * math.pi * self.cutoff * h)
            g = gain[1]
            track.v1 = predicted1 + g * (measured1 - predicted1)
            track.v2 = predicted2 + g * (measured2 - predicted2)
        track.t = t
        track._view = None

    # ------------------------------------------------------------------------------ frozen form

    def start(self, t: float, v_measured: Vec, a: Vec, delay: float) -> VelocityState:
        """The filter on its first sample: the measurement moved to the sample time."""
        (v1, v2), (a1, a2) = _two("v_measured", v_measured), _two("a", a)
        return self.begin(t, v1, v2, a1, a2, delay).state()

    def step(self, state: VelocityState, t: float, v_measured: Vec, a: Vec, delay: float) -> VelocityState:
        """The filtered velocity at t from the measurement ``delay`` s old and the acceleration a since state.t."""
        (v1, v2), (a1, a2) = _two("v_measured", v_measured), _two("a", a)
        track = VelocityTrack(t=state.t, v1=float(state.v[0]), v2=float(state.v[1]))
        self.advance(track, t, v1, v2, a1, a2, delay)
        return track.state()


def static_spring_zero(model: RdjaModel, q_A2: npt.ArrayLike, tau_Am: npt.ArrayLike) -> float:
    """Spring zero from samples at rest, rad: the mean of q_A2 - (tau_Am2 - (J2/J1) tau_Am1) / K_r.

    At rest eq. 40-41 give 0 = tau_Am1 + J1 tau_E and 0 = tau_Am2 - K_r q_A2e + J2 tau_E, so the spring
    deflection is q_A2e = (tau_Am2 - (J2/J1) tau_Am1) / K_r whatever external torque holds the link: the
    zero is found with the motors holding or off. ``q_A2``: (n,) actuator-2 angles; ``tau_Am``: (n, 2).
    """
    q = np.asarray(q_A2, dtype=float).reshape(-1)
    tau = np.asarray(tau_Am, dtype=float).reshape(-1, 2)
    if q.size == 0 or tau.shape[0] != q.size:
        raise ValueError(f"need matching samples of q_A2 and tau_Am, got {q.size} and {tau.shape[0]}")
    if not (np.all(np.isfinite(q)) and np.all(np.isfinite(tau))):
        raise ValueError("samples hold a NaN or infinite value")
    if model.K_r <= 0.0:
        raise ValueError("the parameter set has no springs: there is no spring zero to calibrate")
    deflection = (tau[:, 1] - (model.J2 / model.J1) * tau[:, 0]) / model.K_r
    return float(np.mean(q - deflection))
