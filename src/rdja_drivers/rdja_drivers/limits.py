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

Cyclic synchronous position (arm): a set-point moves at most speed_max / N times the SYNC period from the
last one sent, so the drive is never asked for more than its speed; its own servo holds the torque limit
written to 0x6072 at bring-up and the power limit.
"""

from __future__ import annotations

import math

from rdja_description.rdja.limits import limit_torque as shared_limit_torque
from rdja_drivers.hardware import DriveSpec

__all__ = ["limit_setpoint", "limit_torque"]


def limit_torque(drive: DriveSpec, tau_A: float, velocity: float, position: float) -> tuple[float, bool]:
    """(torque to send, whether a limit cut it) for an actuator-side torque command, N m."""
    tau, hits = shared_limit_torque(tau_A, velocity, tau_max=drive.tau_A_max, power_max=drive.power_max,
                                    speed_max=drive.speed_A_max, deflection=position,
                                    stroke=math.inf if drive.stroke is None else drive.stroke)
    return tau, bool(hits)


def limit_setpoint(drive: DriveSpec, target: float, last_sent: float, period: float) -> tuple[float, bool]:
    """(set-point to send, whether the speed limit cut it) for an actuator-side position command, rad."""
    step = drive.speed_A_max * period
    delta = target - last_sent
    if abs(delta) > step:
        return last_sent + math.copysign(step, delta), True
    return target, False
