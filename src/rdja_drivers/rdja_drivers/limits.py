"""What the master lets through to a drive: torque, speed, power and spring-stroke limits.

Cyclic synchronous torque (RDJ-DA), actuator side, with q_A and q_A' the drive's last sample:

* torque: |tau_A| <= N tau_max (eq. 46);
* power: |tau_A q_A'| <= P_max (eq. 47), i.e. |tau_A| <= P_max / |q_A'|;
* speed: at or above |q_A'| = speed_max / N (eq. 45) no torque that drives the actuator faster;
* stroke: at or beyond |q_A| = stroke (eq. 44, the springs of actuator 2) no torque that pushes further.

Cyclic synchronous position (arm): a set-point moves at most speed_max / N times the SYNC period from the
last one sent, so the drive is never asked for more than its speed; its own servo holds the torque limit
written to 0x6072 at bring-up and the power limit.
"""

from __future__ import annotations

import math

from rdja_drivers.hardware import DriveSpec

__all__ = ["limit_setpoint", "limit_torque"]


def limit_torque(drive: DriveSpec, tau_A: float, velocity: float, position: float) -> tuple[float, bool]:
    """(torque to send, whether a limit cut it) for an actuator-side torque command, N m."""
    limited = False
    tau = tau_A
    cap = drive.tau_A_max
    speed = abs(velocity)
    if speed > 0.0:
        cap = min(cap, drive.power_max / speed)
    if abs(tau) > cap:
        tau = math.copysign(cap, tau)
        limited = True
    if speed >= drive.speed_A_max and tau * velocity > 0.0:
        tau = 0.0
        limited = True
    if drive.stroke is not None and abs(position) >= drive.stroke and tau * position > 0.0:
        tau = 0.0
        limited = True
    return tau, limited


def limit_setpoint(drive: DriveSpec, target: float, last_sent: float, period: float) -> tuple[float, bool]:
    """(set-point to send, whether the speed limit cut it) for an actuator-side position command, rad."""
    step = drive.speed_A_max * period
    delta = target - last_sent
    if abs(delta) > step:
        return last_sent + math.copysign(step, delta), True
    return target, False
