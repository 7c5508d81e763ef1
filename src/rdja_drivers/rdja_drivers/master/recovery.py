"""The bus's life: bring-up (open → configure → start, written once here), loss, re-initialisation, shutdown.

:class:`Recovery` is the only writer of ``bus_state`` (``down``, ``configuring``, ``up``, ``recovering``,
``killed``; ``configuring`` while ``configure`` or ``reinitialise`` brings the bus up: no error yet). A
failed send is counted; failures in ``BUS_FAIL_CYCLES`` consecutive cycles, a failed receive or a bus-off
error frame are a lost bus (:class:`~rdja_drivers.master.link.BusLink` reports it to
:meth:`Recovery.bus_lost`): the cycle stops and a recovery thread re-initialises the bus (close, reopen,
bring-up, re-enable if it was enabled), retrying every ``RECOVERY_BACKOFF`` s, without restarting the
process. ``reinitialise`` does the same at once (``~/init``); ``kill`` stops the cycle abruptly (a master
that died); ``shutdown`` disables the drives (0x06, 0x00), tells them to stop watching the master's
heartbeat and sends NMT stop before the bus closes. ``configure`` tries the bring-up ``bringup_retries``
times more after a failed one. A re-initialisation enables the drives again only if every one that needs
homing still has its zero (a drive that rebooted has lost it: ``~/init`` homes it).
"""

from __future__ import annotations

import contextlib
import threading
import time
from collections.abc import Callable

from rdja_drivers.master.bringup import BringUp
from rdja_drivers.master.cycle import Cycle
from rdja_drivers.master.drive import Drive
from rdja_drivers.master.hold import PositionHold
from rdja_drivers.master.link import BusLink
from rdja_drivers.master.report import Reporter
from rdja_drivers.master.states import DriveStates
from rdja_drivers.master.steps import StateSteps
from rdja_drivers.nmt import NMT_STOP

__all__ = ["Recovery"]


class Recovery:
    """Bring-up of the bus, its loss, its re-initialisation and its shutdown (see the module)."""

    #: Seconds between re-initialisation attempts.
    RECOVERY_BACKOFF = 0.5

    def __init__(self, link: BusLink, cycle: Cycle, drives: list[Drive], bringup: BringUp, states: DriveStates,
                 steps: StateSteps, reporter: Reporter, lock: threading.RLock, *, hold: PositionHold,
                 refusal: Callable[[], str], bringup_retries: int = 0) -> None:
        """``refusal``: why the drives may not be enabled now ("" if they may: every one has its zero)."""
        self._hold = hold
        self._refusal = refusal
        self._retries = bringup_retries
        self._link = link
        self._cycle = cycle
        self._drives = drives
        self._bringup = bringup
        self._states = states
        self._steps = steps
        self._reporter = reporter
        self._lock = lock
        self._thread: threading.Thread | None = None
        self._closing = threading.Event()
        self.bus_state = "down"
        self.reinitialisations = 0

    def configure(self) -> None:
        """Open the bus, configure every drive by SDO, NMT start, start the cycle (drives disabled)."""
        with self._lock:
            self._closing.clear()
            self.bus_state = "configuring"
            for attempt in range(self._retries + 1):
                try:
                    self._bring_up()
                    break
                except Exception as exc:
                    if attempt == self._retries or self._closing.is_set():
                        self.bus_state = "down"
                        raise
                    self._reporter.emit("warn", f"bring-up {attempt + 1} of {self._retries + 1} failed: {exc}; "
                                                f"again in {self.RECOVERY_BACKOFF:g} s")
                    self.bus_state = "configuring"
                    self._closing.wait(self.RECOVERY_BACKOFF)
            self.bus_state = "up"

    def _bring_up(self) -> None:
        """Open the bus, configure every drive by SDO, NMT start, start the cycle (drives disabled); closed
        again if the drives cannot be configured."""
        link = self._link
        link.open(self._cycle.routes())
        for d in self._drives:
            d.attach(link.node(d.spec.node_id, self._bringup.sdo_timeout))
        self._states.reset()
        self._hold.reset()
        try:
            self._bringup.configure(self._drives)
        except Exception:
            self._disconnect()
            raise
        self._cycle.start()

    def bus_lost(self, why: str) -> None:
        """Stop the cycle and re-initialise the bus from a recovery thread (the link's ``on_lost``)."""
        if self._closing.is_set() or self.bus_state in ("recovering", "killed", "down", "configuring"):
            return
        self.bus_state = "recovering"
        self._cycle.abort()
        self._reporter.emit("error", f"bus lost ({why}); re-initialising")
        thread = threading.Thread(target=self._recover_bus, name="cia402-recovery", daemon=True)
        thread.start()
        self._thread = thread

    def _recover_bus(self) -> None:
        while not self._closing.is_set():
            with self._lock:
                if self._closing.is_set() or self.bus_state != "recovering":
                    return                 # closed, or brought up meanwhile (~/init)
                enable = self._states.want_enabled   # as wanted now (a deactivation during the backoff counts)
                self._stop_cycle()
                self._disconnect()
                try:
                    self._bring_up()
                    self._enable_if(enable)
                except Exception as exc:
                    self._reporter.emit("error", f"re-initialisation failed: {exc}")
                    self._stop_cycle()
                    self._disconnect()
                else:
                    self.reinitialisations += 1
                    self.bus_state = "up"
                    self._reporter.emit("info", "bus re-initialised")
                    return
            self._closing.wait(self.RECOVERY_BACKOFF)

    def reinitialise(self, timeout: float = 5.0) -> None:
        """Close and bring the bus up again now (``~/init`` after a killed or lost cycle)."""
        with self._lock:
            enabled = self._states.want_enabled
            self._stop_cycle()
            self._disconnect()
            self._closing.clear()
            self.bus_state = "configuring"
            try:
                self._bring_up()
            except Exception:
                self.bus_state = "down"
                raise
            self.bus_state = "up"
            self.reinitialisations += 1
            self._enable_if(enabled, timeout)

    def _enable_if(self, enable: bool, timeout: float | None = None) -> None:
        """After a bring-up: enable the drives again if they were (and every one has its zero; else say why)."""
        if not enable:
            return
        why = self._refusal()
        if why:
            self._reporter.emit("error", f"the drives stay off after the re-initialisation: {why}")
            return
        self._steps.enable(timeout)

    def wait_recovered(self, timeout: float) -> bool:
        """Wait for a running recovery to finish; whether the bus is up."""
        deadline = time.monotonic() + timeout
        while self.bus_state == "recovering":
            remaining = deadline - time.monotonic()
            if remaining <= 0.0:
                break
            t = self._thread
            if t is not None and t.is_alive():
                t.join(min(remaining, 0.05))
            else:
                time.sleep(min(remaining, 0.01))   # the recovery thread is being started
        return self.bus_state == "up"

    def kill(self) -> None:
        """Debug: stop the cycle abruptly, sending nothing more (a master that died)."""
        self.bus_state = "killed"
        self._cycle.abort()
        if self._cycle.stop():
            self._link.start_notifier()    # (frames keep coming: EMCY, the log)

    def shutdown(self, timeout: float = 1.0) -> None:
        """Disable the drives (0x06 shutdown, then 0x00 disable voltage), NMT stop, close the bus."""
        self._closing.set()
        rt = self._thread
        if rt is not None and rt is not threading.current_thread():
            rt.join(timeout=5.0)
        with self._lock:
            self._steps.power_down(timeout)
            if self._cycle.running:
                self._bringup.release(self._drives)     # a master stopping on purpose does not fault them
            self._stop_cycle()
            if self._link.bus is not None:
                for d in self._drives:
                    if d.node is not None:
                        with contextlib.suppress(Exception):
                            d.node.nmt.send_command(NMT_STOP)
                time.sleep(0.01)       # let the notifier log the last frames
            self._disconnect()
            self._link.close_log()
            self.bus_state = "down"

    def _stop_cycle(self) -> None:
        """Stop the cycle; once it has ended, receive on a Notifier again (shutting down too: it logs the NMT
        stop that follows), unless a recovery is under way."""
        if self._cycle.stop() and self.bus_state != "recovering":
            self._link.start_notifier()

    def _disconnect(self) -> None:
        self._link.close()
        if self.bus_state not in ("killed", "recovering"):   # a recovery stays one until it succeeds
            self.bus_state = "down"
