"""The CiA 402 master: its collaborating objects made and wired, behind the public API of the driver.

:class:`Cia402Master` owns no run-time state of its own: it makes the parts (see :mod:`rdja_drivers.master`)
and hands each the others it uses, and its methods and properties are those of the parts that own them.
The parts are public attributes, as python-canopen's ``RemoteNode`` shows its ``sdo``, ``pdo``, ``nmt``
and ``emcy``: ``clock``, ``link``, ``drives``, ``commands``, ``states``, ``cycle``, ``recovery`` and the
safety ``supervisor``.
"""

from __future__ import annotations

import math
import threading
from collections.abc import Callable
from dataclasses import asdict

import can
import numpy.typing as npt

from rdja_drivers.eds import check_hardware_eds
from rdja_drivers.hardware import HardwareSpec
from rdja_drivers.master.bringup import SDO_RETRIES, SDO_TIMEOUT, BringUp
from rdja_drivers.master.bus import BusConfig, MasterError
from rdja_drivers.master.clock import SyncClock
from rdja_drivers.master.commands import CommandSlot
from rdja_drivers.master.cycle import Cycle
from rdja_drivers.master.drive import Drive
from rdja_drivers.master.link import BusLink
from rdja_drivers.master.recovery import Recovery
from rdja_drivers.master.report import Reporter
from rdja_drivers.master.sample import Sample
from rdja_drivers.master.states import DriveStates
from rdja_drivers.master.status import MasterCounters, MasterStatus, drive_status, period_percentiles
from rdja_drivers.master.steps import StateSteps
from rdja_drivers.safety.joint_limits import LimitMonitor, limits_of
from rdja_drivers.safety.link_hold import link_hold_of
from rdja_drivers.safety.supervisor import SafetyConfig, Supervisor
from rdja_msgs_py.loop import ControlLoop

__all__ = ["Cia402Master"]


class Cia402Master:
    """CiA 402 master of the drives of one hardware file on one python-can bus (see :mod:`rdja_drivers.master`)."""

    #: Fewest SYNCs without a drive's TPDO1 before it counts as lost (a fault stop).
    DRIVE_LOST_CYCLES = 20

    def __init__(self, hw: HardwareSpec, bus: BusConfig, sync_period: float = 0.001, *,
                 command_timeout: float = 0.1, lockstep: bool = False, lockstep_wait: float = 0.1,
                 lockstep_rate: float = 0.0,
                 on_sample: Callable[[Sample], None] | None = None,
                 on_event: Callable[[str, str], None] | None = None, safety: SafetyConfig | None = None,
                 bus_factory: Callable[[bool], can.BusABC] | None = None,
                 sdo_timeout: float = SDO_TIMEOUT, sdo_retries: int = SDO_RETRIES) -> None:
        """``bus_factory(receive_own_messages)``: opens the bus instead of ``can.Bus`` of ``bus`` (the
        simulation's synchronous bus, :mod:`rdja_drivers.sim.sync_bus`); ``sdo_timeout`` (s) and
        ``sdo_retries``: each SDO request of the bring-up."""
        if not (math.isfinite(sync_period) and 0.0 < sync_period <= 0.1):
            raise ValueError(f"sync_period must be in (0, 0.1] s, got {sync_period}")
        if not (math.isfinite(lockstep_rate) and lockstep_rate >= 0.0):
            raise ValueError(f"lockstep_rate must be a finite real-time factor >= 0, got {lockstep_rate}")
        self.hw = hw
        self.sync_period = sync_period
        self.lockstep = lockstep
        self.csp = hw.mode == "csp"
        self.n = len(hw.drives)
        safety = safety or SafetyConfig()
        monitor = LimitMonitor(limits_of(hw), safety.soft_limit_margin, safety.brake_time)
        self.supervisor = Supervisor(safety, monitor, sync_period, torque_mode=not self.csp)
        self.reporter = Reporter(on_event)
        self.clock = SyncClock(sync_period, lockstep)
        lost = max(self.DRIVE_LOST_CYCLES, math.ceil(hw.rpdo_timeout / sync_period))
        self.drives = [Drive(hw, spec, lost_cycles=lost, speed_fraction=1.0 - safety.soft_limit_margin,
                             period=sync_period) for spec in hw.drives]
        self.commands = CommandSlot(self.n, self.clock, command_timeout)
        names = [d.name for d in hw.drives]
        encoder_drives = tuple(names.index(e.drive) for e in hw.joint_encoders)
        self.states = DriveStates(self.drives, self.supervisor, safety, self.commands, self.reporter, csp=self.csp,
                                  hardware_id=hw.name, link_hold=link_hold_of(hw, monitor, sync_period),
                                  encoder_drives=encoder_drives)
        self.link = BusLink(bus, self.reporter, self._bus_lost, bus_factory)
        self.cycle = Cycle(self.clock, self.link, self.drives, self.commands, self.states, self.supervisor,
                           self.reporter, csp=self.csp, encoder_drives=encoder_drives, lockstep_wait=lockstep_wait,
                           lockstep_rate=lockstep_rate, on_sample=on_sample)
        self._lock = threading.RLock()
        self.steps = StateSteps(self.drives, self.states, self.commands, self.cycle, self.clock, self.supervisor,
                                self.reporter, self._lock)
        # the drives' software position limits (0x607D): the actuators' soft limits, so the drive's own loop
        # holds a joint before its hard URDF limit, however late the host is
        position_limits = {ch.limit.name: (lo, hi)
                           for ch, (lo, hi, _) in zip(monitor.channels, monitor.soft, strict=True)
                           if ch.actuator >= 0 and lo is not None and hi is not None}
        bringup = BringUp(hw, sync_period, position_limits, sdo_timeout=sdo_timeout, sdo_retries=sdo_retries)
        self.recovery = Recovery(self.link, self.cycle, self.drives, bringup, self.states, self.steps,
                                 self.reporter, self._lock)

    def _bus_lost(self, why: str) -> None:
        """The link's ``on_lost``: the recovery takes it (made after the link)."""
        self.recovery.bus_lost(why)

    # ----------------------------------------------------------------------------- the bus

    def configure(self) -> None:
        """Check the drives' EDS/DCF files (:mod:`rdja_drivers.eds`), open the bus, configure every drive by
        SDO, NMT start, and start the cycle (drives disabled)."""
        check_hardware_eds(self.hw, MasterError)     # the drives' EDS/DCF files against the mapping
        self.recovery.configure()

    def shutdown(self, timeout: float = 1.0) -> None:
        """Disable the drives (0x06 shutdown, then 0x00 disable voltage), NMT stop, close the bus."""
        self.recovery.shutdown(timeout)

    def reinitialise(self, timeout: float = 5.0) -> None:
        """Close and bring the bus up again now (``~/init`` after a killed or lost cycle)."""
        self.recovery.reinitialise(timeout)

    def wait_recovered(self, timeout: float) -> bool:
        """Wait for a running recovery to finish; whether the bus is up."""
        return self.recovery.wait_recovered(timeout)

    def kill(self) -> None:
        """Debug: stop the cycle abruptly, sending nothing more (a master that died)."""
        self.recovery.kill()

    # ---------------------------------------------------------------------------- the drives

    def enable(self, timeout: float = 2.0) -> None:
        """Bring every drive to operation enabled (:meth:`~rdja_drivers.master.steps.StateSteps.enable`)."""
        with self._lock:
            self._require_cycle()
            self.steps.enable(timeout)

    def recover(self, timeout: float = 2.0) -> None:
        """Clear a fault stop or a halt: fault reset where needed, then every drive to operation enabled."""
        self.enable(timeout)

    def disable(self, timeout: float = 1.0) -> None:
        """Power the drives off: shutdown (0x06) to ready to switch on; commands are no longer applied."""
        self.steps.disable(timeout)

    def halt(self, timeout: float = 1.0) -> None:
        """Quick stop every drive (the drives hold position); ``recover`` or ``enable`` resumes."""
        with self._lock:
            self._require_cycle()
            self.steps.halt(timeout)

    def _require_cycle(self) -> None:
        if not self.cycle.running:
            raise MasterError(f"the bus is {self.bus_state}: no cycle runs (configure or re-initialise first)")

    def enabled_text(self) -> str:
        """What the drives do once enabled, for the log and ``~/init``."""
        return self.states.enabled_text()

    def startup_hold(self) -> bool:
        """Whether the first enable holds position until the first command (torque mode, ``hold``)."""
        return self.states.startup_hold()

    # -------------------------------------------------------------------------- the commands

    def set_command(self, values: npt.ArrayLike, stamp_ns: int | None = None) -> None:
        """The latest command: actuator-side torques, N m (CST), or actuator-side positions, rad (CSP).

        ``stamp_ns``: the stamp of the sample it answers (a controller copies it): counted on time when it
        is the sample published last at the SYNC that applies it (``counters.commands_on_time``), late when
        it is an earlier one (``counters.commands_late``); a command stamped otherwise answers no sample."""
        self.commands.set(values, stamp_ns)

    def install_loop(self, loop: ControlLoop | None) -> None:
        """Run ``loop`` at every SYNC, in the cycle thread: sample -> ``loop.update`` -> the command it returns
        taken at once (it goes out with the next SYNC) -> ``on_sample`` -> ``loop.observe`` (None: no loop)."""
        self.cycle.install_loop(loop)

    @property
    def command_timeout(self) -> float:
        """s without a fresh command before the drives stop (the driver node sets it live)."""
        return self.commands.timeout

    @command_timeout.setter
    def command_timeout(self, value: float) -> None:
        self.commands.set_timeout(value)

    # ------------------------------------------------------------------------------ the state

    @property
    def now(self) -> float:
        """The master's clock for stamps and command ages, s (wall clock, or lockstep time)."""
        return self.clock.now()

    @property
    def cycle_running(self) -> bool:
        return self.cycle.running

    @property
    def bus_state(self) -> str:
        """down, up, recovering or killed."""
        return self.recovery.bus_state

    @property
    def fault(self) -> str:
        """The latched fault stop's cause; empty: none."""
        return self.states.fault

    @property
    def halted(self) -> bool:
        return self.states.halted

    @property
    def counters(self) -> MasterCounters:
        """A snapshot of every counter of the master's parts."""
        return MasterCounters(cycles=self.clock.cycles, reinitialisations=self.recovery.reinitialisations,
                              take_overs_lost=self.states.take_overs_lost, **asdict(self.link.counters),
                              **asdict(self.cycle.counters), **asdict(self.commands.counters))

    def status(self) -> MasterStatus:
        """A snapshot for diagnostics."""
        counters = self.counters
        return MasterStatus.of(
            counters, bus_state=self.bus_state, cycle_running=self.cycle.running,
            periods=period_percentiles(self.clock.periods, counters.cycles), command_state=self.commands.state,
            fault=self.states.fault, halted=self.states.halted, enabled=self.states.want_enabled,
            drives=tuple(drive_status(d, t) for d, t in zip(self.drives, self.states.targets, strict=True)),
            last_error=self.reporter.last_error, safety=self.supervisor.snapshot())
