"""The last check before a command leaves the impedance controller: every motor and spring limit.

Applied to the actuator-side command tau_Am (N m) of eq. 42 per actuator, on the motor side of its gear
(tau_m = tau_Am / N, q_m' = N q_A'), by the one implementation of eq. 44-47,
:func:`rdja_description.rdja.limits.limit_torque` (whose module states the braking rule):

1. spring stroke (eq. 44): with the spring deflection beyond ``stroke_margin`` of its stroke, motor 2 may
   only pull back towards the spring zero, never push further out;
2. motor speed (eq. 45): a motor at or above its speed limit gets no torque that would speed it up further;
3. motor torque and power (eq. 46-47): clipped to the torque limit, and while motoring to P_max / |q_m'|.

Pure functions of their inputs (no ROS), so the node's behaviour at the limits is testable on its own.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from rdja_description.rdja.limits import POWER, SPEED, STROKE, limit_torque
from rdja_description.rdja.model import RdjaModel

__all__ = ["LimitedCommand", "limit_command"]

Vec = npt.NDArray[np.float64]

_ORDER = (STROKE, SPEED, POWER)


@dataclass(frozen=True)
class LimitedCommand:
    """A command inside every limit and the limits it met ("stroke", "speed", "torque/power")."""

    tau_Am: Vec
    hit: tuple[str, ...]


def limit_command(model: RdjaModel, tau_Am: npt.ArrayLike, q_A_dot: npt.ArrayLike, q_A2e: float,
                  stroke_margin: float = 0.95) -> LimitedCommand:
    """tau_Am (2,) N m limited by the stroke (eq. 44), speed (eq. 45), torque (eq. 46) and power (eq. 47).

    ``q_A_dot``: (2,) actuator velocities, rad/s; ``q_A2e``: spring deflection, rad. Raises ValueError on
    a non-finite input, so nothing unchecked reaches a drive.
    """
    u = np.array(tau_Am, dtype=float)
    v = np.asarray(q_A_dot, dtype=float)
    if u.shape != (2,) or v.shape != (2,):
        raise ValueError(f"tau_Am and q_A_dot must have shape (2,), got {u.shape} and {v.shape}")
    if not (np.all(np.isfinite(u)) and np.all(np.isfinite(v)) and math.isfinite(q_A2e)):
        raise ValueError(f"command limits need finite inputs: tau_Am={u.tolist()}, q_A_dot={v.tolist()}, "
                         f"q_A2e={q_A2e}")
    N, tau_max, speed_max, power_max = model.N, model.tau_m_max, model.speed_m_max, model.power_max
    stroke = stroke_margin * model.stroke if math.isfinite(model.stroke) else math.inf
    out = [0.0, 0.0]
    hits: set[str] = set()
    for i in range(2):
        n = float(N[i])
        tau_m, hit = limit_torque(float(u[i]) / n, n * float(v[i]), tau_max=float(tau_max[i]),
                                  power_max=float(power_max[i]), speed_max=float(speed_max[i]),
                                  deflection=q_A2e if i == 1 else 0.0, stroke=stroke if i == 1 else math.inf)
        out[i] = tau_m * n
        hits.update(hit)
    return LimitedCommand(tau_Am=np.array(out), hit=tuple(h for h in _ORDER if h in hits))
