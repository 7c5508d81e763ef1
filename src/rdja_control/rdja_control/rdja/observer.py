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

Everything here is a pure function of its inputs over small frozen dataclasses, so a replayed stream of
samples gives the same estimates bit for bit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from rdja_description.rdja.model import RdjaModel

__all__ = [
    "MomentumObserver",
    "ObserverSample",
    "ObserverState",
    "VelocityFilter",
    "VelocityState",
    "static_spring_zero",
]

Vec = npt.NDArray[np.float64]


def _check_interval(h: float) -> None:
    if not (math.isfinite(h) and h > 0.0):
        raise ValueError(f"sample interval must be finite and > 0 s, got {h}")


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
    an estimate of Jᵀ tau_E, N m; tau_E: external torque at the output, N m; mismatch: the component of r
    orthogonal to Jᵀ (what no output torque explains), N m.
    """

    t: float
    p: Vec
    tau_Am: Vec
    tau_Ak: Vec
    r: Vec
    tau_E: float
    mismatch: float


@dataclass(frozen=True)
class MomentumObserver:
    """Generalised-momentum observer of tau_E for one RDJ-DA (eq. 40-41), bandwidth K_O in rad/s.

    ``held_effort``: the reported motor torque was held over the interval ending at its sample (see the
    module); False: it varies continuously and is averaged by the trapezoid rule.
    """

    model: RdjaModel
    bandwidth: float
    held_effort: bool = True

    def __post_init__(self) -> None:
        if not (math.isfinite(self.bandwidth) and self.bandwidth > 0.0):
            raise ValueError(f"observer bandwidth must be finite and > 0 rad/s, got {self.bandwidth}")

    def spring_torque(self, sample: ObserverSample) -> Vec:
        """tau_Ak = [0, -K_r q_A2e], N m (eq. 39, 41)."""
        return np.array((0.0, -self.model.K_r * sample.q_A2e))

    def start(self, sample: ObserverSample, tau_E: float = 0.0) -> ObserverState:
        """The state at a first sample (or after a gap): residual seeded with a known tau_E (default 0)."""
        _check_sample(sample)
        if not math.isfinite(tau_E):
            raise ValueError(f"tau_E must be finite, got {tau_E}")
        r = self.model.J * float(tau_E)
        return ObserverState(t=sample.t, p=self.model.M_A @ sample.q_A_dot,
                             tau_Am=np.array(sample.tau_Am, dtype=float), tau_Ak=self.spring_torque(sample),
                             r=r, tau_E=float(tau_E), mismatch=0.0)

    def step(self, state: ObserverState, sample: ObserverSample) -> ObserverState:
        """The state after the next sample (its time must be later than the state's)."""
        _check_sample(sample)
        h = sample.t - state.t
        _check_interval(h)
        p = self.model.M_A @ sample.q_A_dot
        tau_Am = np.array(sample.tau_Am, dtype=float)
        tau_Ak = self.spring_torque(sample)
        motor = tau_Am if self.held_effort else 0.5 * (state.tau_Am + tau_Am)
        d = (p - state.p) / h - motor - 0.5 * (state.tau_Ak + tau_Ak)
        a = math.exp(-self.bandwidth * h)
        r = a * state.r + (1.0 - a) * d
        J = self.model.J
        tau_E = float(J @ r) / float(J @ J)
        mismatch = math.hypot(float(r[0]) - float(J[0]) * tau_E, float(r[1]) - float(J[1]) * tau_E)
        return ObserverState(t=sample.t, p=p, tau_Am=tau_Am, tau_Ak=tau_Ak, r=r, tau_E=tau_E, mismatch=mismatch)


def _check_sample(sample: ObserverSample) -> None:
    if np.shape(sample.q_A_dot) != (2,) or np.shape(sample.tau_Am) != (2,):
        raise ValueError("q_A_dot and tau_Am must each hold two values (actuator 1, actuator 2)")
    v, u = sample.q_A_dot, sample.tau_Am
    values = (sample.t, sample.q_A2e, float(v[0]), float(v[1]), float(u[0]), float(u[1]))
    if not all(math.isfinite(x) for x in values):
        raise ValueError(f"observer sample holds a NaN or infinite value: {list(values)}")


@dataclass(frozen=True)
class VelocityState:
    """Filtered actuator velocities v (2,), rad/s, at time t (s)."""

    t: float
    v: Vec


@dataclass(frozen=True)
class VelocityFilter:
    """Model-based velocity filter of cutoff f_c (Hz; 0: no filtering, the delay correction only).

    See the module: the model's acceleration carries the prediction, the measurement corrects it.
    """

    model: RdjaModel
    cutoff: float
    _M_A_inv: Vec = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if not (math.isfinite(self.cutoff) and self.cutoff >= 0.0):
            raise ValueError(f"cutoff must be finite and >= 0 Hz (0: no filter), got {self.cutoff}")
        object.__setattr__(self, "_M_A_inv", np.linalg.inv(self.model.M_A))

    def acceleration(self, q_A2e: float, tau_Am: Vec, tau_E: float) -> Vec:
        """q_A'' = M_A⁻¹ (tau_Am + tau_Ak + Jᵀ tau_E) under the held motor torques, rad/s^2 (eq. 40-41;
        :func:`~rdja_description.rdja.dynamics.actuator_acceleration` with M_A⁻¹ computed once)."""
        tau = np.array((float(tau_Am[0]), float(tau_Am[1]) - self.model.K_r * q_A2e)) + self.model.J * tau_E
        return np.asarray(self._M_A_inv @ tau)

    def start(self, t: float, v_measured: Vec, a: Vec, delay: float) -> VelocityState:
        """The filter on its first sample: the measurement moved to the sample time."""
        return VelocityState(t=t, v=np.asarray(v_measured, dtype=float) + delay * np.asarray(a, dtype=float))

    def step(self, state: VelocityState, t: float, v_measured: Vec, a: Vec, delay: float) -> VelocityState:
        """The filtered velocity at t from the measurement ``delay`` s old and the acceleration a since state.t."""
        h = t - state.t
        _check_interval(h)
        acc = np.asarray(a, dtype=float)
        predicted = state.v + h * acc
        measured = np.asarray(v_measured, dtype=float) + delay * acc
        if self.cutoff == 0.0:
            return VelocityState(t=t, v=measured)
        g = 1.0 - math.exp(-2.0 * math.pi * self.cutoff * h)
        return VelocityState(t=t, v=predicted + g * (measured - predicted))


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
