"""The motor and spring limits of eq. 44-47, one rule for every caller (controller, driver, validation).

Per actuator, all quantities on one side of its gear (motor side: tau_m, q_m'; or actuator side:
tau_A = N tau_m, q_A' = q_m' / N, the power tau q' being the same on both):

* spring stroke (eq. 44): at or beyond ``|deflection| >= stroke`` no torque that pushes the spring further
  (tau deflection > 0) — the torque becomes 0; a torque pulling back passes;
* motor speed (eq. 45): at or above ``|speed| >= speed_max`` no torque that drives the motor faster
  (tau speed > 0) — the torque becomes 0; a braking torque passes;
* motor torque (eq. 46): ``|tau| <= tau_max``, clipped keeping the sign;
* motor power (eq. 47): ``tau speed <= P_max`` **while motoring** (tau speed > 0): a motoring torque is
  clipped to P_max / |speed|. **A braking torque (tau speed < 0) is bounded by the torque limit only.**

The braking rule. [RDJ-DA] eq. 47 bounds |P| at the design stage, for sinusoidal load cycles whose
motoring and braking peaks are alike; at run time the two directions differ physically. The 50 W rating
of the joint's brushless DC motors bounds the power the motor delivers to the load; the heat in the
winding is I² R with I = tau / k_t, the same for a braking as for a motoring torque, so the thermal
bound on braking is the torque limit (eq. 46). While braking the back-EMF opposes the current and the
drive takes power in (regeneration into the DC link, which the drive's shunt handles), so braking draws
nothing from the supply's power budget. And capping a braking torque by P_max / |speed| would feed back
the wrong way: the faster a load drives the joint, the less it could be braked, so a load beyond the
motors' power would speed the joint up without bound, while any braking torque takes energy out of it.
Hence motoring is capped by power and torque, braking by torque alone. The validation of a recording
checks the motoring power against P_max (:func:`motoring_power`) for the same reason.

Pure functions of plain floats (no numpy, no ROS), cheap enough for the driver's per-sample check.
A non-finite input gives zero torque and the hit ``"non-finite"``: nothing unchecked reaches a drive.
"""

from __future__ import annotations

import math

from rdja_description.fast import all_finite

__all__ = ["NON_FINITE", "POWER", "SPEED", "STROKE", "limit_torque", "motoring_power", "torque_power_clip"]

STROKE = "stroke"
SPEED = "speed"
POWER = "torque/power"
NON_FINITE = "non-finite"


def torque_power_clip(tau: float, speed: float, tau_max: float, power_max: float) -> float:
    """``tau`` clipped to +-tau_max (eq. 46) and, while motoring (tau speed > 0), to P_max / |speed| (eq. 47)."""
    # min(max(tau, -tau_max), tau_max), comparison for comparison, without the builtins' calls
    c = -tau_max if tau < -tau_max else tau
    c = tau_max if tau_max < c else c
    if c * speed > power_max:
        c = power_max / speed
    return c


def limit_torque(tau: float, speed: float, *, tau_max: float, power_max: float, speed_max: float,
                 deflection: float = 0.0, stroke: float = math.inf) -> tuple[float, tuple[str, ...]]:
    """(torque within eq. 44-47, the limits it met: ``STROKE``, ``SPEED``, ``POWER``, ``NON_FINITE``).

    ``tau`` N m and ``speed`` rad/s on one side of the gear with ``tau_max``, ``power_max`` (W) and
    ``speed_max`` on the same side; ``deflection`` and ``stroke`` the spring's deflection and its limit,
    rad (``inf``: no spring). A torque within every limit is returned unchanged (the same float).
    """
    if not all_finite((tau, speed, deflection)):
        return 0.0, (NON_FINITE,)
    hits: tuple[str, ...] = ()
    if tau * deflection > 0.0 and abs(deflection) >= stroke:
        tau = 0.0
        hits = (STROKE,)
    if tau * speed > 0.0 and abs(speed) >= speed_max:
        tau = 0.0
        hits += (SPEED,)
    c = torque_power_clip(tau, speed, tau_max, power_max)
    if c != tau:
        hits += (POWER,)
    return c, hits


def motoring_power(tau: float, speed: float) -> float:
    """The power a motor delivers, W: tau speed while motoring, 0 while braking (which eq. 47 does not bound)."""
    p = tau * speed
    return p if p > 0.0 else 0.0
