"""The CiA 402 master: its collaborating objects made and wired, behind the public API of the driver.

:class:`Cia402Master` owns no run-time state of its own: it makes the parts (see :mod:`rdja_drivers.master`)
and hands each the others it uses, and its methods and properties are those of the parts that own them.
The parts are public attributes, as python-canopen's ``RemoteNode`` shows its ``sdo``, ``pdo``, ``nmt``
and ``emcy``: ``clock``, ``link``, ``drives``, ``commands``, ``states``, ``cycle``, ``recovery``, the safety
``supervisor``, and those of the drives' CiA 402 life: ``sdo`` (:mod:`.sdo_client`), ``worker`` (the SDO
jobs off the cycle), ``heartbeats``, ``hold`` (the CSP hold), ``faults`` (0x603F of a fault without an
EMCY), ``homing``. Its timeouts and heartbeats are one :class:`~rdja_drivers.master.timing.MasterTiming`.
"""

from __future__ import annotations

import math
import threading
from collections.abc import Callable
from dataclasses import asdict, replace

import can
import numpy.typing as npt

from rdja_drivers.eds import check_hardware_eds
from rdja_drivers.hardware import HardwareSpec
from rdja_drivers.master.bringup import BringUp
from rdja_drivers.master.bus import BusConfig, MasterError
from rdja_drivers.master.clock import SyncClock
from rdja_drivers.master.commands import CommandSlot
from rdja_drivers.master.cycle import Cycle
from rdja_drivers.master.drive import Drive
from rdja_drivers.master.fault_query import FaultQuery
from rdja_drivers.master.heartbeat import MASTER_NODE_ID, Heartbeats
from rdja_drivers.master.hold import PositionHold
from rdja_drivers.master.homing import Homing
from rdja_drivers.master.link import BusLink
from rdja_drivers.master.recovery import Recovery
from rdja_drivers.master.report import Reporter
from rdja_drivers.master.sample import Sample
from rdja_drivers.master.sdo_client import SdoClient
from rdja_drivers.master.states import DriveStates
from rdja_drivers.master.status import DriveStatus, MasterCounters, MasterStatus, drive_status, period_percentiles
from rdja_drivers.master.steps import StateSteps
from rdja_drivers.master.timing import MasterTiming
from rdja_drivers.master.worker import SdoWorker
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
                 sdo_timeout: float | None = None, sdo_retries: int | None = None,
                 timing: MasterTiming | None = None) -> None:
        """``bus_factory(receive_own_messages)``: opens the bus instead of ``can.Bus`` of ``bus`` (the
        simulation's synchronous bus, :mod:`rdja_drivers.sim.sync_bus`); ``timing``: the timeouts and
        heartbeats (default :class:`~rdja_drivers.master.timing.MasterTiming`), ``sdo_timeout`` (s) and
        ``sdo_retries`` in place of its own."""
        if not (math.isfinite(sync_period) and 0.0 < sync_period <= 0.1):
            raise ValueError(f"sync_period must be in (0, 0.1] s, got {sync_period}")
        if not (math.isfinite(lockstep_rate) and lockstep_rate >= 0.0):
            raise ValueError(f"lockstep_rate must be a finite real-time factor >= 0, got {lockstep_rate}")
        timing = timing or MasterTiming()
        if sdo_timeout is not None:
            timing = replace(timing, sdo_timeout=sdo_timeout)
        if sdo_retries is not None:
            timing = replace(timing, sdo_retries=sdo_retries)
        timing.check()
        if any(d.node_id == MASTER_NODE_ID for d in hw.drives):
            raise ValueError(f"{hw.source}: node id {MASTER_NODE_ID} is the master's own (its heartbeat): give the "
                             "drive another")
        self.timing = timing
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
        self.sdo = SdoClient(timing.sdo_timeout, timing.sdo_retries)
        self.worker = SdoWorker(self.reporter)
        self.heartbeats = Heartbeats(self.drives, self.clock, timing.heartbeat_period, timing.heartbeat_factor)
        self.hold = PositionHold(self.drives, self.sdo, self.worker, self.reporter, torque_mode=not self.csp,
                                 state_timeout=timing.state_timeout)
        self.faults = FaultQuery(self.sdo, self.worker, self.reporter)
        names = [d.name for d in hw.drives]
        encoder_drives = tuple(names.index(e.drive) for e in hw.joint_encoders)
        self.states = DriveStates(self.drives, self.supervisor, safety, self.commands, self.reporter, csp=self.csp,
                                  hardware_id=hw.name, link_hold=link_hold_of(hw, monitor, sync_period),
                                  encoder_drives=encoder_drives, hold=self.hold, query=self.faults.request)
        self.link = BusLink(bus, self.reporter, self._bus_lost, bus_factory)
        self.cycle = Cycle(self.clock, self.link, self.drives, self.commands, self.states, self.supervisor,
                           self.reporter, csp=self.csp, encoder_drives=encoder_drives, hold=self.hold,
                           heartbeats=self.heartbeats, worker=self.worker, sdo=self.sdo,
                           job_wait=timing.state_timeout,
                           lockstep_wait=lockstep_wait, lockstep_rate=lockstep_rate, on_sample=on_sample)
        self._lock = threading.RLock()
        self.steps = StateSteps(self.drives, self.states, self.commands, self.cycle, self.clock, self.supervisor,
                                self.reporter, self._lock, self.hold, timing.state_timeout)
        # the drives' software position limits (0x607D): the actuators' soft limits, so the drive's own loop
        # holds a joint before its hard URDF limit, however late the host is
        position_limits = {ch.limit.name: (lo, hi)
                           for ch, (lo, hi, _) in zip(monitor.channels, monitor.soft, strict=True)
                           if ch.actuator >= 0 and lo is not None and hi is not None}
        bringup = BringUp(hw, sync_period, position_limits, self.sdo, timing, self.heartbeats, self.clock,
                          self.reporter)
        self.homing = Homing(self.drives, self.states, self.cycle, self.sdo, bringup, self.heartbeats, self.reporter,
                             self._lock, mode_code=hw.mode_code, state_timeout=timing.state_timeout)
        self.recovery = Recovery(self.link, self.cycle, self.drives, bringup, self.states, self.steps,
                                 self.reporter, self._lock, hold=self.hold, refusal=self.homing.refusal,
                                 bringup_retries=timing.bringup_retries)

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
        self.worker.stop()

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

    def enable(self, timeout: float | None = None) -> None:
        """Bring every drive to operation enabled (:meth:`~rdja_drivers.master.steps.StateSteps.enable`; each
        step at most ``timeout`` s, default ``state_timeout``); MasterError (and nothing enabled) while a
        drive that needs homing has not homed: it would run closed loop on angles off by an unknown amount."""
        with self._lock:
            self._require_cycle()
            why = self.homing.refusal()
            if why:
                raise MasterError(why)
            self.faults.clear()
            self.steps.enable(timeout)

    def recover(self, timeout: float | None = None) -> None:
        """Clear a fault stop or a halt: fault reset where needed, then every drive to operation enabled."""
        self.enable(timeout)

    def disable(self, timeout: float | None = None) -> None:
        """Power the drives off: shutdown (0x06) to ready to switch on; commands are no longer applied."""
        self.steps.disable(timeout)

    def home(self) -> str:
        """Home the drives that need it (:mod:`rdja_drivers.master.homing`; the drives powered off first);
        what was done ("" if none needed it)."""
        with self._lock:
            self._require_cycle()
            if not self.homing.needed():
                return ""
            if self.states.want_enabled:
                self.steps.disable()
            return self.homing.run()

    @property
    def reinit_needed(self) -> bool:
        """Whether a drive rebooted since the bring-up (its settings are gone: the bus must be brought up again)."""
        return self.heartbeats.rebooted

    def halt(self, timeout: float | None = None) -> None:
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
            drives=self._drive_statuses(),
            last_error=self.reporter.last_error, safety=self.supervisor.snapshot())

    def _drive_statuses(self) -> tuple[DriveStatus, ...]:
        now = self.clock.now()
        hold, beats = self.hold, self.heartbeats
        return tuple(
            drive_status(d, t, at_target=hold.reached(i, d, t), hold=hold.text(i), homing=self.homing.status(i),
                         error_code=self.faults.code_of(d.spec.name),
                         heartbeat_age=beats.age(i, now) if beats.watched[i] else math.nan)
            for i, (d, t) in enumerate(zip(self.drives, self.states.targets, strict=True)))
