"""The error code of a fault that came without an EMCY: 0x603F (and 0x1001) read by SDO, off the cycle.

CiA 402 does not oblige a drive to send an EMCY when it faults; its error code 0x603F and error register
0x1001 hold the cause. When a drive enters its fault path and no EMCY came with it, the drive states ask
:meth:`FaultQuery.request`: the read runs on the master's :class:`~rdja_drivers.master.worker.SdoWorker`
(never in the cycle thread), and its answer is reported as an ERROR naming the drive and the code when it
comes, and kept for the diagnostics (:meth:`FaultQuery.code_of`).
"""

from __future__ import annotations

from rdja_drivers.emcy import describe_error
from rdja_drivers.master.bus import MasterError
from rdja_drivers.master.drive import Drive
from rdja_drivers.master.report import Reporter
from rdja_drivers.master.sdo_client import SdoClient
from rdja_drivers.master.worker import SdoWorker

__all__ = ["FaultQuery"]


class FaultQuery:
    """Reads the error code of faulted drives (see the module); the only writer of the codes it read."""

    def __init__(self, sdo: SdoClient, worker: SdoWorker, reporter: Reporter) -> None:
        self._sdo = sdo
        self._worker = worker
        self._reporter = reporter
        self._codes: dict[str, str] = {}      # drive name -> its error code as read, or why it could not be

    def request(self, d: Drive) -> None:
        """Read ``d``'s 0x603F (and 0x1001) off the cycle; "reading" until it answers."""
        self._codes[d.spec.name] = "reading 0x603F"
        self._worker.submit(lambda: self._read(d))

    def code_of(self, name: str) -> str:
        """The error code of drive ``name`` read last ("" if none was asked for since it was cleared)."""
        return self._codes.get(name, "")

    def clear(self) -> None:
        """The drives are enabled again (faults reset): no code stands."""
        self._codes.clear()

    def _read(self, d: Drive) -> None:
        label = d.map.label
        try:
            code = self._sdo.read(d, "error_code")
        except MasterError as exc:
            self._codes[d.spec.name] = "0x603F not readable"
            self._reporter.emit("error", f"{label}: its error code could not be read (0x603F): {exc}")
            return
        try:
            register = f", error register 0x1001 = 0x{self._sdo.read(d, 'error_register'):02X}"
        except MasterError:
            register = ""
        text = f"0x{code:04X} ({describe_error(code)})"
        self._codes[d.spec.name] = text
        self._reporter.emit("error", f"{label}: error code 0x603F = {text}{register} (read by SDO: its fault "
                                     "came without an EMCY)")
