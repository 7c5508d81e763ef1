"""Sanity bounds of the RDJ-DA estimates: what the motors and springs can balance, what the model explains.

An external torque tau_E at the output acts on the actuators as Jᵀ tau_E (eq. 40-41). In statics the
actuators balance it only while

    |J1 tau_E| <= tau_A1,max                      (motor 1 through its gearing, N1 tau_m1,max)
    |J2 tau_E| <= tau_A2,max + K_r stroke         (motor 2 and the spring pack at the end of its stroke)

so the largest output torque the joint can hold is tau_E,hold = min(tau_A1,max / |J1|,
(tau_A2,max + K_r stroke) / |J2|): for nagai2011 41.52 N m / (1/3) = 124.6 N m (motor 1 binds; the spring
side allows 245 N m). An estimate beyond ``tau_E_margin`` times that is not a load the joint could be
under and still be measured like this: a runaway, a wrong model or a broken observer (the stack once
reported -22,760 N m while the output ran to 365 rad).

The momentum observer's residual r estimates Jᵀ tau_E; the part no output torque explains (its component
orthogonal to Jᵀ, ``mismatch`` of :class:`rdja_control.rdja.observer.ObserverState`) is friction and model
error, small next to the motors' torques. A mismatch beyond ``mismatch_margin`` times the smaller actuator
torque limit (16.6 N m, motor 2) **that persists** (:class:`SustainedMismatch`) means the model does not
describe the motion (e.g. a blocked actuator, a torque that was not applied as reported).

**Why it must persist.** The observer differentiates the measured momentum, d_k = (p_k - p_(k-1)) / h -
..., and the drives' velocity is a position difference over the SYNC interval h between two of the host's
SYNC stamps. The host stamps a SYNC when it sends it, the drives sample when they take it up: a jitter dt
of those instants against each other (tens of µs on a loaded host, where intervals of 0.3-1.6 ms follow
each other) puts an error v dt / h on the velocity of a joint moving at v, and M_A v dt / h on the
momentum, which the observer passes on with the gain 1 - exp(-K_O h): a one-sample residual impulse that
decays with the observer's pole (1/K_O = 0.5 ms at 2000 rad/s). Actuator 1 at 26 rad/s after an ordinary
reference step of 0.6-1.5 rad, dt = 40 µs, h = 0.37 ms: a velocity error of 2.8 rad/s and a residual of
18-34 N m for one sample, in the direction orthogonal to Jᵀ as much as along it. The next interval
carries the opposite error (the position sampled late is the start of the next difference), so the
signed impulses cancel over a few samples. A torque the model does not have (a blocked actuator, a drive
that does not apply what it reports) instead holds the orthogonal residual for as long as it acts. So the
bound is applied to the signed orthogonal residual low-passed over :data:`MISMATCH_TIME` (5 ms, ten
observer time constants): the wall-clock reference steps above reach 3.7 N m there (against 16.6 N m),
while a constant 20 N m that no output torque explains passes the bound 9 ms after it starts
(t = T ln(20 / (20 - 16.6))).

The tau_E bound is judged on every sample as it is: a runaway like the one above holds its figure, and the
timing impulses are far below 249 N m.

:class:`EstimateBounds` gives the reason an estimate is implausible, naming the figure and the bound; the
estimator then does not pass the sample on (see its module).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from rdja_description.rdja.model import RdjaModel

__all__ = ["DEFAULT_MISMATCH_MARGIN", "DEFAULT_TAU_E_MARGIN", "MISMATCH_TIME", "EstimateBounds", "SustainedMismatch",
           "holding_torque"]

#: Default factor on tau_E,hold beyond which tau_E is implausible.
DEFAULT_TAU_E_MARGIN = 2.0
#: Default factor on min(tau_A,max) beyond which the observer mismatch is implausible.
DEFAULT_MISMATCH_MARGIN = 1.0
#: Time constant of the low-pass the observer mismatch is judged after, s (see the module).
MISMATCH_TIME = 0.005


def holding_torque(model: RdjaModel) -> float:
    """tau_E,hold: the largest output torque the actuators (and springs) balance in statics, N m."""
    J1, J2 = abs(model.J1), abs(model.J2)
    tau_A1, tau_A2 = (float(x) for x in model.tau_A_max)
    spring = model.K_r * model.stroke if math.isfinite(model.stroke) else 0.0
    bounds = [tau_A1 / J1 if J1 > 0.0 else math.inf, (tau_A2 + spring) / J2 if J2 > 0.0 else math.inf]
    return min(bounds)


@dataclass(frozen=True)
class EstimateBounds:
    """The largest plausible |tau_E| and observer mismatch, N m."""

    tau_E_max: float
    mismatch_max: float

    @classmethod
    def from_model(cls, model: RdjaModel, tau_E_margin: float = DEFAULT_TAU_E_MARGIN,
                   mismatch_margin: float = DEFAULT_MISMATCH_MARGIN) -> EstimateBounds:
        """tau_E_max = tau_E_margin tau_E,hold; mismatch_max = mismatch_margin min(tau_A,max)."""
        for name, v in (("tau_E_margin", tau_E_margin), ("mismatch_margin", mismatch_margin)):
            if not (math.isfinite(v) and v > 0.0):
                raise ValueError(f"{name} must be finite and > 0, got {v}")
        return cls(tau_E_max=tau_E_margin * holding_torque(model),
                   mismatch_max=mismatch_margin * float(min(model.tau_A_max)))

    def reason(self, tau_E: float, mismatch: float = 0.0) -> str | None:
        """Why (tau_E, mismatch) is not a state the joint can be in (None when it can)."""
        if not math.isfinite(tau_E) or abs(tau_E) > self.tau_E_max:
            return (f"tau_E = {tau_E:.6g} N m is beyond what the motors can balance through the gearing "
                    f"(|tau_E| <= {self.tau_E_max:.4g} N m)")
        if not math.isfinite(mismatch) or abs(mismatch) > self.mismatch_max:
            return (f"observer mismatch {mismatch:.6g} N m (the residual no output torque explains) is beyond "
                    f"{self.mismatch_max:.4g} N m: the model does not describe the motion")
        return None


class SustainedMismatch:
    """The observer mismatch that persists: the signed residual orthogonal to Jᵀ, low-passed (see the module).

    m = (J2 r1 - J1 r2) / |J| (|m| is ``mismatch`` of the observer, eq. 40-41 in q_A space), and
    y_k = a y_(k-1) + (1 - a) m_k with a = exp(-h / ``time_constant``) over each interval h (N m).
    """

    __slots__ = ("_J", "t", "time_constant", "value")

    def __init__(self, model: RdjaModel, time_constant: float = MISMATCH_TIME) -> None:
        if not (math.isfinite(time_constant) and time_constant > 0.0):
            raise ValueError(f"time_constant must be finite and > 0 s, got {time_constant}")
        J1, J2 = float(model.J1), float(model.J2)
        norm = math.hypot(J1, J2)
        self._J = (J1 / norm, J2 / norm)
        self.time_constant = float(time_constant)
        self.value = 0.0
        self.t: float | None = None

    def update(self, t: float, r1: float, r2: float) -> float:
        """The sustained mismatch after the residual (r1, r2) N m of the sample at t s."""
        u1, u2 = self._J
        m = u2 * r1 - u1 * r2
        last = self.t
        if last is None or not t > last:
            self.value = m
        else:
            a = math.exp(-(t - last) / self.time_constant)
            self.value = a * self.value + (1.0 - a) * m
        self.t = t
        return self.value

    def reset(self) -> None:
        """Start afresh (the observer restarted)."""
        self.value = 0.0
        self.t = None
