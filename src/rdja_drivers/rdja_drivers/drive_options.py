"""A drive's hold and homing in a hardware file: how the master holds its joint, and how it finds its zero.

Per drive of a hardware file (both optional):

* ``hold``: how the drive holds its position in a stop (the ``hold`` stop reaction, the start-up hold,
  ``~/halt``, the hold after a recovery), in torque mode (``mode: cst``):

  - ``csp`` (the default): CiA 402's cyclic synchronous position at the measured position: the quick stop
    (controlword 0x02) stops the motor, then the master writes 0x607A target position = 0x6064 position
    actual, 0x6060 modes of operation = 8 (read back on 0x6061) and enables operation again: the drive's
    own position loop holds the joint, whatever its Quick stop active does once the motor has stopped
    (0x605A option code 6 says only "slow down on the quick stop ramp and stay in Quick stop active": many
    drives then apply zero torque). The take-over goes back to 0x6060 = 10 with the controller's first
    torque already latched. Needs CSP (0x6502 bit 7); the default because it is the one standard means that
    holds on any such drive.
  - ``quick_stop``: the drive holds in Quick stop active with its own loop; only where its manual says so
    (the project's emulated drives do, so its hardware files name it).

  A position-mode (``csp``) hardware file's drives hold their set-point: ``quick_stop`` only.
* ``homing``: ``absolute`` (the default: the encoder's zero is known at power-up, the drive entry's
  ``zero_offset``), or the CiA 402 homing mode (0x6060 = 6) the master runs at ``~/init`` before enabling:
  ``method`` (0x6098; e.g. 35/37 the current position, 33/34 the index pulse), ``offset`` (0x607C, counts:
  0x6064 reads it at the home position), ``speed_switch`` and ``speed_zero`` (0x6099 sub 1 and 2, rad/s at
  the motor shaft), ``acceleration`` (0x609A, rad/s^2 at the motor shaft) and ``timeout`` (s).
  Units SI here; the master writes the drive's units (counts, counts/s, counts/s^2).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

from rdja_description.config_reader import YamlReader

__all__ = ["HOLDS", "HoldKind", "HomingSpec", "read_hold", "read_homing"]

HoldKind = Literal["csp", "quick_stop"]
#: The hold kinds, the default first.
HOLDS: tuple[HoldKind, ...] = ("csp", "quick_stop")

_TWO_PI = 2.0 * math.pi
_KEYS = ("method", "offset", "speed_switch", "speed_zero", "acceleration", "timeout")


@dataclass(frozen=True)
class HomingSpec:
    """A drive's CiA 402 homing (homing mode 6): the objects the master writes and how long it waits."""

    method: int                 # 0x6098 (CiA 402: 1..37; negative: the vendor's)
    offset: int = 0             # 0x607C, counts: what 0x6064 reads at the home position
    speed_switch: float = 2.0 * math.pi   # rad/s at the motor shaft (0x6099 sub 1)
    speed_zero: float = 2.0 * math.pi     # rad/s at the motor shaft (0x6099 sub 2)
    acceleration: float = 8.0 * math.pi   # rad/s^2 at the motor shaft (0x609A)
    timeout: float = 30.0       # s for the homing to complete

    def counts_per_s(self, speed: float, counts_per_rev: int) -> int:
        """A speed (rad/s) or acceleration (rad/s^2) at the motor shaft in the drive's counts (at least 1)."""
        return max(1, round(speed / _TWO_PI * counts_per_rev))

    def describe(self) -> str:
        return f"homing method {self.method} (0x6098), home offset {self.offset} counts (0x607C)"


def read_hold(r: YamlReader, key: str, mode: str) -> HoldKind:
    """The drive's ``hold`` (absent: ``csp`` in torque mode, ``quick_stop`` in position mode)."""
    if not r.has(key):
        return "csp" if mode == "cst" else "quick_stop"
    value = r.text(key, HOLDS)
    if mode != "cst" and value != "quick_stop":
        raise r.fail(key, "a position-mode (csp) drive holds its set-point: only quick_stop")
    return "csp" if value == "csp" else "quick_stop"


def read_homing(r: YamlReader, key: str) -> HomingSpec | None:
    """The drive's ``homing``: None for ``absolute`` (or absent), else its homing mode's figures."""
    if not r.has(key):
        return None
    raw = r.raw(key, whole=False)
    if raw == "absolute":
        r.raw(key)
        return None
    if not isinstance(raw, dict):
        raise r.fail(key, f"must be 'absolute' or a mapping of {', '.join(_KEYS)}, got {raw!r}")
    method = r.raw(f"{key}.method")
    if isinstance(method, bool) or not isinstance(method, int) or not (-128 <= method <= 37 and method != 0):
        raise r.fail(f"{key}.method", f"must be a CiA 402 homing method (1..37, or -128..-1: the vendor's), "
                     f"got {method!r}")
    d = HomingSpec(method)
    offset = r.raw(f"{key}.offset") if r.has(f"{key}.offset") else 0
    if isinstance(offset, bool) or not isinstance(offset, int) or not -(2**31) <= offset < 2**31:
        raise r.fail(f"{key}.offset", f"must be an int32 count (0x607C), got {offset!r}")

    def pos(name: str, default: float, high: float | None = None) -> float:
        k = f"{key}.{name}"
        return r.number(k, low=0.0, strict=True, high=high) if r.has(k) else default

    return HomingSpec(method=method, offset=offset, speed_switch=pos("speed_switch", d.speed_switch),
                      speed_zero=pos("speed_zero", d.speed_zero), acceleration=pos("acceleration", d.acceleration),
                      timeout=pos("timeout", d.timeout, high=600.0))
