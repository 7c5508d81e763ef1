"""Bus recovery: bring the bus up (connect → configure → start, written once here), lose it, bring it back.

A failed send is counted; failures in ``BUS_FAIL_CYCLES`` consecutive cycles, a failed receive or a bus-off
error frame stop the cycle and re-initialise the bus (close, reopen, bring-up, re-enable if it was enabled)
from a recovery thread, retrying every ``RECOVERY_BACKOFF`` s, without restarting the process.
``reinitialise`` does the same at once (``~/init``); ``kill`` stops the cycle abruptly (a master that died).
"""

from __future__ import annotations

import threading
import time

from rdja_drivers.master.cycle import Cycle

__all__ = ["Recovery"]


class Recovery(Cycle):
    """Bring-up of the bus, its loss and its re-initialisation."""

    def _bring_up(self) -> None:
        """Open the bus, configure every drive by SDO, NMT start, start the cycle (drives disabled); closed
        again if the drives cannot be configured."""
        self._connect()
        try:
            self._configure_drives()
        except Exception:
            self._disconnect()
            raise
        self._start_cycle()

    def _bus_error(self, why: str) -> None:
        """Stop the cycle and re-initialise the bus from a recovery thread."""
        if self._closing.is_set() or self.bus_state in ("recovering", "killed", "down"):
            return
        self.bus_state = "recovering"
        self._cycle_failed = True
        self._cycle_stop.set()
        self._emit("error", f"bus lost ({why}); re-initialising")
        thread = threading.Thread(target=self._recover_bus, name="cia402-recovery", daemon=True)
        thread.start()
        self._recovery_thread = thread

    def _recover_bus(self) -> None:
        while not self._closing.is_set():
            with self._lock:
                if self._closing.is_set() or self.bus_state != "recovering":
                    return                 # closed, or brought up meanwhile (~/init)
                enable = self._want_enabled    # as wanted now (a deactivation during the backoff counts)
                self._stop_cycle()
                self._disconnect()
                try:
                    self._bring_up()
                    if enable:
                        self.enable()
                except Exception as exc:
                    self._emit("error", f"re-initialisation failed: {exc}")
                    self._stop_cycle()
                    self._disconnect()
                else:
                    self.counters.reinitialisations += 1
                    self.bus_state = "up"
                    self._emit("info", "bus re-initialised")
                    return
            self._closing.wait(self.RECOVERY_BACKOFF)

    def reinitialise(self, timeout: float = 5.0) -> None:
        """Close and bring the bus up again now (``~/init`` after a killed or lost cycle)."""
        with self._lock:
            enabled = self._want_enabled
            self._stop_cycle()
            self._disconnect()
            self._closing.clear()
            try:
                self._bring_up()
            except Exception:
                self.bus_state = "down"
                raise
            self.bus_state = "up"
            self.counters.reinitialisations += 1
            if enabled:
                self.enable(timeout)

    def wait_recovered(self, timeout: float) -> bool:
        """Wait for a running recovery to finish; whether the bus is up."""
        deadline = time.monotonic() + timeout
        while self.bus_state == "recovering":
            remaining = deadline - time.monotonic()
            if remaining <= 0.0:
                break
            t = self._recovery_thread
            if t is not None and t.is_alive():
                t.join(min(remaining, 0.05))
            else:
                time.sleep(min(remaining, 0.01))   # the recovery thread is being started
        return self.bus_state == "up"

    def kill(self) -> None:
        """Debug: stop the cycle abruptly, sending nothing more (a master that died)."""
        self.bus_state = "killed"
        self._cycle_failed = True
        self._cycle_stop.set()
        self._command_event.set()
        t = self._cycle_thread
        if t is not None:
            t.join(timeout=2.0)
        self._resume_notifier(t)
