"""Stop reactions (ISO 10218 / IEC 60204-1 stop categories) and the sanity of command stamps.

Two reactions, one a parameter of the driver for each kind of fault:

* ``hold`` (category 2, controlled stop with power kept): every drive goes to CiA 402 *quick stop
  active* (controlword 0x02) with quick stop option 6 (0x605A: stay in quick stop active) and holds the
  position where the stop began with its own position loop, needing no host; a loaded joint stays where
  it is. A torque-mode drive whose hardware entry says ``hold: csp`` (the default) is then switched to
  cyclic synchronous position at its measured position and enabled again (:mod:`rdja_drivers.master.hold`),
  as CiA 402 does not say that quick stop active holds. The default for timing-watchdog, limit and
  controller-loss (command timeout) faults; in torque mode it is also how the drives start: the first
  enable holds until the first command, for a controller not there yet is a controller lost (with ``limp``
  they apply zero torque until then).
* ``limp`` (category 0, power removed): every drive goes to *switch on disabled* (controlword 0x00,
  disable voltage): the power stage is off and the joint is free. For a person who must be released from
  the joint, and the default for drive faults (EMCY, a drive in Fault, a drive that stopped answering),
  where a drive's own loop can no longer be trusted.

Only ``~/recover`` (or ``~/init``) leaves a stop. After it the drives are enabled again but keep holding
(:data:`RESUME_HOLD`) until a command answering a sample taken after the recovery arrives, so the
controller takes over from the held pose, not from whatever it last computed.
"""

from __future__ import annotations

import math
from typing import Literal

from rdja_drivers.cia402 import DriveState

__all__ = ["REACTIONS", "StopReaction", "stamp_reason", "stop_target"]

StopReaction = Literal["hold", "limp"]
REACTIONS: tuple[StopReaction, ...] = ("hold", "limp")

#: Stamps before this (2001-09-09, 1e9 s since 1970) are not a wall clock: a stamp left at 0, or garbage.
EPOCH_FLOOR = 1.0e9


def stop_target(reaction: str) -> DriveState:
    """The CiA 402 state a stop reaction sends the drives to."""
    if reaction == "hold":
        return DriveState.QUICK_STOP_ACTIVE
    if reaction == "limp":
        return DriveState.SWITCH_ON_DISABLED
    raise ValueError(f"stop reaction must be one of {', '.join(REACTIONS)}, got {reaction!r}")


def stamp_reason(stamp: float, now: float, max_age: float, max_ahead: float, *, wall_clock: bool) -> str:
    """Why a command stamped ``stamp`` (s) cannot be applied at the driver's time ``now`` (s); "" if it can.

    Refused: a stamp not finite; in wall clock one before 2001 (a zero stamp, 1970); one more than
    ``max_age`` s older or ``max_ahead`` s newer than the driver's clock (2^31 s, another clock)."""
    if not math.isfinite(stamp):
        return f"stamp {stamp} s is not finite"
    if wall_clock and stamp < EPOCH_FLOOR:
        return f"stamp {stamp:.9g} s is not a wall-clock time (before 2001; an unset stamp is 0)"
    if stamp < now - max_age:
        return f"stamp {stamp:.9g} s is {now - stamp:.3g} s older than the driver's clock (at most {max_age:g} s)"
    if stamp > now + max_ahead:
        return f"stamp {stamp:.9g} s is {stamp - now:.3g} s ahead of the driver's clock (at most {max_ahead:g} s)"
    return ""
