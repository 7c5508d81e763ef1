"""The recorded motor torques, speeds, powers and spring stroke against the limits of eq. 44-47.

From the actuator-side data of the contract (``actuator_states``: q_Ai, q_Ai', tau_Ai; ``actuator_commands``:
tau_Ami; ``joint_states``: the spring torque tau_A2k):

* motor torque  |tau_Ami| / N_i <= tau_mimax      (eq. 46; the commanded tau_Ami, else the measured effort)
* motor speed   N_i |q_Ai'|     <= qdot_mimax     (eq. 45)
* motor power   tau_Ami q_Ai'   <= P_mimax        (eq. 47 while motoring; the command in force at each state
                                                   sample; braking is bounded by the torque limit alone, the
                                                   rule of :mod:`rdja_description.rdja.limits`)
* spring stroke |q_A2e|         <= L_s / (2 R_k)  (eq. 44; q_A2e = -tau_A2k / K_r by eq. 39, else q_A2)

The names and limits are those of :mod:`rdja_control.rdja.sweep` (``PEAK_KEYS``, ``SweepLimits``), so
a recording reads side by side with ``rdja-design``'s predicted peaks.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from rdja_control.rdja.sweep import PEAK_KEYS, SweepLimits
from rdja_description.rdja.limits import motoring_power
from rdja_description.rdja.model import RdjaModel

__all__ = ["UNITS", "LimitCheck", "check_limits"]

Vec = npt.NDArray[np.float64]

UNITS = {"tau_m1": "N m", "tau_m2": "N m", "speed_m1": "rad/s", "speed_m2": "rad/s", "power_1": "W",
         "power_2": "W", "q_a2": "rad"}

#: Relative slack on a limit, for values a controller clamps exactly to the limit.
_SLACK = 1e-9


@dataclass(frozen=True)
class LimitCheck:
    """One limit of eq. 44-47: the recorded peak (at t_peak, s), the limit (None: none) and the data used."""

    key: str
    peak: float
    limit: float | None
    t_peak: float
    source: str

    @property
    def unit(self) -> str:
        return UNITS[self.key]

    @property
    def ok(self) -> bool:
        return self.limit is None or self.peak <= self.limit * (1.0 + _SLACK)

    @property
    def utilization(self) -> float | None:
        """peak / limit, None without a limit."""
        return None if self.limit is None else self.peak / self.limit


def _peak(t: Vec, values: Vec) -> tuple[float, float]:
    a = np.abs(values)
    i = int(np.argmax(a))
    return float(a[i]), float(t[i])


def check_limits(model: RdjaModel, t_state: Vec | None = None, q_A: Vec | None = None, qd_A: Vec | None = None,
                 tau_A: Vec | None = None, t_cmd: Vec | None = None, tau_Am: Vec | None = None,
                 t_spring: Vec | None = None, tau_A2k: Vec | None = None) -> tuple[list[LimitCheck], list[str]]:
    """The checks the data allow, and a note for each that they do not.

    Actuator states at t_state (s): q_A, qd_A, tau_A of shape (n, 2) (any may be None); commands tau_Am
    (m, 2) at t_cmd; the spring torque tau_A2k (p,) at t_spring.
    """
    limits = SweepLimits.from_model(model)
    N = model.N

    def limit(key: str) -> float | None:
        value = limits.of(key)
        return value if math.isfinite(value) else None

    checks: dict[str, LimitCheck] = {}
    notes: list[str] = []
    torque_t: Vec | None
    torque: Vec | None
    if tau_Am is not None and t_cmd is not None and len(t_cmd):
        torque_t, torque, torque_src = t_cmd, tau_Am, "actuator_commands effort (tau_Am)"
    elif tau_A is not None and t_state is not None and len(t_state):
        torque_t, torque, torque_src = t_state, tau_A, "actuator_states effort (tau_A)"
    else:
        torque_t = torque = None
        torque_src = ""
        notes.append("motor torque and power not checked: no actuator_commands or actuator_states efforts")
    if torque is not None and torque_t is not None:
        for i in range(2):
            peak, tp = _peak(torque_t, torque[:, i] / N[i])
            key = f"tau_m{i + 1}"
            checks[key] = LimitCheck(key, peak, limit(key), tp, torque_src)
    if qd_A is not None and t_state is not None and len(t_state):
        for i in range(2):
            peak, tp = _peak(t_state, N[i] * qd_A[:, i])
            key = f"speed_m{i + 1}"
            checks[key] = LimitCheck(key, peak, limit(key), tp, "actuator_states velocity")
        if torque is not None and torque_t is not None:
            if torque_t is t_state:
                tau_at = torque
                sel = np.ones(len(t_state), dtype=bool)
            else:
                idx = np.searchsorted(torque_t, t_state, side="right") - 1
                sel = idx >= 0
                tau_at = torque[np.maximum(idx, 0)]
            if np.any(sel):
                for i in range(2):
                    motoring = np.vectorize(motoring_power, otypes=[float])(tau_at[sel, i], qd_A[sel, i])
                    peak, tp = _peak(t_state[sel], motoring)
                    key = f"power_{i + 1}"
                    checks[key] = LimitCheck(key, peak, limit(key), tp,
                                             f"{torque_src} x actuator_states velocity, motoring")
            else:
                notes.append("motor power not checked: no command precedes the actuator states")
    else:
        notes.append("motor speed and power not checked: no actuator_states velocities")
    if tau_A2k is not None and t_spring is not None and len(t_spring) and model.K_r > 0.0:
        peak, tp = _peak(t_spring, tau_A2k / model.K_r)
        checks["q_a2"] = LimitCheck("q_a2", peak, limit("q_a2"), tp, "joint_states spring effort / K_r (eq. 39)")
    elif q_A is not None and t_state is not None and len(t_state):
        peak, tp = _peak(t_state, q_A[:, 1])
        checks["q_a2"] = LimitCheck("q_a2", peak, limit("q_a2"), tp, "actuator_states actuator2 position")
    else:
        notes.append("spring stroke not checked: no spring torque or actuator-2 position")
    return [checks[k] for k in PEAK_KEYS if k in checks], notes
