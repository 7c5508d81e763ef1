"""The set-points the RDJ-DA impedance controller takes: positions and rates its joint can reach at rest.

A reference (q_d, q_d') is the rest pose of eq. 42's closed loop: with no load the joint settles at q = q_d
with actuator 1 at q1 = J1 q_A1 = q_d (its own loop, eq. 29-30, has q_d as its rest angle) and the spring
relaxed (q2 = J2 q_A2 = 0, eq. 17-18, 39). So q_d must lie inside the URDF's range of the output and
inside J1 times the range of actuator 1 (rdja_bench.urdf: |q| <= 3.1416 rad, |q_A1| <= 6.2832 rad, so
|q1| <= 2.094 rad: actuator 1 binds), and |q_d'| inside the output's velocity limit and J1 times actuator
1's (40 rad/s and 67.5 / 3 = 22.5 rad/s: actuator 1 binds again).

Each range is taken ``margin`` (default :data:`REFERENCE_MARGIN`, 10 % of the range) inside its URDF limits
at both ends, and each velocity limit (1 - margin) times its value: twice the driver's default soft-limit
margin (5 %, where it cuts torque that pushes further out), so that a step across the whole range, with
the overshoot of zeta = 0.7 (4.6 % of the step, eq. 1), ends inside the soft limits instead of in a latched
limit stop. For nagai2011: |q_d| <= 1.676 rad and |q_d'| <= 20.25 rad/s. A reference outside is refused
with the figures and the bound (:meth:`ReferenceLimits.reason`); the controller keeps the last one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from rdja_description.joint_limits import JointLimit, read_joint_limits
from rdja_description.params import RdjaParams
from rdja_description.rdja.model import RdjaModel

__all__ = ["REFERENCE_MARGIN", "ReferenceLimits"]

#: Share of each position range (and of each velocity limit) kept clear inside the URDF limits.
REFERENCE_MARGIN = 0.1


def _range(lim: JointLimit, scale: float, margin: float) -> tuple[float, float]:
    """[lower, upper] of ``scale`` times a joint's position range, ``margin`` of it inside at both ends."""
    lo = -math.inf if lim.lower is None else scale * lim.lower
    hi = math.inf if lim.upper is None else scale * lim.upper
    lo, hi = min(lo, hi), max(lo, hi)
    if math.isfinite(lo) and math.isfinite(hi):
        span = margin * (hi - lo)
        lo, hi = lo + span, hi - span
    return lo, hi


@dataclass(frozen=True)
class ReferenceLimits:
    """The range of q_d (rad) and the largest |q_d'| (rad/s) a reference may ask for, and whence they come."""

    q_min: float
    q_max: float
    q_dot_max: float
    source: str

    @classmethod
    def from_params(cls, params: RdjaParams, margin: float = REFERENCE_MARGIN) -> ReferenceLimits:
        """From the parameter set's URDF (``output``, ``actuator1``) and J1 (see the module)."""
        if not (math.isfinite(margin) and 0.0 <= margin < 0.5):
            raise ValueError(f"margin must be in [0, 0.5) of each range, got {margin}")
        urdf = read_joint_limits(params.urdf)
        J1 = RdjaModel.from_params(params).J1
        q_min, q_max, q_dot_max = -math.inf, math.inf, math.inf
        for name, scale in (("output", 1.0), ("actuator1", J1)):
            lim = urdf.get(name)
            if lim is None:
                continue
            lo, hi = _range(lim, scale, margin)
            q_min, q_max = max(q_min, lo), min(q_max, hi)
            if lim.velocity is not None:
                q_dot_max = min(q_dot_max, (1.0 - margin) * abs(scale) * lim.velocity)
        if not q_min < q_max:
            raise ValueError(f"{params.urdf.name}: no output angle is inside the limits of output and actuator1")
        return cls(q_min, q_max, q_dot_max, f"{params.urdf.name} output and J1 x actuator1, {margin:.0%} inside")

    def reason(self, q_d: float, q_d_dot: float = 0.0) -> str | None:
        """Why a reference (q_d rad, q_d' rad/s) is refused, None when it is not."""
        if not (math.isfinite(q_d) and math.isfinite(q_d_dot)):
            return f"q_d = {q_d!r} rad, q_d' = {q_d_dot!r} rad/s must be finite"
        if not self.q_min <= q_d <= self.q_max:
            return (f"q_d = {q_d:.6g} rad is outside [{self.q_min:.4g}, {self.q_max:.4g}] rad ({self.source}): "
                    "the joint cannot rest there")
        if abs(q_d_dot) > self.q_dot_max:
            return f"|q_d'| = {abs(q_d_dot):.6g} rad/s is beyond {self.q_dot_max:.4g} rad/s ({self.source})"
        return None
