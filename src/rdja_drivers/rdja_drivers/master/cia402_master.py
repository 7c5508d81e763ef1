"""The CiA 402 master: the concepts of this package combined, with configure, shutdown and status."""

from __future__ import annotations

import contextlib
import threading
import time

from rdja_drivers.cia402 import DriveState
from rdja_drivers.eds import check_hardware_eds
from rdja_drivers.master.bus import MasterError
from rdja_drivers.master.recovery import Recovery
from rdja_drivers.master.status import MasterStatus, drive_status, period_percentiles
from rdja_drivers.nmt import NMT_STOP
from rdja_msgs_py.loop import ControlLoop

__all__ = ["Cia402Master"]


class Cia402Master(Recovery):
    """CiA 402 master of the drives of one hardware file on one python-can bus (see :mod:`rdja_drivers.master`)."""

    def configure(self) -> None:
        """Check the drives' EDS/DCF files (:mod:`rdja_drivers.eds`), open the bus, configure every drive by
        SDO, NMT start, and start the cycle (drives disabled)."""
        with self._lock:
            check_hardware_eds(self.hw, MasterError)     # the drives' EDS/DCF files against the mapping
            self._closing.clear()
            self._bring_up()
            self.bus_state = "up"

    def shutdown(self, timeout: float = 1.0) -> None:
        """Disable the drives (0x06 shutdown, then 0x00 disable voltage), NMT stop, close the bus."""
        self._closing.set()
        rt = self._recovery_thread
        if rt is not None and rt is not threading.current_thread():
            rt.join(timeout=5.0)
        with self._lock:
            self._want_enabled = False
            if self.cycle_running:
                for target in (DriveState.READY_TO_SWITCH_ON, DriveState.SWITCH_ON_DISABLED):
                    for d in self._drives:
                        d.target = target
                    try:
                        self._wait_states(self._reached, timeout, str(target))
                    except MasterError as exc:
                        self._emit("warn", f"shutting down: {exc}")
            self._stop_cycle()
            if self._bus is not None:
                for d in self._drives:
                    with contextlib.suppress(Exception):
                        d.node.nmt.send_command(NMT_STOP)
                time.sleep(0.01)       # let the notifier log the last frames
            self._disconnect()
            if self._logger is not None:
                with contextlib.suppress(Exception):
                    self._logger.stop()
                self._logger = None
            self.bus_state = "down"

    def install_loop(self, loop: ControlLoop | None) -> None:
        """Run ``loop`` at every SYNC, in the cycle thread: sample -> ``loop.update`` -> the command it returns
        taken at once (it goes out with the next SYNC) -> ``on_sample`` -> ``loop.observe`` (None: no loop)."""
        self.control_loop = loop

    def status(self) -> MasterStatus:
        """A snapshot for diagnostics."""
        return MasterStatus.of(
            self.counters, bus_state=self.bus_state, cycle_running=self.cycle_running,
            periods=period_percentiles(self._periods, self.counters.cycles), command_state=self._fresh_state,
            fault=self.fault, halted=self.halted, enabled=self._want_enabled,
            drives=tuple(drive_status(d) for d in self._drives), last_error=self.last_error,
            safety=self.supervisor.snapshot())
