"""The fault stop: a drive that faults, sends an EMCY or stops answering stops the others.

An EMCY or a drive entering Fault latches a fault stop: the other drives get the ``fault_reaction``
(default limp: disable voltage; hold: quick stop, holding position), the faulted one is powered off
(never reset here), and commands are ignored until ``recover`` (fault reset, re-enable). A drive with no
TPDO1 for ``rpdo_timeout`` (and at least ``DRIVE_LOST_CYCLES`` SYNCs) does the same
(:mod:`rdja_drivers.master.decoding` counts it). The safety supervisor's stops (watchdog, URDF limits,
controller loss) latch the same way with the ``stop_reaction``.
"""

from __future__ import annotations

from collections.abc import Callable

from rdja_drivers.cia402 import DriveState, decode_statusword
from rdja_drivers.emcy import decode_emcy
from rdja_drivers.frame import FrameError
from rdja_drivers.master.runtime import DriveRuntime
from rdja_drivers.master.state import MasterState
from rdja_drivers.safety.stop import stop_target

__all__ = ["FaultStop"]


class FaultStop(MasterState):
    """Statusword and EMCY handling, and the fault stop they latch."""

    def _status(self, d: DriveRuntime, sw: int) -> None:
        """A drive's statusword: its state; entering Fault latches a fault stop."""
        state = decode_statusword(sw)
        before = d.state
        d.statusword = sw
        d.state = state
        if state is DriveState.FAULT and before not in (None, DriveState.FAULT, DriveState.FAULT_REACTION_ACTIVE):
            why = f": {d.emcy}" if d.emcy is not None else ""
            self._fault_stop(f"drive {d.spec.name} (node {d.spec.node_id}) faulted{why}", source=d)

    def _fault_stop(self, why: str, source: DriveRuntime | None = None, reaction: str | None = None) -> None:
        """Latch a fault stop: the other drives to the stop ``reaction`` (default: the fault reaction; hold =
        quick stop, limp = disable voltage; :mod:`rdja_drivers.safety.stop`), the faulted one powered off
        (never reset here); commands are ignored until recover."""
        first = not self.fault
        if first:
            self.fault = why
        target = stop_target(reaction or self.safety.fault_reaction)
        self.supervisor.holding = False
        # the arm's hold: its drives stay enabled and the master sends them the set-points that hold the links
        links = self.link_hold
        held = (first and links is not None and source is None and target is DriveState.QUICK_STOP_ACTIVE
                and all(d.state is DriveState.OPERATION_ENABLED for d in self._drives))
        how = "" if links is None or not first else (
            links.engage([self._drives[k].jposition for k in self._encoder_drives]) if held else links.release())
        for d in self._drives:
            if d.target not in (DriveState.OPERATION_ENABLED, DriveState.QUICK_STOP_ACTIVE):
                continue
            if d is source or d.state is DriveState.FAULT:
                d.target = DriveState.READY_TO_SWITCH_ON     # power off; only recover resets the fault
            elif not held and not (d.target is DriveState.QUICK_STOP_ACTIVE and target is DriveState.QUICK_STOP_ACTIVE):
                d.target = target
        if first:
            self._emit("error", f"fault stop: {why}" + (f"; {how}" if how else ""))

    def _emcy_handler(self, d: DriveRuntime) -> Callable[[bytearray, float], None]:
        def handle(data: bytearray, timestamp: float) -> None:
            try:
                rec = decode_emcy(data)
            except FrameError as exc:
                self.counters.malformed_frames += 1
                self.last_error = f"{d.spec.name}: {exc}"
                return
            if rec.code == 0:
                self._emit("info", f"drive {d.spec.name}: {rec}")
                return
            d.emcy = rec
            d.emcy_count += 1
            self._fault_stop(f"drive {d.spec.name} (node {d.spec.node_id}) sent {rec}", source=d)
            self._emit("error", f"drive {d.spec.name} (node {d.spec.node_id}): {rec}")
        return handle
