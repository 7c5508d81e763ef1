"""The driver's hold on /diagnostics: the one definition of the hold's keys in its ``safety`` status.

In a composed process a controller gets the driver's hold with every sample (:attr:`rdja_msgs_py.loop.Sample.hold`).
In separate processes it travels on /diagnostics: the driver writes it into its ``<node>: safety`` status
with :func:`hold_values` (``rdja_drivers.node.safety.safety_status``), and a controller reads it back into a
:class:`~rdja_msgs_py.loop.DriveHold` with :func:`read_hold`. Both sides use the names below and nothing
else; :data:`KEYS` says what each value means (``make docs`` writes it into the diagnostics reference).

The status's ``hardware_id`` is the driver's hardware file and its message says why the drives hold. A
controller follows only its own driver's status: the one whose ``node`` is the driver it commands
(``rdja_control.nodes.driver_watch``), so a second stack on the same domain cannot make it hold.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from rdja_msgs_py.loop import DriveHold

__all__ = ["FAULT", "HALTED", "HOLDING", "KEYS", "NODE", "NO_FAULT", "SAFETY", "STOP_REACTION", "DriverHold",
           "hold_values", "read_hold", "safety_status_name"]

#: The suffix of the driver's safety status name: ``<driver name>: safety``.
SAFETY = "safety"
FAULT = "fault"
HALTED = "halted"
HOLDING = "holding"
STOP_REACTION = "stop_reaction"
NODE = "node"
#: The value of :data:`FAULT` without a fault stop.
NO_FAULT = "none"

#: The hold's values of the safety status, in the order the driver writes them, and what each means.
KEYS: dict[str, str] = {
    FAULT: f"the latched fault stop's cause, `{NO_FAULT}` without one",
    HALTED: "`True` during a halt (`~/halt` until `~/recover`)",
    HOLDING: "`True` while the drives hold by themselves after a recovery (until a fresh command answers a "
             "sample taken after it) or from the first enable until the first command",
    STOP_REACTION: "`hold` or `limp`: what the drives do on a stop of timing, limits or a lost controller",
    NODE: "the driver's fully qualified node name (`/can_motor_driver`, `/left/can_motor_driver`): a controller "
          "follows only the status of the driver it commands",
}

_SUFFIX = f": {SAFETY}"


def safety_status_name(driver: str) -> str:
    """The name of the safety status of the driver named ``driver``."""
    return driver + _SUFFIX


def hold_values(fault: str, halted: bool, holding: bool, stop_reaction: str, node: str) -> dict[str, object]:
    """The hold's values of a safety status (``fault``: the fault stop's cause, "" without one)."""
    return {FAULT: fault or NO_FAULT, HALTED: halted, HOLDING: holding, STOP_REACTION: stop_reaction, NODE: node}


@dataclass(frozen=True)
class DriverHold:
    """A driver's hold read from /diagnostics: the driver's fully qualified node name and the hold."""

    node: str
    hold: DriveHold


def read_hold(status: Any) -> DriverHold | None:
    """The hold of a driver's safety status (a ``diagnostic_msgs/DiagnosticStatus``); None for any other
    status. ``reason`` is the status's message while the drives hold, "" while they follow commands."""
    if not status.name.endswith(_SUFFIX):
        return None
    values = {kv.key: kv.value for kv in status.values}
    if STOP_REACTION not in values:
        return None
    holding = (values.get(FAULT, NO_FAULT) != NO_FAULT or values.get(HALTED) == str(True)
               or values.get(HOLDING) == str(True))
    return DriverHold(values.get(NODE, ""), DriveHold(
        holding=holding, reason=(status.message or "holding") if holding else "", stop_reaction=values[STOP_REACTION],
        hardware_id=status.hardware_id))
