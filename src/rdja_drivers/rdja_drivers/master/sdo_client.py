"""The master's SDO requests to its drives: each tried ``retries`` times, every failure naming the drive, the
object and the time it waited.

Used off the cycle thread only (the bring-up, the steps, the hold's mode switches, the 0x603F read of a
fault): an SDO transfer waits for the drive's answer, which the cycle (or, while none runs, the link's
Notifier) receives and hands to canopen. :meth:`SdoClient.switch_mode` writes 0x6060 modes of operation
and reads 0x6061 back until it shows the mode (CiA 402: 0x6061 is the mode in effect; a drive may
acknowledge the write and stay where it was).
"""

from __future__ import annotations

import struct
import threading
import time
from collections.abc import Callable
from typing import TypeVar

import can
import canopen
from canopen.sdo import SdoAbortedError, SdoCommunicationError

from rdja_drivers.master.bus import MasterError
from rdja_drivers.master.drive import Drive
from rdja_drivers.object_dictionary import OBJECTS

__all__ = ["MODE_NAMES", "SDO_RETRIES", "SDO_TIMEOUT", "DriveRefusedError", "SdoClient", "mode_name"]

T_ = TypeVar("T_")

#: SDO response timeout, s, and tries per request (a loaded host may answer slowly).
SDO_TIMEOUT = 1.0
SDO_RETRIES = 3
#: CiA 402 modes of operation (0x6060/0x6061) by code.
MODE_NAMES = {0: "none", 6: "homing", 8: "cyclic synchronous position", 10: "cyclic synchronous torque"}
#: Seconds between reads of 0x6061 while a drive switches modes.
MODE_POLL = 0.005


def mode_name(code: int) -> str:
    return f"{code} ({MODE_NAMES.get(code, 'not a mode the master uses')})"


class DriveRefusedError(MasterError):
    """A drive refused an SDO request; ``code`` is its CiA 301 abort code."""

    def __init__(self, text: str, code: int) -> None:
        super().__init__(text)
        self.code = code


class SdoClient:
    """SDO reads and writes of the drives' objects (see the module); ``timeout`` s per try."""

    def __init__(self, timeout: float = SDO_TIMEOUT, retries: int = SDO_RETRIES) -> None:
        self.timeout = timeout
        self.retries = retries
        self._lock = threading.Lock()
        self._in_flight = 0

    @property
    def busy(self) -> bool:
        """Whether a transfer is under way (in lockstep the cycle waits for it)."""
        return self._in_flight > 0

    def write_entry(self, d: Drive, what: str, index: int, sub: int, value: int, fmt: str) -> None:
        """Write ``value`` (struct format ``fmt``) to entry (index, sub); :class:`DriveRefusedError` if the drive
        refuses it, MasterError if it does not answer."""
        data = struct.pack("<" + fmt, value)
        node = _node(d)
        self._transfer(d, lambda: node.sdo.download(index, sub, data), f"writes ({what} 0x{index:04X}:{sub})",
                       f"{what} 0x{index:04X}:{sub} = {value}")

    def write(self, d: Drive, name: str, value: int) -> None:
        """Write the object ``name`` of :data:`~rdja_drivers.object_dictionary.OBJECTS`."""
        obj = OBJECTS[name]
        self.write_entry(d, name, obj.index, obj.subindex, value, obj.fmt)

    def read(self, d: Drive, name: str) -> int:
        """Read the object ``name``; :class:`DriveRefusedError` if the drive refuses it, MasterError if it
        does not answer."""
        obj = OBJECTS[name]
        node = _node(d)
        data = self._transfer(d, lambda: node.sdo.upload(obj.index, obj.subindex), f"({name} 0x{obj.index:04X})",
                              f"reading {name} 0x{obj.index:04X}:{obj.subindex}")
        return obj.unpack(bytes(data).ljust(obj.size, b"\x00"))

    def _transfer(self, d: Drive, transfer: Callable[[], T_], silent: str, refused: str) -> T_:
        """``transfer`` tried ``retries`` times; the errors name the drive, the object and the time waited."""
        label = d.map.label
        with self._lock:
            self._in_flight += 1
        try:
            return self._retry(transfer)
        except SdoCommunicationError as exc:
            raise MasterError(
                f"{label} does not answer SDO {silent}: no answer within {self.timeout:g} s x {self.retries} tries "
                f"({self.timeout * self.retries:g} s): {exc}; check power, wiring, node id and "
                "can_interface/can_channel") from exc
        except SdoAbortedError as exc:
            raise DriveRefusedError(f"{label} refused {refused}: {exc}", exc.code) from exc
        except can.CanError as exc:
            raise MasterError(f"{label}: sending an SDO failed ({refused}): {exc}") from exc
        finally:
            with self._lock:
                self._in_flight -= 1

    def switch_mode(self, d: Drive, mode: int, timeout: float) -> None:
        """0x6060 = ``mode``, then 0x6061 read back until it shows ``mode``, for at most ``timeout`` s;
        MasterError naming the drive, the mode written and the mode it shows."""
        self.write(d, "modes_of_operation", mode)
        deadline = time.monotonic() + timeout
        while True:
            shown = self.read(d, "modes_of_operation_display")
            if shown == mode:
                return
            if time.monotonic() >= deadline:
                raise MasterError(
                    f"{d.map.label} did not switch modes of operation: 0x6060 = {mode_name(mode)} written, 0x6061 "
                    f"shows {mode_name(shown)} after {timeout:g} s (a mode the drive acknowledges but does not "
                    "run: check 0x6502 and its manual)")
            time.sleep(MODE_POLL)

    def _retry(self, transfer: Callable[[], T_]) -> T_:
        """An SDO transfer, tried again after a timeout or a stray late answer (a slow drive or host)."""
        for attempt in range(self.retries):
            try:
                return transfer()
            except SdoCommunicationError:
                if attempt == self.retries - 1:
                    raise
                time.sleep(0.05)                  # let a late answer arrive before asking again
        raise AssertionError("unreachable")


def _node(d: Drive) -> canopen.RemoteNode:
    """The drive's canopen node (attached when the bus was opened)."""
    node = d.node
    if node is None:
        raise MasterError(f"{d.map.label} has no canopen node: the bus is not open")
    return node
