"""The CiA 402 state steps of every drive: enable, disable, halt, power down, each waiting for the drives.

:meth:`StateSteps.enable` steps each drive through the CiA 402 state machine to operation enabled
(controlword 0x06 → 0x07 → 0x0F, a fault first reset by 0x80), one step per cycle as the statusword
confirms it: it sets the targets (:class:`~rdja_drivers.master.states.DriveStates`), the cycle sends
the controlwords, and the step waits until every drive is there (MasterError naming the ones that are
not, their statusword and controlword and the time waited). ``disable``, ``halt`` and ``power_down`` set
other targets the same way. Each waits ``state_timeout`` s unless told otherwise. A drive held in cyclic
synchronous position (:mod:`rdja_drivers.master.hold`) counts as holding (quick stop active); an enable
into a hold first switches such drives to CSP at their measured position, an enable that does not hold
first makes sure every drive is in the hardware's mode (:meth:`~rdja_drivers.master.hold.PositionHold.before_enable`).
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable

from rdja_drivers.cia402 import DriveState
from rdja_drivers.master.bus import MasterError
from rdja_drivers.master.clock import SyncClock
from rdja_drivers.master.commands import CommandSlot
from rdja_drivers.master.cycle import Cycle
from rdja_drivers.master.drive import Drive
from rdja_drivers.master.hold import PositionHold
from rdja_drivers.master.report import Reporter
from rdja_drivers.master.states import DriveStates
from rdja_drivers.safety.supervisor import Supervisor

__all__ = ["StateSteps"]

_QUICK_STOP = DriveState.QUICK_STOP_ACTIVE


class StateSteps:
    """Enable, disable, halt and power down the drives (see the module), under the master's ``lock``."""

    def __init__(self, drives: list[Drive], states: DriveStates, slot: CommandSlot, cycle: Cycle, clock: SyncClock,
                 supervisor: Supervisor, reporter: Reporter, lock: threading.RLock, hold: PositionHold,
                 state_timeout: float = 5.0) -> None:
        self._drives = drives
        self._hold = hold
        self.state_timeout = state_timeout
        self._supervisor = supervisor
        self._states = states
        self._slot = slot
        self._cycle = cycle
        self._clock = clock
        self._reporter = reporter
        self._lock = lock

    def enable(self, timeout: float | None = None) -> None:
        """Bring every drive to operation enabled (faults reset); MasterError if one does not get there.

        Enabled again (after a stop or a lost bus), the drives then hold position (quick stop active) until
        a fresh command comes (:meth:`~rdja_drivers.safety.supervisor.Supervisor.releases_hold`). Enabled
        the first time in torque mode with the ``hold`` stop reaction, they hold until the first command
        (:meth:`~rdja_drivers.master.states.DriveStates.startup_hold`); with ``limp`` they apply zero
        torque until then."""
        states = self._states
        timeout = self.state_timeout if timeout is None else timeout
        held = self._hold
        with self._lock:
            held.before_enable(states.will_hold())
            hold, startup = states.begin_enable()
            self._slot.clear()               # nothing from before: a controller's next command is the first
            targets = states.targets         # (one list, changed in place)
            try:
                self._wait(lambda i, d: held.reached(i, d, targets[i]), timeout, "operation enabled",
                           stopped=lambda: states.fault)
            except MasterError:
                states.enable_failed()       # a failed bring-up leaves the power stages off
                raise
            states.enabled(hold, startup, self._clock.now())
            if hold or startup:
                sup = self._supervisor
                self._wait(lambda i, d: held.reached(i, d, _QUICK_STOP) or not sup.holding, timeout,
                           "quick stop active (holding until a fresh command)")

    def disable(self, timeout: float | None = None) -> None:
        """Power the drives off: shutdown (0x06) to ready to switch on; commands are no longer applied."""
        timeout = self.state_timeout if timeout is None else timeout
        with self._lock:
            self._states.disable()
            self._slot.clear()
            if not self._cycle.running:
                return
            self._states.power_off()
            self._wait(lambda i, d: d.state in (DriveState.READY_TO_SWITCH_ON, DriveState.FAULT), timeout,
                       "ready to switch on")

    def halt(self, timeout: float | None = None) -> None:
        """Quick stop every drive (the drives hold position); ``recover`` or ``enable`` resumes."""
        timeout = self.state_timeout if timeout is None else timeout
        held = self._hold
        with self._lock:
            self._states.halt()
            self._wait(lambda i, d: held.reached(i, d, _QUICK_STOP) or d.state in (DriveState.SWITCH_ON_DISABLED,
                                                                                    DriveState.FAULT),
                       timeout, "quick stop")

    def power_down(self, timeout: float = 1.0) -> None:
        """Shutting down: shutdown (0x06), then disable voltage (0x00); a drive that does not get there is
        reported, not raised."""
        with self._lock:
            self._states.disable()
            if not self._cycle.running:
                return
            for target in (DriveState.READY_TO_SWITCH_ON, DriveState.SWITCH_ON_DISABLED):
                self._states.power_off(target)
                try:
                    self._wait(_reaching(target), timeout, str(target))
                except MasterError as exc:
                    self._reporter.emit("warn", f"shutting down: {exc}")

    def _wait(self, ok: Callable[[int, Drive], bool], timeout: float, what: str,
              stopped: Callable[[], str] = lambda: "") -> None:
        """Until every drive is ``ok``; MasterError naming the ones that are not after ``timeout`` s, or at
        once, naming it, when ``stopped`` gives a fault stop latched meanwhile (the enable cannot finish)."""
        drives = self._drives
        deadline = time.monotonic() + timeout
        t0 = time.monotonic()
        while time.monotonic() < deadline:
            if all(d.state is not None and ok(i, d) for i, d in enumerate(drives)):
                return
            if not self._cycle.running:
                break
            why = stopped()
            if why:
                raise MasterError(f"drives did not reach {what}: a fault stop latched after "
                                  f"{time.monotonic() - t0:.3f} s of the {timeout:g} s: {why}")
            time.sleep(0.002)
        bad = [f"{d.spec.name} is {d.state or 'silent'}" + (f" ({d.emcy})" if d.emcy else "")
               + (f" (statusword 0x6041 = 0x{d.statusword:04X}, controlword 0x6040 = "
                  f"{'none sent' if d.last_cw is None else f'0x{d.last_cw:04X}'})" if d.state is not None else "")
               for i, d in enumerate(drives) if d.state is None or not ok(i, d)]
        raise MasterError(f"drives did not reach {what} within {timeout:g} s: {'; '.join(bad)}")


def _reaching(target: DriveState) -> Callable[[int, Drive], bool]:
    """Whether a drive is where ``target`` says."""
    return lambda i, d: d.reached(target)
