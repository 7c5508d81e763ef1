"""The last check before a command leaves the impedance controller: every motor and spring limit.

Applied to the actuator-side command tau_Am (N m) of eq. 42, in this order:

1. spring stroke (eq. 44): with the spring deflection beyond ``stroke_margin`` of its stroke, motor 2 may
   only pull back towards the spring zero, never push further out;
2. motor speed (eq. 45): a motor at or above its speed limit gets no torque that would speed it up further;
3. motor torque and power (eq. 46-47): :func:`rdja_control.rdja.impedance.saturate_motor_torque`.

Pure functions of their inputs (no ROS), so the node's behaviour at the limits is testable on its own.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from rdja_control.rdja.impedance import actuator_torque, motor_torque, saturate_motor_torque
from rdja_description.rdja.model import RdjaModel

__all__ = ["LimitedCommand", "limit_command"]

Vec = npt.NDArray[np.float64]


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
    hit: list[str] = []
    if math.isfinite(model.stroke) and abs(q_A2e) >= stroke_margin * model.stroke and u[1] * q_A2e > 0.0:
        u[1] = 0.0
        hit.append("stroke")
    fast = (np.abs(v) >= model.speed_A_max) & (u * v > 0.0)
    if np.any(fast):
        u[fast] = 0.0
        hit.append("speed")
    tau_m, clipped = saturate_motor_torque(model, motor_torque(model, u), model.N * v)
    if clipped:
        hit.append("torque/power")
    return LimitedCommand(tau_Am=actuator_torque(model, tau_m), hit=tuple(hit))
