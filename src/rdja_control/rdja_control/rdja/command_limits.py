"""The last check before a command leaves the impedance controller: every motor and spring limit.

Applied to the actuator-side command tau_Am (N m) of eq. 42 per actuator, on the motor side of its gear
(tau_m = tau_Am / N, q_m' = N q_A'), by the one implementation of eq. 44-47,
:func:`rdja_description.rdja.limits.limit_torque` (whose module states the braking rule):

1. spring stroke (eq. 44): with the spring deflection beyond ``stroke_margin`` of its stroke, motor 2 may
   only pull back towards the spring zero, never push further out;
2. motor speed (eq. 45): a motor at or above its speed limit gets no torque that would speed it up further;
3. motor torque and power (eq. 46-47): clipped to the torque limit, and while motoring to P_max / |q_m'|;
4. with the SYNC ``period`` and the sample the command answers: motor power (eq. 47) at every speed from
   that sample to the end of the period the command acts in, its own acceleration included
   (:class:`~rdja_control.rdja.acting_power.ActingPower`): the speed a single clip is judged at is not the
   speed while the torque acts (at full torque motor 1's speed moves by 460 rad/s a period).

Pure functions of their inputs (no ROS), so the node's behaviour at the limits is testable on its own.
:class:`CommandLimits` holds one model's limits as floats for the per-sample check on plain floats
(:class:`~rdja_control.rdja.controller_step.ImpedanceStep`); :func:`limit_command` is the same check on
(2,) arrays.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from rdja_control.rdja.acting_power import ActingPower
from rdja_description.fast import all_finite
from rdja_description.rdja.limits import POWER, SPEED, STROKE, limit_torque
from rdja_description.rdja.model import RdjaModel

__all__ = ["CommandLimits", "LimitedCommand", "limit_command"]

Vec = npt.NDArray[np.float64]

_ORDER = (STROKE, SPEED, POWER)


@dataclass(frozen=True)
class LimitedCommand:
    """A command inside every limit and the limits it met ("stroke", "speed", "torque/power")."""

    tau_Am: Vec
    hit: tuple[str, ...]


class CommandLimits:
    """The limits of eq. 44-47 of one model's actuators as floats (motor side), checked on plain floats.

    ``stroke_margin``: the share of the spring stroke beyond which motor 2 may only pull back (eq. 44).
    ``period``: the SYNC period, s, for the power over the period a command acts in (None: not checked).
    """

    __slots__ = ("N1", "N2", "acting", "power_max1", "power_max2", "speed_max1", "speed_max2", "stroke",
                 "tau_max1", "tau_max2")

    def __init__(self, model: RdjaModel, stroke_margin: float = 0.95, period: float | None = None) -> None:
        self.N1, self.N2 = (float(x) for x in model.N)
        self.tau_max1, self.tau_max2 = (float(x) for x in model.tau_m_max)
        self.speed_max1, self.speed_max2 = (float(x) for x in model.speed_m_max)
        self.power_max1, self.power_max2 = (float(x) for x in model.power_max)
        self.stroke = stroke_margin * model.stroke if math.isfinite(model.stroke) else math.inf
        self.acting = ActingPower(model, period) if period is not None else None

    def apply(self, tau_Am1: float, tau_Am2: float, q_A1_dot: float, q_A2_dot: float, q_A2e: float,
              sample: tuple[float, float, float, float, float, float] | None = None
              ) -> tuple[float, float, tuple[str, ...]]:
        """(tau_Am1, tau_Am2 limited, N m; the limits met in the order stroke, speed, torque/power).

        Actuator-side torques tau_Am (N m) and velocities q_A' (rad/s), spring deflection q_A2e (rad), as
        the law saw them (predicted ahead, with delay compensation). ``sample``: (q_A2e rad, q_A1', q_A2'
        rad/s, the command in flight tau_Am1, tau_Am2 N m, tau_E N m) at the sample the command answers,
        for the power over the period it acts in (with ``period``). Raises ValueError on a non-finite
        input, so nothing unchecked reaches a drive.
        """
        if not all_finite((tau_Am1, tau_Am2, q_A1_dot, q_A2_dot, q_A2e, *(sample or ()))):
            raise ValueError(f"command limits need finite inputs: tau_Am={[tau_Am1, tau_Am2]}, "
                             f"q_A_dot={[q_A1_dot, q_A2_dot]}, q_A2e={q_A2e}, sample={sample}")
        n1, n2 = self.N1, self.N2
        tau_m1, hit1 = limit_torque(tau_Am1 / n1, n1 * q_A1_dot, tau_max=self.tau_max1,
                                    power_max=self.power_max1, speed_max=self.speed_max1)
        tau_m2, hit2 = limit_torque(tau_Am2 / n2, n2 * q_A2_dot, tau_max=self.tau_max2,
                                    power_max=self.power_max2, speed_max=self.speed_max2,
                                    deflection=q_A2e, stroke=self.stroke)
        tau1, tau2 = tau_m1 * n1, tau_m2 * n2
        acting = self.acting
        if acting is not None and sample is not None:
            tau1, tau2, cut = acting.limit(tau1, tau2, *sample)
            if cut and POWER not in hit1:
                hit1 = (*hit1, POWER)
        hit = tuple(h for h in _ORDER if h in hit1 or h in hit2) if hit1 or hit2 else ()
        return tau1, tau2, hit


def limit_command(model: RdjaModel, tau_Am: npt.ArrayLike, q_A_dot: npt.ArrayLike, q_A2e: float,
                  stroke_margin: float = 0.95) -> LimitedCommand:
    """tau_Am (2,) N m limited by the stroke (eq. 44), speed (eq. 45), torque (eq. 46) and power (eq. 47).

    ``q_A_dot``: (2,) actuator velocities, rad/s; ``q_A2e``: spring deflection, rad. Raises ValueError on
    a non-finite input, so nothing unchecked reaches a drive. (:meth:`CommandLimits.apply` on arrays.)
    """
    u = np.array(tau_Am, dtype=float)
    v = np.asarray(q_A_dot, dtype=float)
    if u.shape != (2,) or v.shape != (2,):
        raise ValueError(f"tau_Am and q_A_dot must have shape (2,), got {u.shape} and {v.shape}")
    u1, u2 = u.tolist()
    v1, v2 = v.tolist()
    c1, c2, hit = CommandLimits(model, stroke_margin).apply(u1, u2, v1, v2, q_A2e)
    return LimitedCommand(tau_Am=np.array((c1, c2)), hit=hit)
