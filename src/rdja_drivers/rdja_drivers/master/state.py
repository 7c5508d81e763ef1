"""The master's shared state: its settings, constants, clocks, counters and events.

The concepts of the master are mixins over this base, each in the module named after it (faults, decoding,
link, bringup, commands, cycle, recovery); :class:`~rdja_drivers.master.cia402_master.Cia402Master`
combines them.
"""

from __future__ import annotations

import contextlib
import math
import threading
import time
from collections import deque
from collections.abc import Callable

import can
import canopen

from rdja_drivers.frame import Frame
from rdja_drivers.hardware import HardwareSpec
from rdja_drivers.master.bus import BusConfig
from rdja_drivers.master.runtime import HISTORY, DriveRuntime
from rdja_drivers.master.sample import Sample, Values
from rdja_drivers.master.status import MasterCounters
from rdja_drivers.pdo import SYNC_COB_ID
from rdja_drivers.safety.joint_limits import LimitMonitor, limits_of
from rdja_drivers.safety.link_hold import link_hold_of
from rdja_drivers.safety.supervisor import SafetyConfig, Supervisor
from rdja_msgs_py.loop import FOLLOWING, ControlLoop

__all__ = ["MasterState"]


class MasterState:
    """Settings and run-time state of a CiA 402 master of the drives of one hardware file on one bus."""

    #: Consecutive cycles with a failed send before the bus is re-initialised.
    BUS_FAIL_CYCLES = 3
    #: Fewest SYNCs without a drive's TPDO1 before it counts as lost (a fault stop).
    DRIVE_LOST_CYCLES = 20
    #: Lockstep: wall-clock seconds to wait for a SYNC's TPDO1s while every drive answers (a host stall must
    #: not drop a simulated sample), and once a drive has missed one (a dead drive costs little time).
    LOCKSTEP_TPDO_WAIT = 2.0
    LOCKSTEP_TPDO_WAIT_MISSING = 0.01
    #: Lockstep: s more to wait for the answer to the newest sample once an answer to an earlier one came.
    LOCKSTEP_LATE_PATIENCE = 0.02
    #: Seconds between re-initialisation attempts.
    RECOVERY_BACKOFF = 0.5
    #: SDO response timeout, s, and tries per request (a loaded host may answer slowly).
    SDO_TIMEOUT = 1.0
    SDO_RETRIES = 3
    #: Cycles before an unanswered controlword is sent again.
    CW_REPEAT = 10
    #: Cycles kept for the period statistics.
    PERIOD_WINDOW = 4096
    #: SYNC times kept to pair late TPDOs with the SYNC they sampled.
    SYNC_RING = 4096
    #: Samples remembered to tell a late command (one answering an older sample) from one stamped otherwise.
    PUBLISHED_MEMORY = 1000
    #: Scheduling priority (nice) the cycle thread asks for: it sleeps most of each period, and a late wake
    #: on a loaded host is a late SYNC. Without the permission it keeps the process's priority.
    CYCLE_NICE = -10
    #: Decoded samples kept per drive to publish every drive's values of one SYNC together.
    HISTORY = HISTORY
    #: A TPDO1 more SYNCs behind than this means the drive skipped SYNCs: re-pair it with the latest.
    MAX_LAG = SYNC_RING // 2

    def __init__(self, hw: HardwareSpec, bus: BusConfig, sync_period: float = 0.001, *,
                 command_timeout: float = 0.1, lockstep: bool = False, lockstep_wait: float = 0.1,
                 lockstep_rate: float = 0.0,
                 on_sample: Callable[[Sample], None] | None = None,
                 on_event: Callable[[str, str], None] | None = None, safety: SafetyConfig | None = None,
                 bus_factory: Callable[[bool], can.BusABC] | None = None) -> None:
        """``bus_factory(receive_own_messages)``: opens the bus instead of ``can.Bus`` of ``bus`` (the
        simulation's synchronous bus, :mod:`rdja_drivers.sim.sync_bus`)."""
        if not (math.isfinite(sync_period) and 0.0 < sync_period <= 0.1):
            raise ValueError(f"sync_period must be in (0, 0.1] s, got {sync_period}")
        self.hw = hw
        self.bus_config = bus
        self.sync_period = sync_period
        self.command_timeout = command_timeout
        self.lockstep = lockstep
        self.lockstep_wait = lockstep_wait
        if not (math.isfinite(lockstep_rate) and lockstep_rate >= 0.0):
            raise ValueError(f"lockstep_rate must be a finite real-time factor >= 0, got {lockstep_rate}")
        self.lockstep_rate = lockstep_rate
        self.on_sample = on_sample
        self.on_event = on_event
        self.bus_factory = bus_factory
        self.safety = safety or SafetyConfig()
        channels = limits_of(hw)
        monitor = LimitMonitor(channels, self.safety.soft_limit_margin, self.safety.brake_time)
        self.supervisor = Supervisor(self.safety, monitor, sync_period, torque_mode=hw.mode != "csp")
        #: The arm's stop reaction, set-points that hold the links (:mod:`rdja_drivers.safety.link_hold`); None.
        self.link_hold = link_hold_of(hw, monitor, sync_period)
        # the drives' software position limits (0x607D): the actuators' soft limits, so the drive's own loop
        # holds a joint before its hard URDF limit, however late the host is
        self._position_limits: dict[str, tuple[float, float]] = {
            ch.limit.name: (lo, hi) for ch, (lo, hi, _) in zip(monitor.channels, monitor.soft, strict=True)
            if ch.actuator >= 0 and lo is not None and hi is not None}
        self._enabled_once = False         # enabled before: a later enable holds until a fresh command
        self._last_applied: tuple[Values, float, int | None] | None = None   # the command of the SYNC before
        self.n = len(hw.drives)
        #: For each joint encoder, the index of the drive that reads it (the drives are in ``hw.drives`` order).
        self._encoder_drives = tuple([d.name for d in hw.drives].index(e.drive) for e in hw.joint_encoders)
        self._lost_cycles = max(self.DRIVE_LOST_CYCLES, math.ceil(hw.rpdo_timeout / sync_period))
        self.csp = hw.mode == "csp"
        self._lock = threading.RLock()
        self._send_lock = threading.Lock()
        self._bus: can.BusABC | None = None
        self._network: canopen.Network | None = None
        self._notifier: can.Notifier | None = None
        self._notifier_lock = threading.Lock()
        self._logger: can.Listener | None = None
        self._listeners: list[can.Listener] = []
        self._fast: dict[int, Callable[[bytearray, float], None]] = {}
        self._drives: list[DriveRuntime] = []
        self._cycle_thread: threading.Thread | None = None
        self._cycle_stop = threading.Event()
        self._tpdo_complete = False    # every drive's TPDO1 of the latest SYNC has come
        self._command_event = threading.Event()
        self._recovery_thread: threading.Thread | None = None
        self._closing = threading.Event()
        self._sync_msg = Frame(arbitration_id=SYNC_COB_ID, data=b"", is_extended_id=False)
        self._command: tuple[Values, float, int | None] | None = None   # values, arrival (s), sample stamp ns
        self._published_ns: int | None = None                      # stamp of the last sample published
        self._published_before: deque[int] = deque()               # ... and of the PUBLISHED_MEMORY before it
        self._published_set: set[int] = set()
        self._sync_index = 0           # SYNCs sent (never reset: the lockstep clock)
        self._fresh_state = "none"
        self._skipped = 0              # SYNCs never sent (a stall) since the last one, for the watchdog
        self._published = 0
        # Rings written and read once a SYNC: Python lists (a float in and out of a numpy array costs more).
        self._sync_perf = [0.0] * self.SYNC_RING        # perf_counter of each SYNC, by index mod ring
        self._sync_stamp = [0.0] * self.SYNC_RING       # stamps of each SYNC
        self._periods = [0.0] * self.PERIOD_WINDOW
        self._t_last_sync: float | None = None
        self._want_enabled = False
        self.bus_state = "down"
        self.fault = ""
        self.halted = False
        self.last_error = ""
        self.counters = MasterCounters()
        self._fail_streak = 0
        self._cycle_failed = False
        self._send_failed = False
        #: The composed loop (rdja_msgs_py.loop.ControlLoop) called at every SYNC, or None (install_loop).
        self.control_loop: ControlLoop | None = None
        self._hold = FOLLOWING
        self._hold_key: tuple[str, bool, bool, bool] = ("", False, False, False)

    @property
    def now(self) -> float:
        """The master's clock for stamps and command ages, s (wall clock, or lockstep time)."""
        return self._sync_index * self.sync_period if self.lockstep else time.time()

    @property
    def cycle_running(self) -> bool:
        return self._cycle_thread is not None and self._cycle_thread.is_alive()

    def _emit(self, level: str, text: str) -> None:
        if level == "error":
            self.last_error = text
        if self.on_event is not None:
            with contextlib.suppress(Exception):
                self.on_event(level, text)

    def _bus_error(self, why: str) -> None:
        """Stop the cycle and re-initialise the bus (:mod:`rdja_drivers.master.recovery` implements it)."""
        raise TypeError(f"{type(self).__name__} has no bus recovery layer (rdja_drivers.master.recovery)")
