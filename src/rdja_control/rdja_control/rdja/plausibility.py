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
torque limit (16.6 N m, motor 2) means the model does not describe the motion (e.g. a hard stop, a torque
that was not applied as reported).

:class:`EstimateBounds` gives the reason an estimate is implausible, naming the figure and the bound; the
estimator then does not pass the sample on (see its module).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from rdja_description.rdja.model import RdjaModel

__all__ = ["DEFAULT_MISMATCH_MARGIN", "DEFAULT_TAU_E_MARGIN", "EstimateBounds", "holding_torque"]

#: Default factor on tau_E,hold beyond which tau_E is implausible.
DEFAULT_TAU_E_MARGIN = 2.0
#: Default factor on min(tau_A,max) beyond which the observer mismatch is implausible.
DEFAULT_MISMATCH_MARGIN = 1.0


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
        if not math.isfinite(mismatch) or mismatch > self.mismatch_max:
            return (f"observer mismatch {mismatch:.6g} N m (the residual no output torque explains) is beyond "
                    f"{self.mismatch_max:.4g} N m: the model does not describe the motion")
        return None
