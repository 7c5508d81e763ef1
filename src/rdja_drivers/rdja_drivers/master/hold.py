"""The CSP hold: a torque-mode drive held by its own position loop in cyclic synchronous position.

CiA 402 does not say what a drive does in Quick stop active once its quick stop ramp has stopped the
motor (0x605A option code 6: "slow down on the quick stop ramp and stay in Quick stop active"): many apply
zero torque, and a loaded joint falls. So a drive whose hardware entry says ``hold: csp`` (the default in
torque mode, :mod:`rdja_drivers.drive_options`) is held by the standard means every CSP drive has: when the
drive states want it held (target Quick stop active: the ``hold`` stop reaction, ``~/halt``, the start-up
hold, the hold after a recovery), :class:`PositionHold`

1. lets the quick stop (controlword 0x02) stop the motor: it waits for Quick stop active and the motor at
   standstill (below ``STANDSTILL`` at the shaft), no longer slowing down (a load the ramp cannot brake
   to standstill), or ``STOP_TIME`` s;
2. writes, by SDO off the cycle (:class:`~rdja_drivers.master.worker.SdoWorker`), 0x607A target position =
   the measured 0x6064, then 0x6060 = 8 with 0x6061 read back;
3. steers the drive's controlword to enable operation (0x0F, transition 16 from Quick stop active): the
   drive holds the measured position with its own position loop (:attr:`PositionHold.overrides`: the
   controlword's target instead of the drive states' Quick stop active).

Enabled into a hold (the start-up hold, a recovery), the drive is switched to CSP at its measured position
before it is enabled (:meth:`PositionHold.prepare`), so that it is never at zero torque. The take-over
(the drive states' target back to operation enabled, with the controller's first command): once that
command's torque has gone out with a SYNC (the drive latched it), 0x6060 = 10 is written: the drive
applies that torque at once, no zero-torque moment in between (bumpless). A hold left otherwise (limp,
power off, a fault) switches the drive back to CST (0x6060 = 10) while it is off; before any enable
:meth:`PositionHold.restore_modes` makes sure every drive is in the hardware's mode. A mode switch that
fails is returned (:meth:`PositionHold.observe`) for a stop naming the drive and both modes.

Each drive's phase is written by the cycle thread (:meth:`observe`) or, while a job of it runs
(``SWITCHING``, ``RELEASING_SENT``, ``RESTORING``), by that job only.
"""

from __future__ import annotations

import math
import threading
from collections.abc import Callable
from enum import Enum
from typing import TypeVar

from rdja_drivers.cia402 import DriveState
from rdja_drivers.master.bus import MasterError
from rdja_drivers.master.drive import Drive
from rdja_drivers.master.report import Reporter
from rdja_drivers.master.sdo_client import SdoClient, mode_name
from rdja_drivers.master.worker import SdoWorker

__all__ = ["CSP_MODE", "CST_MODE", "Phase", "PositionHold"]

CSP_MODE = 8
CST_MODE = 10
_A = TypeVar("_A")
_ENABLED = DriveState.OPERATION_ENABLED
_QUICK_STOP = DriveState.QUICK_STOP_ACTIVE


class Phase(Enum):
    """Where a drive is in its CSP hold."""

    NONE = "none"                       # in the hardware's mode, not held by CSP
    PREPARED = "prepared"               # switched to CSP before an enable into the hold
    STOPPING = "stopping"               # quick stop: waiting for the motor to stop
    SWITCHING = "switching"             # 0x607A, 0x6060 = 8 being written (a job)
    HELD = "held"                       # in CSP at the measured position, enable operation
    RELEASING = "releasing"             # the take-over: waiting for the command's torque to be latched
    RELEASING_SENT = "releasing (cst)"  # 0x6060 = 10 being written (a job)
    RESTORING = "restoring"             # left otherwise: 0x6060 = 10 being written (a job)
    FAILED = "failed"                   # a switch failed (reported; restore_modes tries again)


class PositionHold:
    """The CSP hold of the drives whose hardware entry says ``hold: csp`` (see the module)."""

    #: |speed| at the motor shaft below which the quick stop has stopped the motor, rad/s.
    STANDSTILL = 2.0
    #: s the quick stop ramp is given at most before the drive is held in CSP wherever it is.
    STOP_TIME = 0.05

    def __init__(self, drives: list[Drive], sdo: SdoClient, worker: SdoWorker, reporter: Reporter, *,
                 torque_mode: bool, state_timeout: float) -> None:
        self._drives = drives
        self._sdo = sdo
        self._worker = worker
        self._reporter = reporter
        self.state_timeout = state_timeout
        #: The drives held in CSP (an empty tuple: the cycle never calls this object).
        self.indices = tuple(i for i, d in enumerate(drives) if torque_mode and d.spec.hold == "csp")
        n = len(drives)
        #: The controlword's target instead of the drive states' (None: theirs): HELD drives enable operation.
        self.overrides: list[DriveState | None] = [None] * n
        self.phase = [Phase.NONE] * n
        self.in_csp = [False] * n            # the drive runs CSP (its mode as the master last set it)
        self._since = [0.0] * n              # s: the quick stop began
        self._speed = [math.inf] * n         # rad/s at the shaft: the last speed seen while stopping
        self._failures: list[str] = []       # failed switches, for a stop
        self._steered = 0                    # overrides set
        self._lock = threading.Lock()        # (overrides are set from the cycle, the worker and the steps)

    # ---------------------------------------------------------------------------- the cycle's side

    def steer(self, targets: list[DriveState]) -> list[DriveState]:
        """The controlword targets of this SYNC: the drive states' ``targets``, HELD drives enable operation."""
        if not self._steered:
            return targets
        return [t if o is None else o for t, o in zip(targets, self.overrides, strict=True)]

    def observe(self, targets: list[DriveState], now: float) -> str | None:
        """Once a SYNC after the read (at ``now``, s): each drive's hold moved on by its target and what it
        reported; a failed switch as text for a stop (or None)."""
        drives, phase = self._drives, self.phase
        for i in self.indices:
            ph = phase[i]
            t = targets[i]
            d = drives[i]
            if ph is Phase.NONE:
                if t is _QUICK_STOP:
                    phase[i] = Phase.STOPPING
                    self._since[i] = now
                    self._speed[i] = math.inf
            elif ph is Phase.STOPPING:
                if t is not _QUICK_STOP:
                    phase[i] = Phase.NONE
                elif d.state is _QUICK_STOP and d.sampled:
                    speed = abs(d.velocity) * d.spec.gear_ratio
                    if speed < self.STANDSTILL or speed >= self._speed[i] or now - self._since[i] > self.STOP_TIME:
                        phase[i] = Phase.SWITCHING
                        raw = d.raw if d.raw is not None else 0          # 0x6064 as the drive counts it
                        self._worker.submit(self._job(self._to_csp, i, d, raw))
                    self._speed[i] = speed
            elif ph is Phase.PREPARED:
                if t is _QUICK_STOP and d.state is _ENABLED:
                    self._hold(i, d)
                elif t is not _ENABLED and t is not _QUICK_STOP:
                    self._restore(i, d)
            elif ph is Phase.FAILED and not self.in_csp[i]:
                if t is not _QUICK_STOP:     # (it held by its quick stop; the stop is over)
                    phase[i] = Phase.NONE
            elif ph is Phase.HELD or ph is Phase.FAILED:
                if t is _ENABLED:
                    phase[i] = Phase.RELEASING
                    self._override(i, None)
                    d.arm(False)            # armed again by the set-point of the command that released it
                elif t is not _QUICK_STOP:
                    self._override(i, None)
                    self._restore(i, d)
            elif ph is Phase.RELEASING:
                if t is _QUICK_STOP:         # held again before the take-over: as it was
                    self._hold(i, d)
                elif t is not _ENABLED:
                    self._restore(i, d)
                elif d.armed:                # the command's torque latched: CST now applies it
                    phase[i] = Phase.RELEASING_SENT
                    self._worker.submit(self._job(self._to_cst, i, d, True))
        if self._failures:
            failures, self._failures = self._failures, []
            return "; ".join(failures)
        return None

    # ----------------------------------------------------------------------- the steps' side

    def held(self, i: int) -> bool:
        """Whether drive ``i`` holds in CSP now (enabled, at its target)."""
        return self.phase[i] is Phase.HELD

    def before_enable(self, will_hold: bool) -> None:
        """Before an enable: into the hold (``will_hold``: :meth:`prepare`), or into the hardware's mode
        (:meth:`restore_modes`)."""
        if will_hold:
            self.prepare()
        else:
            self.restore_modes()

    def reached(self, i: int, d: Drive, target: DriveState) -> bool:
        """Whether drive ``d`` (index ``i``) is where ``target`` says, a CSP hold counting as Quick stop active."""
        if target is _QUICK_STOP and self.phase[i] is Phase.HELD:
            return d.state is _ENABLED
        return d.state is target

    def prepare(self) -> None:
        """Before an enable into the hold: each CSP-hold drive not held yet is switched to CSP at its measured
        position, so that it enables into the hold; MasterError if a drive does not switch. Runs in the
        caller's thread (the steps'), the cycle running."""
        self._worker.wait_idle(self.state_timeout)
        for i in self.indices:
            d = self._drives[i]
            if self.phase[i] in (Phase.HELD, Phase.PREPARED) or d.raw is None:
                continue
            self._sdo.write(d, "target_position", d.raw)
            self._sdo.switch_mode(d, CSP_MODE, self.state_timeout)
            self.in_csp[i] = True
            self.phase[i] = Phase.PREPARED

    def restore_modes(self) -> None:
        """Before an enable that does not hold: every drive not held in CSP back in CST (MasterError if one
        does not switch)."""
        self._worker.wait_idle(self.state_timeout)
        for i in self.indices:
            if self.in_csp[i] and not self.held(i):
                d = self._drives[i]
                self._sdo.switch_mode(d, CST_MODE, self.state_timeout)
                self.in_csp[i] = False
                self.phase[i] = Phase.NONE
                self._override(i, None)

    def reset(self) -> None:
        """A bring-up: every drive in the hardware's mode (the bring-up writes it), none held."""
        self._worker.wait_idle(self.state_timeout)
        n = len(self._drives)
        self.phase = [Phase.NONE] * n
        self.in_csp = [False] * n
        self.overrides = [None] * n
        self._steered = 0
        self._failures = []

    def text(self, i: int) -> str:
        """The hold of drive ``i`` for the diagnostics ("" for a drive held by its quick stop)."""
        if i not in self.indices:
            return ""
        return f"csp: {self.phase[i].value}" + (" (cyclic synchronous position)" if self.in_csp[i] else "")

    # ------------------------------------------------------------------------------------- jobs

    @staticmethod
    def _job(fn: Callable[[int, Drive, _A], None], i: int, d: Drive, arg: _A) -> Callable[[], None]:
        """A job for the worker: ``fn(i, d, arg)``."""
        return lambda: fn(i, d, arg)

    def _override(self, i: int, target: DriveState | None) -> None:
        with self._lock:
            before = self.overrides[i]
            self.overrides[i] = target
            self._steered += (target is not None) - (before is not None)

    def _hold(self, i: int, d: Drive) -> None:
        """Drive ``i`` runs CSP at its target: enable operation at once, held."""
        d.arm(True)
        self._override(i, _ENABLED)
        self.phase[i] = Phase.HELD

    def _restore(self, i: int, d: Drive) -> None:
        self.phase[i] = Phase.RESTORING
        self._worker.submit(self._job(self._to_cst, i, d, False))

    def _to_csp(self, i: int, d: Drive, raw: int) -> None:
        """Job: 0x607A = ``raw`` (the measured 0x6064), 0x6060 = 8 read back; then held."""
        try:
            self._sdo.write(d, "target_position", raw)
            self._sdo.switch_mode(d, CSP_MODE, self.state_timeout)
        except MasterError as exc:
            self.phase[i] = Phase.FAILED
            self._failures.append(f"hold: {d.map.label} could not be held in cyclic synchronous position ({exc}); it "
                                  "stays in quick stop active")
            return
        self.in_csp[i] = True
        self._hold(i, d)

    def _to_cst(self, i: int, d: Drive, release: bool) -> None:
        """Job: 0x6060 = 10 read back (the take-over, or a hold left while off)."""
        try:
            self._sdo.switch_mode(d, CST_MODE, self.state_timeout)
        except MasterError as exc:
            self.phase[i] = Phase.FAILED
            if release:
                self._override(i, _ENABLED)      # it still holds in CSP: keep it enabled there, and stop
                self._failures.append(f"take-over: {d.map.label} could not go back to {mode_name(CST_MODE)} ({exc})")
            else:
                self._reporter.emit("warn", f"{d.map.label} is left in {mode_name(CSP_MODE)} ({exc}); the next "
                                            "enable switches it back")
            return
        self.in_csp[i] = False
        self.phase[i] = Phase.NONE
