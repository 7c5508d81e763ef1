"""What the master lets through to a drive: torque, speed, power and spring-stroke limits.

Cyclic synchronous torque (RDJ-DA), actuator side, with q_A and q_A' the drive's last sample:

* torque: |tau_A| <= N tau_max (eq. 46);
* power: tau_A q_A' <= P_max while motoring (eq. 47), i.e. |tau_A| <= P_max / |q_A'|; a braking torque is
  bounded by the torque limit alone;
* speed: at or above |q_A'| = speed_max / N (eq. 45) no torque that drives the actuator faster;
* stroke: at or beyond |q_A| = stroke (eq. 44, the springs of actuator 2) no torque that pushes further.

These are :func:`rdja_description.rdja.limits.limit_torque`, the one implementation the controller and the
validation share (its module states why braking is not capped by power). A non-finite command or sample
sends zero torque.

Cyclic synchronous position (arm): the set-points follow a profile at most ``fraction`` x speed_max / N
fast, whose speed changes by at most that speed over :data:`SETPOINT_RAMP_TIME` (and which slows down to
arrive at the target). The master passes the soft speed limit (``fraction`` = 1 - the driver's
``soft_limit_margin``): a set-point whose speed jumps makes the drive's servo overshoot it (6 % with the
simulated 50 Hz loop), so a set-point stepping to the hard speed would trip the hard velocity check in
normal operation; the ramped one at the soft speed keeps the motor inside it. The drive's own servo holds
the torque limit written to 0x6072 at bring-up and the power limit.
"""

from __future__ import annotations

import math

from rdja_description.rdja.limits import limit_torque as shared_limit_torque
from rdja_drivers.hardware import DriveSpec

__all__ = ["SETPOINT_RAMP_TIME", "limit_setpoint", "limit_torque"]

#: s: a position set-point's speed changes from 0 to the speed limit over this time at the most.
SETPOINT_RAMP_TIME = 0.05


def limit_torque(drive: DriveSpec, tau_A: float, velocity: float, position: float) -> tuple[float, bool]:
    """(torque to send, whether a limit cut it) for an actuator-side torque command, N m."""
    tau, hits = shared_limit_torque(tau_A, velocity, tau_max=drive.tau_A_max, power_max=drive.power_max,
                                    speed_max=drive.speed_A_max, deflection=position,
                                    stroke=math.inf if drive.stroke is None else drive.stroke)
    return tau, bool(hits)


def limit_setpoint(drive: DriveSpec, target: float, last_sent: float, period: float, fraction: float = 1.0,
                   last_velocity: float | None = None) -> tuple[float, float, bool]:
    """(set-point to send, its speed rad/s, whether the profile cut it) for an actuator-side position
    command, rad: at most ``fraction`` of the drive's speed limit; with ``last_velocity`` (the speed of the
    set-points sent so far) the speed ramps (:data:`SETPOINT_RAMP_TIME`) and slows down before the target."""
    v_max = fraction * drive.speed_A_max
    delta = target - last_sent
    if last_velocity is None:
        step = v_max * period
        if abs(delta) > step:
            return last_sent + math.copysign(step, delta), math.copysign(v_max, delta), True
        return target, delta / period, False
    dv = v_max * period / SETPOINT_RAMP_TIME
    # the speed that still stops at the target ramping down, and no faster than the speed limit
    # (stepping down by dv per SYNC covers v^2 / 2a + v T / 2 before it stops)
    half = 0.5 * dv
    v_stop = -half + math.sqrt(half * half + 2.0 * dv * abs(delta) / period)
    v_want = math.copysign(min(abs(delta) / period, v_stop, v_max), delta)
    v = min(max(v_want, last_velocity - dv), last_velocity + dv)
    if (abs(v_want) >= abs(delta) / period and abs(v - v_want) <= 1e-12) or v * period * delta >= delta * delta:
        return target, delta / period, False          # the target is reached this SYNC (never passed)
    return last_sent + v * period, v, True
