"""Homing: CiA 402 homing mode (0x6060 = 6) of the drives whose hardware entry gives a homing method.

An incremental encoder has no known zero at power-up: until the drive has homed, 0x6064 (and so every
angle the master decodes, and the spring deflection the estimator computes from it) is off by an unknown
amount. A drive entry's ``homing`` (:class:`~rdja_drivers.drive_options.HomingSpec`) gives the method and
its figures; ``absolute`` (the default) needs none. :meth:`Homing.run` (``~/init``, as ros2_canopen's
``init`` does, before the drives are enabled) homes every drive that needs it, all at once, the others
off:

1. SDO 0x6098 homing method, 0x607C home offset, 0x6099 sub 1 and 2 speeds, 0x609A acceleration (in the
   drive's counts), then 0x6060 = 6 read back on 0x6061;
2. the drive to operation enabled, then homing operation start (controlword bit 4: 0x1F);
3. wait for statusword bits 12 and 10 (homing attained, target reached) for the entry's ``timeout`` s;
   bit 13 is a homing error;
4. bit 4 cleared, the drive off, 0x6060 back to the hardware's mode, its software position limits (0x607D,
   in the homed frame) written.

Every failure names the drive, the method, the statusword and the time waited; the drive is left off in
its hardware's mode. A homed drive stays homed over a re-initialisation of the bus, until it reboots (its
boot-up message, :meth:`~rdja_drivers.master.heartbeat.Heartbeats.boots`). :meth:`Homing.refusal` is why
the master refuses to enable (to run closed loop): a drive that needs homing and has not homed.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable

from rdja_drivers.cia402 import DriveState
from rdja_drivers.master.bringup import BringUp
from rdja_drivers.master.bus import MasterError
from rdja_drivers.master.cycle import Cycle
from rdja_drivers.master.drive import Drive
from rdja_drivers.master.heartbeat import Heartbeats
from rdja_drivers.master.report import Reporter
from rdja_drivers.master.sdo_client import SdoClient
from rdja_drivers.master.states import DriveStates

__all__ = ["HOMING_MODE", "Homing"]

HOMING_MODE = 6
_START = 0x10                     # controlword bit 4: homing operation start
_ATTAINED, _REACHED, _ERROR = 0x1000, 0x0400, 0x2000


def _homing_text(sw: int) -> str:
    """What the homing statusword bits 13, 12, 10 say."""
    if sw & _ERROR:
        return "homing error"
    if sw & _ATTAINED:
        return "completed" if sw & _REACHED else "attained, stopping"
    return "not started or interrupted" if sw & _REACHED else "in progress"


class Homing:
    """The homing of the drives (see the module); the only writer of whether each is homed."""

    def __init__(self, drives: list[Drive], states: DriveStates, cycle: Cycle, sdo: SdoClient, bringup: BringUp,
                 heartbeats: Heartbeats, reporter: Reporter, lock: threading.RLock, *, mode_code: int,
                 state_timeout: float) -> None:
        self._drives = drives
        self._states = states
        self._cycle = cycle
        self._sdo = sdo
        self._bringup = bringup
        self._heartbeats = heartbeats
        self._reporter = reporter
        self._lock = lock
        self._mode = mode_code
        self.state_timeout = state_timeout
        n = len(drives)
        self._homed = [False] * n
        self._boots = [0] * n            # the drive's boot-ups when it homed

    def homed(self, i: int) -> bool:
        """Whether drive ``i`` has its zero: absolute, or homed since its last boot-up."""
        d = self._drives[i]
        return d.spec.homing is None or (self._homed[i] and self._heartbeats.boots(i) == self._boots[i])

    def needed(self) -> list[int]:
        """The drives that need homing now."""
        return [i for i in range(len(self._drives)) if not self.homed(i)]

    def refusal(self) -> str:
        """Why the drives cannot run closed loop: the drives not homed ("" when every one has its zero)."""
        missing = self.needed()
        if not missing:
            return ""
        names = "; ".join(f"{d.map.label} is not homed ({h.describe()})" for d in (self._drives[i] for i in missing)
                          if (h := d.spec.homing) is not None)
        return f"{names}: its angles are unknown, so it does not run closed loop; ~/init homes it before enabling"

    def status(self, i: int) -> str:
        """The drive's homing for the diagnostics: absolute, homed or not homed."""
        if self._drives[i].spec.homing is None:
            return "absolute"
        return "homed" if self.homed(i) else "not homed"

    def run(self) -> str:
        """Home every drive that needs it (see the module), the cycle running and the drives off; what was done
        ("" if none needed it). MasterError naming the drive and the figures if one does not home."""
        with self._lock:
            todo = self.needed()
            if not todo:
                return ""
            if not self._cycle.running:
                raise MasterError("homing needs the bus up and the cycle running (configure first)")
            drives = [self._drives[i] for i in todo]
            for d in drives:
                self._write_objects(d)
                self._sdo.switch_mode(d, HOMING_MODE, self.state_timeout)
            try:
                self._states.homing(todo, DriveState.OPERATION_ENABLED)
                self._wait(drives, lambda d: d.state is DriveState.OPERATION_ENABLED, self.state_timeout,
                           "operation enabled in homing mode")
                for d in drives:
                    d.set_op_bits(_START)
                timeout = max(d.spec.homing.timeout for d in drives if d.spec.homing is not None)
                self._wait(drives, self._homed_now, timeout, "homing attained (statusword bits 12 and 10)")
            except MasterError:
                self._leave(todo, drives, failed=True)
                raise
            self._leave(todo, drives, failed=False)
            for i, d in zip(todo, drives, strict=True):
                self._bringup.write_position_limits(d)
                self._homed[i] = True
                self._boots[i] = self._heartbeats.boots(i)
            done = ", ".join(f"{d.spec.name} (method {d.spec.homing.method}, 0x6064 = {d.raw} counts at the end)"
                             for d in drives if d.spec.homing is not None)
            self._reporter.emit("info", f"homed {done}")
            return f"homed {done}"

    def _leave(self, todo: list[int], drives: list[Drive], failed: bool) -> None:
        """Homing over: bit 4 cleared, the drives off, back in the hardware's mode (after a failure, a drive
        that does not switch back is reported, the failure raised stays the error)."""
        for d in drives:
            d.set_op_bits(0)
        self._states.homing(todo, DriveState.SWITCH_ON_DISABLED)
        self._wait(drives, lambda d: d.reached(DriveState.SWITCH_ON_DISABLED), self.state_timeout,
                   "switch on disabled after homing", raise_=False)
        for d in drives:
            try:
                self._sdo.switch_mode(d, self._mode, self.state_timeout)
            except MasterError as exc:
                if not failed:
                    raise
                self._reporter.emit("warn", f"after the failed homing: {exc}")

    def _write_objects(self, d: Drive) -> None:
        h = d.spec.homing
        assert h is not None
        cpr = d.spec.counts_per_rev
        sdo = self._sdo
        sdo.write(d, "homing_method", h.method)
        sdo.write(d, "home_offset", h.offset)
        sdo.write(d, "homing_speed_switch", h.counts_per_s(h.speed_switch, cpr))
        sdo.write(d, "homing_speed_zero", h.counts_per_s(h.speed_zero, cpr))
        sdo.write(d, "homing_acceleration", h.counts_per_s(h.acceleration, cpr))

    @staticmethod
    def _homed_now(d: Drive) -> bool:
        sw = d.statusword
        if sw & _ERROR and d.state is DriveState.OPERATION_ENABLED:
            h = d.spec.homing
            raise MasterError(f"{d.map.label}: homing method {h.method if h else '?'} (0x6098) failed: statusword "
                              f"0x{sw:04X} ({_homing_text(sw)})")
        return d.state is DriveState.OPERATION_ENABLED and sw & (_ATTAINED | _REACHED) == _ATTAINED | _REACHED

    def _wait(self, drives: list[Drive], ok: Callable[[Drive], bool], timeout: float, what: str,
              raise_: bool = True) -> None:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if all(d.state is not None and ok(d) for d in drives):
                return
            if not self._cycle.running:
                break
            time.sleep(0.002)
        if not raise_:
            return
        bad = [f"{d.map.label} is {d.state or 'silent'}, statusword 0x{d.statusword:04X} ({_homing_text(d.statusword)})"
               + (f", homing method {d.spec.homing.method} (0x6098)" if d.spec.homing is not None else "")
               for d in drives if d.state is None or not ok(d)]
        raise MasterError(f"homing: drives did not reach {what} within {timeout:g} s: {'; '.join(bad)}")
