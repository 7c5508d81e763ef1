"""The CiA 402 drive state machine: statusword, controlword, the device's transitions and the master's steps.

States (statusword bits 6, 5, 3, 2, 1, 0, mask per CiA 402):

    Not ready to switch on   x0xx 0000   Switch on disabled   x1xx 0000
    Ready to switch on       x01x 0001   Switched on          x01x 0011
    Operation enabled        x01x 0111   Quick stop active    x00x 0111
    Fault reaction active    x0xx 1111   Fault                x0xx 1000

Commands (controlword bits 7, 3, 2, 1, 0): shutdown 0x06, switch on 0x07, switch on + enable operation
0x0F, disable voltage 0x00 (bit 1 clear), quick stop 0x02 (bit 2 clear), disable operation 0x07, enable
operation 0x0F, fault reset 0x80 (a rising edge of bit 7). The master brings a drive up with
0x06 → 0x07 → 0x0F and clears a fault with 0x80 (:func:`controlword_towards`); the drive emulator steps
with :func:`device_transition`.
"""

from __future__ import annotations

from enum import Enum

__all__ = [
    "CW_DISABLE_OPERATION",
    "CW_DISABLE_VOLTAGE",
    "CW_ENABLE_OPERATION",
    "CW_FAULT_RESET",
    "CW_QUICK_STOP",
    "CW_SHUTDOWN",
    "CW_SWITCH_ON",
    "STATE_OF_LOW_BITS",
    "DriveState",
    "controlword_towards",
    "decode_statusword",
    "device_transition",
    "statusword_of",
]

CW_SHUTDOWN = 0x06
CW_SWITCH_ON = 0x07
CW_DISABLE_OPERATION = 0x07
CW_ENABLE_OPERATION = 0x0F
CW_DISABLE_VOLTAGE = 0x00
CW_QUICK_STOP = 0x02
CW_FAULT_RESET = 0x80

SW_VOLTAGE_ENABLED = 0x0010
SW_REMOTE = 0x0200
SW_FOLLOWS_COMMAND = 0x1000   # CST/CSP: bit 12, the drive follows the command value


class DriveState(Enum):
    """CiA 402 power drive system states."""

    NOT_READY_TO_SWITCH_ON = "not ready to switch on"
    SWITCH_ON_DISABLED = "switch on disabled"
    READY_TO_SWITCH_ON = "ready to switch on"
    SWITCHED_ON = "switched on"
    OPERATION_ENABLED = "operation enabled"
    QUICK_STOP_ACTIVE = "quick stop active"
    FAULT_REACTION_ACTIVE = "fault reaction active"
    FAULT = "fault"

    def __str__(self) -> str:
        return self.value


_STATE_BITS: dict[DriveState, int] = {
    DriveState.NOT_READY_TO_SWITCH_ON: 0x0000,
    DriveState.SWITCH_ON_DISABLED: 0x0040,
    DriveState.READY_TO_SWITCH_ON: 0x0021,
    DriveState.SWITCHED_ON: 0x0023,
    DriveState.OPERATION_ENABLED: 0x0027,
    DriveState.QUICK_STOP_ACTIVE: 0x0007,
    DriveState.FAULT_REACTION_ACTIVE: 0x000F,
    DriveState.FAULT: 0x0008,
}


def _decode(sw: int) -> DriveState:
    """The state a statusword reports (bits 0-3, 5 and 6 decide it)."""
    if sw & 0x4F == 0x00:
        return DriveState.NOT_READY_TO_SWITCH_ON
    if sw & 0x4F == 0x40:
        return DriveState.SWITCH_ON_DISABLED
    if sw & 0x4F == 0x0F:
        return DriveState.FAULT_REACTION_ACTIVE
    if sw & 0x4F == 0x08:
        return DriveState.FAULT
    low = sw & 0x6F
    if low == 0x21:
        return DriveState.READY_TO_SWITCH_ON
    if low == 0x23:
        return DriveState.SWITCHED_ON
    if low == 0x27:
        return DriveState.OPERATION_ENABLED
    if low == 0x07:
        return DriveState.QUICK_STOP_ACTIVE
    # Bit patterns CiA 402 leaves undefined: report what the fault bit says.
    return DriveState.FAULT if sw & 0x08 else DriveState.NOT_READY_TO_SWITCH_ON


#: The state of each value of the statusword's bits 0-3, 5 and 6 (``sw & 0x6F``), the only bits that decide it.
_STATE_OF_LOW_BITS = tuple(_decode(low) for low in range(0x70))
#: (The same table, for the master's per-SYNC decoding: ``STATE_OF_LOW_BITS[sw & 0x6F]``.)
STATE_OF_LOW_BITS = _STATE_OF_LOW_BITS


def decode_statusword(sw: int) -> DriveState:
    """The state a statusword reports (the master decodes one per drive and SYNC: a table look-up)."""
    return _STATE_OF_LOW_BITS[sw & 0x6F]


def statusword_of(state: DriveState, *, voltage: bool = True, remote: bool = True, following: bool = False,
                  warning: bool = False) -> int:
    """The statusword a drive in ``state`` reports (bit 4 voltage enabled, 7 warning, 9 remote, 12 following)."""
    sw = _STATE_BITS[state]
    if voltage and state is not DriveState.NOT_READY_TO_SWITCH_ON:
        sw |= SW_VOLTAGE_ENABLED
    if warning:
        sw |= 0x0080
    if remote:
        sw |= SW_REMOTE
    if following and state is DriveState.OPERATION_ENABLED:
        sw |= SW_FOLLOWS_COMMAND
    return sw


def device_transition(state: DriveState, cw: int, previous_cw: int) -> DriveState:
    """The drive's state after it receives controlword ``cw`` (transitions 2-12, 15, 16 of CiA 402).

    Fault reset acts on the rising edge of bit 7 only. Quick stop active goes back to operation enabled on
    enable operation (quick stop option codes 5-8: the drive stays in quick stop active until told).
    """
    if state is DriveState.FAULT:
        if cw & 0x80 and not previous_cw & 0x80:
            return DriveState.SWITCH_ON_DISABLED          # 15
        return state
    if state in (DriveState.NOT_READY_TO_SWITCH_ON, DriveState.FAULT_REACTION_ACTIVE):
        return state                                      # automatic transitions only
    if cw & 0x80:
        return state                                      # fault reset outside Fault: ignored
    if not cw & 0x02:                                     # disable voltage: 7, 9, 10, 12
        return DriveState.SWITCH_ON_DISABLED
    if not cw & 0x04:                                     # quick stop: 7, 10, 11
        if state is DriveState.OPERATION_ENABLED:
            return DriveState.QUICK_STOP_ACTIVE
        if state in (DriveState.READY_TO_SWITCH_ON, DriveState.SWITCHED_ON):
            return DriveState.SWITCH_ON_DISABLED
        return state
    low = cw & 0x0F
    if low in (0x06, 0x0E):                               # shutdown: 2, 6, 8
        if state in (DriveState.SWITCH_ON_DISABLED, DriveState.SWITCHED_ON, DriveState.OPERATION_ENABLED):
            return DriveState.READY_TO_SWITCH_ON
        return state
    if low == 0x07:                                       # switch on (3) / disable operation (5)
        if state in (DriveState.READY_TO_SWITCH_ON, DriveState.OPERATION_ENABLED):
            return DriveState.SWITCHED_ON
        return state
    if low == 0x0F:                                       # enable operation: 3+4, 4, 16
        if state in (DriveState.READY_TO_SWITCH_ON, DriveState.SWITCHED_ON, DriveState.QUICK_STOP_ACTIVE):
            return DriveState.OPERATION_ENABLED
        return state
    return state


def controlword_towards(state: DriveState, target: DriveState) -> int | None:
    """The controlword that moves a drive from ``state`` one step towards ``target``; None: wait.

    Targets: OPERATION_ENABLED (0x06 → 0x07 → 0x0F, a Fault first cleared by 0x80), READY_TO_SWITCH_ON
    (shutdown, 0x06: power off), SWITCH_ON_DISABLED (disable voltage, 0x00), QUICK_STOP_ACTIVE (0x02).
    A drive in Fault is reset only when the target is operation enabled (``~/recover``). The fault reset
    acts on a rising edge of bit 7: a master that repeats an unanswered 0x80 sends 0x00 before it.
    """
    if state in (DriveState.NOT_READY_TO_SWITCH_ON, DriveState.FAULT_REACTION_ACTIVE):
        return None
    if target is DriveState.OPERATION_ENABLED:
        if state is DriveState.FAULT:
            return CW_FAULT_RESET
        return {
            DriveState.SWITCH_ON_DISABLED: CW_SHUTDOWN,
            DriveState.READY_TO_SWITCH_ON: CW_SWITCH_ON,
            DriveState.SWITCHED_ON: CW_ENABLE_OPERATION,
            DriveState.QUICK_STOP_ACTIVE: CW_ENABLE_OPERATION,
            DriveState.OPERATION_ENABLED: CW_ENABLE_OPERATION,
        }[state]
    if state is DriveState.FAULT:
        return None
    if target is DriveState.READY_TO_SWITCH_ON:
        if state is DriveState.QUICK_STOP_ACTIVE:
            return CW_DISABLE_VOLTAGE                     # 12, then 2
        return CW_SHUTDOWN
    if target is DriveState.SWITCH_ON_DISABLED:
        return CW_DISABLE_VOLTAGE
    if target is DriveState.QUICK_STOP_ACTIVE:
        return CW_QUICK_STOP
    raise ValueError(f"the master does not steer drives to {target}")
