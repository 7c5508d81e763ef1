"""The CiA 402 state machine of an emulated drive: controlword -> state, the fault path, the statusword.

The controlword steps the state by :func:`rdja_drivers.cia402.device_transition` (CiA 402
transitions 2-12, 15, 16). A fault takes the path of the drive's profile: ``direct`` puts the drive in
Fault at once (the project's drive); ``reaction`` passes through Fault reaction active (transition 13,
statusword x0xx 1111) for the profile's ``fault_reaction_time``, the motor braked if it was powered,
then Fault (transition 14). The error code (0x603F) and the error register (0x1001) hold the fault
until a fault reset (transition 15, a rising edge of controlword bit 7) clears it.

The statusword: the state's bits, voltage enabled (4) and remote (9) always, bit 12 "drive follows the
command value" in operation enabled in CST/CSP, and in homing mode the homing bits 10, 12, 13 (CiA 402's
homing statusword).
"""

from __future__ import annotations

from rdja_drivers.cia402 import DriveState, device_transition, statusword_of
from rdja_drivers.sim.profile import DriveProfile

__all__ = ["DriveStateMachine"]

_ENABLED = DriveState.OPERATION_ENABLED
_QUICK_STOP = DriveState.QUICK_STOP_ACTIVE
_REACTION = DriveState.FAULT_REACTION_ACTIVE
_FAULT = DriveState.FAULT
_FOLLOWING_MODES = frozenset((8, 10))           # csp, cst: bit 12 "following the command value"
_HOMING = 6

ERR_REG_GENERIC = 0x01


class DriveStateMachine:
    """One drive's CiA 402 state, controlword, error code and error register (see the module)."""

    def __init__(self, profile: DriveProfile) -> None:
        self.reaction = profile.fault == "reaction"
        self.reaction_time = profile.fault_reaction_time
        self.reset()

    def reset(self) -> None:
        """After power-up or an application reset (NMT reset node)."""
        self.state = DriveState.SWITCH_ON_DISABLED
        self.controlword = 0
        self.error_code = 0                  # 0x603F
        self.error_register = 0              # 0x1001
        self.braking = False                 # in Fault reaction active: the motor was powered, it is braked
        self._reaction_end = 0.0             # s: Fault reaction active ends (-> Fault)
        self._sw_key: tuple[DriveState, int, int] | None = None
        self._sw = 0

    @property
    def powered(self) -> bool:
        """Whether the power stage drives the motor (operation enabled, quick stop active, braking in a fault
        reaction)."""
        state = self.state
        return state is _ENABLED or state is _QUICK_STOP or (state is _REACTION and self.braking)

    def statusword(self, mode: int, homing_bits: int = 0) -> int:
        """0x6041 in the mode ``mode`` (0x6061) with the homing bits of homing mode (see the module)."""
        key = (self.state, mode, homing_bits)
        if key != self._sw_key:              # it changes with these only
            sw = statusword_of(self.state, following=mode in _FOLLOWING_MODES, warning=False)
            self._sw = sw | homing_bits if mode == _HOMING else sw
            self._sw_key = key
        return self._sw

    def command(self, cw: int) -> DriveState:
        """Take controlword ``cw``; the state before it. A fault reset clears the error code and register."""
        before = self.state
        self.state = device_transition(before, cw, self.controlword)
        self.controlword = cw
        if before is _FAULT and self.state is not _FAULT:
            self.error_code = 0
            self.error_register = 0
        return before

    def power_off(self) -> None:
        """The power stage off by the drive itself (NMT operational left): a powered drive is disabled."""
        if self.state is _ENABLED or self.state is _QUICK_STOP:
            self.state = DriveState.SWITCH_ON_DISABLED

    def fault(self, code: int, register: int, t: float) -> None:
        """A fault at ``t`` with error code ``code`` (0x603F) and error register bits ``register``: Fault, or
        Fault reaction active first (a fault during a fault reaction does not restart it)."""
        self.error_code = code
        self.error_register = register | ERR_REG_GENERIC
        if not self.reaction:
            self.state = _FAULT
            return
        if self.state is not _REACTION:
            self.braking = self.powered
            self._reaction_end = t + self.reaction_time
            self.state = _REACTION

    def advance(self, t: float) -> bool:
        """The automatic transitions due at ``t`` (Fault reaction active -> Fault); whether the state changed."""
        if self.state is _REACTION and t >= self._reaction_end:
            self.state = _FAULT
            self.braking = False
            return True
        return False

    def shift(self, gap: float) -> None:
        """Move the fault reaction's timer on by ``gap`` s (the simulation skipped that much time)."""
        self._reaction_end += gap
