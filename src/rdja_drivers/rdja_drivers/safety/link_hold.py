"""The arm's stop reaction: the motors hold the links, not only themselves (ROS-free; 1m2b and 4m alike).

The arm's links hang on springs. A drive holding its motor (the quick stop of the other mechanisms) leaves
them swinging about the equilibrium of the held motor angles, lightly damped, for seconds. So a latched
stop with the ``hold`` reaction (a URDF limit, the timing watchdog) keeps the arm's drives in
cyclic synchronous position and the master sends them, at every SYNC until ``~/recover``, the set-points
of :meth:`LinkHold.setpoints`:

    theta_eq = clamp(theta_h - G theta_f',  [lower, upper])        m = motor_angles(theta_eq, f_h)

(``motor_angles_1m2b`` or ``motor_angles_4m``: the structure's, :mod:`rdja_description.arm.structure`)

* the **hold pose** theta_h is the joints' measured pose at the stop, clamped into the soft limits (a joint
  found beyond them is pulled back inside), held at the co-contraction f_h = min(f_cc_max, tau_max / (2
  r_m)): the stiffest that leaves the pair's motors half their torque to resist a deflection (at 100 N
  they would spend all of it on the pre-tension);
* **damping through the springs**: the equilibrium is moved against the measured joint speeds (filtered
  over ``filter_time``), so the springs act on the links as a damper B = K G. With the modes of the links
  at the hold (:meth:`~rdja_description.arm.overshoot.OvershootModel.modes`, K Phi = M Phi Omega^2), G =
  Phi diag(2 zeta / omega_i) Phi^T M gives each mode the damping ratio ``zeta`` (B = M Phi diag(2 zeta
  omega_i) Phi^T M); the SEA's slow mode (about 2.9 rad/s) is damped as well, which no stiffness can do.
  theta_eq stays inside the URDF range: nothing commands a joint beyond its limit.

The master's set-point profile (the motors' soft speed limit, its ramp) shapes the set-points as it does
a controller's. In the simulated arm without its end stops (``rdja_drivers/test/test_arm_links.py``'s rig),
a move to (0.3, 0) m stopped as joint 2 reached 3.108 rad at 2.9 rad/s: holding the motors, joint 2 peaked
at 3.64 rad and still swung over 0.38 rad four seconds on; holding the pose at the stiffness alone (no
damping) alike, 3.65 rad; the link hold peaked at 3.41 rad and rested at the clamped 2.985 rad after 1.5 s.
What no reaction can do is stop a fast link within a few degrees: the springs brake joint 2 with at most
r2 (tau_max / r_m - f_min) = 9.8 N m (the motors' torque limit), so from 2.9 rad/s it needs 0.11 rad at the
very least, more while joint 1 swings too (0.30 rad here). The joints' mechanical end stops, a little
beyond the URDF limits, take that rest, and the controller refuses the moves whose overshoot would reach
them (:mod:`rdja_description.arm.overshoot`). A drive fault (a drive that cannot be driven) keeps the
``fault_reaction``, a halt the drives' quick stop.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from rdja_description.arm.overshoot import OvershootModel
from rdja_description.arm.structure import STRUCTURE_1M2B, STRUCTURE_4M
from rdja_description.arm.urdf import ArmModel
from rdja_description.params import ArmParams
from rdja_drivers.hardware import HardwareSpec
from rdja_drivers.safety.joint_limits import LimitMonitor

__all__ = ["HOLD_DAMPING", "HOLD_TORQUE_SHARE", "LinkHold", "link_hold_of"]

#: Damping ratio the hold gives each mode of the links.
HOLD_DAMPING = 0.7
#: Share of a motor's torque the hold's pre-tension may take (the rest resists a deflection).
HOLD_TORQUE_SHARE = 0.5
#: s, time constant of the joint speeds' filter (the encoders' finite differences carry a count's noise).
FILTER_TIME = 0.01


class LinkHold:
    """Motor set-points that hold and damp an arm's links at their pose at a stop (see the module)."""

    def __init__(self, model: OvershootModel, lower: Sequence[float], upper: Sequence[float],
                 soft_lower: Sequence[float], soft_upper: Sequence[float], *, zeta: float = HOLD_DAMPING,
                 filter_time: float = FILTER_TIME, period: float = 0.001) -> None:
        p = model.p
        self.model = model
        self.p: ArmParams = p
        self.lower = (float(lower[0]), float(lower[1]))
        self.upper = (float(upper[0]), float(upper[1]))
        self.soft_lower = (float(soft_lower[0]), float(soft_lower[1]))
        self.soft_upper = (float(soft_upper[0]), float(soft_upper[1]))
        if not 0.0 < zeta <= 2.0:
            raise ValueError(f"zeta must be in (0, 2], got {zeta}")
        self.zeta = float(zeta)
        #: Co-contraction of the hold, N.
        self.f_hold = min(p.f_cc_max, HOLD_TORQUE_SHARE * p.tau_motor_max / p.r_m)
        self._alpha = period / (filter_time + period)
        self.engaged = False
        self.theta_h = (0.0, 0.0)
        self._G = ((0.0, 0.0), (0.0, 0.0))
        self._v = [0.0, 0.0]

    def engage(self, theta: Sequence[float]) -> str:
        """Start holding at the measured joint angles theta (rad), clamped into the soft limits; what it holds."""
        t = [min(max(float(theta[j]), self.soft_lower[j]), self.soft_upper[j]) for j in range(2)]
        m = self.model.structure.motor_angles(self.p, t, self.f_hold)
        md = self.model.modes(t, m)
        G = md.Phi @ np.diag(2.0 * self.zeta / md.omega) @ md.Phi.T @ md.M
        self._G = ((float(G[0, 0]), float(G[0, 1])), (float(G[1, 0]), float(G[1, 1])))
        self.theta_h = (t[0], t[1])
        self._v = [0.0, 0.0]
        self.engaged = True
        return (f"the motors hold the links at theta = ({t[0]:.4f}, {t[1]:.4f}) rad, co-contraction "
                f"{self.f_hold:g} N, damping ratio {self.zeta:g} (modes {md.omega[0]:.3g}, {md.omega[1]:.3g} rad/s)")

    def release(self) -> str:
        """Stop holding (a stop the hold does not take): the set-points are no longer given; ""."""
        self.engaged = False
        return ""

    def setpoints(self, theta: Sequence[float], theta_dot: Sequence[float]) -> tuple[float, ...]:
        """The motor set-points (the structure's motors), rad, of one SYNC from the joints' measured angles
        (rad, unused but for their check) and speeds (rad/s)."""
        v, a = self._v, self._alpha
        for j in range(2):
            x = float(theta_dot[j])
            if math.isfinite(x) and math.isfinite(float(theta[j])):     # (else the speed filtered so far)
                v[j] += (x - v[j]) * a
        (g11, g12), (g21, g22) = self._G
        lo, hi, (h1, h2) = self.lower, self.upper, self.theta_h
        e1 = min(max(h1 - g11 * v[0] - g12 * v[1], lo[0]), hi[0])
        e2 = min(max(h2 - g21 * v[0] - g22 * v[1], lo[1]), hi[1])
        return tuple(self.model.structure.motor_angles(self.p, (e1, e2), self.f_hold).tolist())


def link_hold_of(hw: HardwareSpec, monitor: LimitMonitor, period: float) -> LinkHold | None:
    """The link hold of an arm (1m2b or 4m) in position mode with both joint encoders (its URDF limits and the
    monitor's soft limits of the joints), or None for any other mechanism."""
    p = hw.params
    if not isinstance(p, ArmParams) or hw.mode != "csp" or len(hw.joint_encoders) != 2:
        return None
    hard: list[tuple[float, float]] = []
    soft: list[tuple[float, float]] = []
    for enc in hw.joint_encoders:
        for ch, (lo, hi, _) in zip(monitor.channels, monitor.soft, strict=True):
            if ch.limit.name == enc.name and ch.joint >= 0:
                if ch.limit.lower is None or ch.limit.upper is None or lo is None or hi is None:
                    return None
                hard.append((ch.limit.lower, ch.limit.upper))
                soft.append((lo, hi))
    if len(hard) != 2:
        return None
    structure = STRUCTURE_4M if hw.mechanism == "arm4m" else STRUCTURE_1M2B
    return LinkHold(OvershootModel(p, ArmModel(p.urdf), structure), [h[0] for h in hard], [h[1] for h in hard],
                    [s[0] for s in soft], [s[1] for s in soft], period=period)
