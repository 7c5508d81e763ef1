"""A CiA 402 master over python-can: bring-up with canopen (NMT, SDO), then a lean SYNC-driven cycle.

Bring-up (:meth:`Cia402Master.configure`), per drive of the hardware file:

1. NMT enter pre-operational; SDO reads of 0x1000 (must be a CiA 402 drive), 0x6502 (the mode must be
   supported) and 0x6076 (the rated torque must match the hardware file, it scales every torque);
2. SDO writes of the compact PDO mapping: RPDO1 (synchronous, with the ``rpdo_timeout`` deadline
   monitoring in sub 5) = the target (0x6071 target torque, 2 bytes, or 0x607A target position, 4 bytes);
   RPDO2 (asynchronous, sent only when it changes) = the controlword; TPDO1 (on every SYNC) and the
   optional event-driven TPDO2 as the hardware file maps them; every other PDO invalid;
3. SDO writes of 0x6060 modes of operation, 0x6072 max torque, 0x6080 max motor speed (the motor's
   limits), 0x605A quick stop option 6 (stay in quick stop active), 0x1006 the SYNC period;
4. NMT start; the cycle starts (SYNC every ``sync_period``).

:meth:`~Cia402Master.enable` then steps each drive through the CiA 402 state machine to operation enabled
(controlword 0x06 → 0x07 → 0x0F, a fault first reset by 0x80), one step per cycle as the statusword
confirms it.

The cycle (one thread, absolute deadlines on ``time.perf_counter``, sleeping in between, timer slack
1 µs and nice -10 where Linux permits, so that it wakes on time on a loaded host): at each
deadline it sends the controlwords that changed, then one RPDO1 per drive with the latest command, then
SYNC, so every drive applies the new set-point and samples its state on the same SYNC (state sampled at
SYNC k → command computed → sent before SYNC k+1 → acts from k+1 to k+2). It waits for each drive's
TPDO1 of that SYNC, turns counts into actuator-side positions (gear ratio, encoder resolution,
direction), differentiates velocities over the interval between the SYNCs the samples were taken on,
scales torques (thousandths of rated torque × N), and hands a :class:`Sample` stamped with the SYNC
time to ``on_sample``. Each drive answers every SYNC with one TPDO1 in order, so the n-th TPDO1 of a
drive since the cycle started belongs to the n-th SYNC: a TPDO1 that comes late (after the next SYNC)
still counts for the SYNC it sampled. A deadline missed by more than a period is skipped and counted.

Safety, at the master:

* every torque sent is cut to the drive's torque, power and speed limits and to the spring stroke
  (:mod:`rdja_drivers.limits`); every position set-point moves at most at the motor's speed limit;
* a command older than ``command_timeout`` is replaced by zero torque (CST) or by holding the position
  where the motor was (CSP), reported through ``on_event``;
* an EMCY or a drive entering Fault latches a fault stop: the other drives get quick stop (zero torque,
  or hold position), commands are ignored until :meth:`~Cia402Master.recover` (fault reset, re-enable);
  a drive that stops answering (no TPDO1 for ``rpdo_timeout``, the time after which the drives give up
  on the master, and at least ``DRIVE_LOST_CYCLES`` SYNCs) does the same;
* a failed send is counted; failures in ``BUS_FAIL_CYCLES`` consecutive cycles or a bus-off error frame
  stop the cycle and re-initialise the bus (close, reopen, bring-up, re-enable if it was enabled) from a
  recovery thread, retrying every ``RECOVERY_BACKOFF`` s, without restarting the process;
* :meth:`~Cia402Master.shutdown` disables the drives (0x06 shutdown, then 0x00 disable voltage) and sends
  NMT stop before the bus closes.

Lockstep (``lockstep=True``): no deadlines; after publishing a sample the cycle waits up to
``lockstep_wait`` s (wall clock) for the next command and then runs the next cycle at once. It waits
only while commands are coming (the last one younger than ``command_timeout`` of simulated time): with
no controller it simulates as fast as it can, with one it keeps step with it, and a controller that
stalls costs a cycle per ``lockstep_wait``, not a run of cycles without commands. Time is
(SYNCs sent) × ``sync_period``, the clock of
:class:`~rdja_drivers.sim.simulated_hardware.SimulatedHardware` in lockstep; stamps and the command timeout use it.

With ``can_log`` every frame on the bus (both directions) goes to python-can's ``Logger`` (format by
extension: .asc, .blf, .log, .csv ...).
"""

from __future__ import annotations

import contextlib
import ctypes
import math
import os
import struct
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TypeVar

import can
import canopen
import numpy as np
import numpy.typing as npt
from canopen.sdo import SdoAbortedError, SdoCommunicationError

from rdja_drivers.busload import frame_bits
from rdja_drivers.cia402 import (
    CW_DISABLE_VOLTAGE,
    CW_ENABLE_OPERATION,
    CW_FAULT_RESET,
    DriveState,
    controlword_towards,
    decode_statusword,
)
from rdja_drivers.frame import Frame
from rdja_drivers.hardware import DriveSpec, HardwareSpec, JointEncoderSpec
from rdja_drivers.limits import limit_setpoint, limit_torque
from rdja_drivers.pdo import (
    NMT_ENTER_PREOPERATIONAL,
    NMT_START,
    NMT_STOP,
    OBJECTS,
    SYNC_COB_ID,
    EmcyRecord,
    FrameError,
    PdoLayout,
    decode_emcy,
    emcy_cob_id,
    mapping_entry,
    rpdo_cob_id,
    tpdo_cob_id,
    wrap_int32,
)

__all__ = ["BusConfig", "Cia402Master", "DriveStatus", "MasterError", "MasterStatus", "Sample"]

Vec = npt.NDArray[np.float64]
T_ = TypeVar("T_")

CAN_ERR_BUSOFF = 0x00000040       # SocketCAN error class in the error frame's id
_INVALID = 0x80000000


class MasterError(RuntimeError):
    """The bus or a drive could not be brought to the requested state; the message says which and why."""


def _extended(counts: int, last_raw: int | None, raw: int) -> int:
    """Counts of an int32 position reading extended past its roll-over: ``counts`` moved by the signed
    change from ``last_raw`` to ``raw`` (``raw`` itself for the first reading)."""
    return raw if last_raw is None else counts + wrap_int32(raw - last_raw)


@dataclass(frozen=True)
class BusConfig:
    """Which python-can bus to open."""

    interface: str = "virtual"
    channel: str = "can0"
    bitrate: int = 1_000_000
    can_log: str = ""


@dataclass(frozen=True)
class Sample:
    """One SYNC's state of every drive (actuator side) and of the joint encoders."""

    stamp: float                  # s: wall clock (epoch) at the SYNC, or lockstep time
    position: Vec                 # rad, q_A
    velocity: Vec                 # rad/s
    effort: Vec                   # N m, actuator-side torque (motor torque x N)
    joint_position: Vec           # rad, joint encoders (empty without)
    joint_velocity: Vec           # rad/s
    fresh: tuple[bool, ...]       # whether each drive's TPDO1 of this SYNC arrived


@dataclass(frozen=True)
class DriveStatus:
    """What the diagnostics show of one drive."""

    name: str
    node_id: int
    state: str
    statusword: int
    target: str
    emcy: str
    emcy_count: int
    missing_tpdo: int
    position: float
    velocity: float
    effort: float


@dataclass(frozen=True)
class MasterStatus:
    """A snapshot of the master for diagnostics."""

    bus_state: str                # down, up, recovering, killed
    cycle_running: bool
    cycles: int
    missed_cycles: int
    late_tpdo: int
    period_p50: float             # s, over the last PERIOD_WINDOW cycles
    period_p99: float
    period_max: float
    cycle_nice: int               # scheduling priority of the cycle thread
    tx_frames: int
    rx_frames: int
    tx_bits: int
    rx_bits: int
    send_failures: int
    receive_errors: int
    bus_off: int
    reinitialisations: int
    malformed_frames: int
    commands: int
    commands_on_time: int         # SYNCs that applied the answer to the sample of the SYNC before
    commands_late: int            # SYNCs that applied an older command (the answer had not come yet)
    command_timeouts: int
    command_state: str            # none, fresh, stale
    limited: int
    fault: str                    # empty: no fault stop latched
    halted: bool
    enabled: bool
    drives: tuple[DriveStatus, ...]
    last_error: str


@dataclass
class _Drive:
    """Run-time state of one drive on the master's side."""

    spec: DriveSpec
    node: canopen.RemoteNode
    rpdo1: PdoLayout
    tpdo1: PdoLayout
    tpdo2: PdoLayout | None
    msg_rpdo1: can.Message
    msg_rpdo2: can.Message
    encoder: JointEncoderSpec | None
    i_position: int              # index of position_actual in tpdo1
    i_status1: int | None        # index of the statusword in tpdo1
    i_status2: int | None        # ... in tpdo2
    i_torque1: int | None
    i_torque2: int | None
    i_additional: int | None
    state: DriveState | None = None
    statusword: int = 0
    target: DriveState = DriveState.SWITCH_ON_DISABLED
    last_cw: int | None = None
    cw_age: int = 0
    data1: bytes = b""
    data1_index: int = -1        # SYNC index the last TPDO1 sampled
    decoded_index: int = -1      # SYNC index of the last decoded sample
    rx_count: int = 0            # TPDO1s since the cycle started
    base: int = 0                # SYNC index before the cycle's first SYNC
    resyncs: int = 0
    history: list[tuple[int, float, float, float, float, float] | None] = field(
        default_factory=lambda: [None] * Cia402Master.HISTORY)
    counts: int = 0              # unwrapped motor counts
    raw: int | None = None
    jcounts: int = 0
    jraw: int | None = None
    position: float = 0.0
    velocity: float = 0.0
    effort: float = 0.0
    jposition: float = 0.0
    jvelocity: float = 0.0
    missing: int = 0
    missing_total: int = 0
    emcy: EmcyRecord | None = None
    emcy_count: int = 0
    sent: float = 0.0            # last set-point sent (CSP, rad) or torque (CST, N m)
    hold: float = 0.0            # CSP: where to hold when the command is stale
    sampled: bool = False


def _set_timer_slack(ns: int) -> None:
    """Linux: wake sleeping threads within ``ns`` of their deadline (the default slack is 50 µs)."""
    with contextlib.suppress(Exception):
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(29, ctypes.c_ulong(ns), 0, 0, 0)   # PR_SET_TIMERSLACK


def _raise_priority(nice: int) -> int:
    """Give the calling thread the scheduling weight of ``nice`` (Linux, where permitted); the nice it has."""
    tid = threading.get_native_id()
    with contextlib.suppress(OSError, AttributeError):
        os.setpriority(os.PRIO_PROCESS, tid, nice)
    try:
        return os.getpriority(os.PRIO_PROCESS, tid)
    except (OSError, AttributeError):
        return 0


class _Dispatch(can.Listener):
    """The master's receive path: the cyclic frames by COB-ID, the rest to canopen (SDO, NMT)."""

    def __init__(self, master: Cia402Master) -> None:
        self.master = master

    def on_message_received(self, msg: can.Message) -> None:
        m = self.master
        if not msg.is_rx:          # our own frame reflected for the log
            return
        if msg.is_error_frame:
            m._on_error_frame(msg)
            return
        m.rx_frames += 1
        m.rx_bits += frame_bits(min(msg.dlc, 8), msg.is_extended_id)
        if msg.is_remote_frame:
            return
        handler = m._fast.get(msg.arbitration_id)
        if handler is not None:
            handler(msg.data, msg.timestamp)
            return
        network = m._network
        if network is not None:
            network.notify(msg.arbitration_id, msg.data, msg.timestamp)

    def on_error(self, exc: Exception) -> None:
        self.master.receive_errors += 1
        self.master._bus_error(f"receive failed: {exc}")
        time.sleep(0.05)           # the notifier retries at once; do not spin while recovery closes it

    def stop(self) -> None:
        pass


class _LogForward(can.Listener):
    """Hands frames to the CAN log; it outlives the notifiers of re-initialisations (stop is a no-op)."""

    def __init__(self, writer: can.Listener) -> None:
        self.writer = writer

    def on_message_received(self, msg: can.Message) -> None:
        self.writer.on_message_received(msg)

    def stop(self) -> None:
        pass


class _CountingNetwork(canopen.Network):
    """canopen's Network whose own sends (NMT, SDO) are counted with the master's frames."""

    def __init__(self, master: Cia402Master, bus: can.BusABC) -> None:
        super().__init__(bus)
        self._master = master

    def send_message(self, can_id: int, data: bytes, remote: bool = False) -> None:
        super().send_message(can_id, data, remote)
        m = self._master
        m.tx_frames += 1
        m.tx_bits += frame_bits(len(data), can_id > 0x7FF)


class Cia402Master:
    """CiA 402 master of the drives of one hardware file on one python-can bus."""

    #: Consecutive cycles with a failed send before the bus is re-initialised.
    BUS_FAIL_CYCLES = 3
    #: Fewest SYNCs without a drive's TPDO1 before it counts as lost (a fault stop).
    DRIVE_LOST_CYCLES = 20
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
    HISTORY = 64
    #: A TPDO1 more SYNCs behind than this means the drive skipped SYNCs: re-pair it with the latest.
    MAX_LAG = SYNC_RING // 2

    def __init__(self, hw: HardwareSpec, bus: BusConfig, sync_period: float = 0.001, *,
                 command_timeout: float = 0.1, lockstep: bool = False, lockstep_wait: float = 0.1,
                 on_sample: Callable[[Sample], None] | None = None,
                 on_event: Callable[[str, str], None] | None = None,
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
        self.on_sample = on_sample
        self.on_event = on_event
        self.bus_factory = bus_factory
        self.n = len(hw.drives)
        self._lost_cycles = max(self.DRIVE_LOST_CYCLES, math.ceil(hw.rpdo_timeout / sync_period))
        self.csp = hw.mode == "csp"
        self._lock = threading.RLock()
        self._send_lock = threading.Lock()
        self._bus: can.BusABC | None = None
        self._network: canopen.Network | None = None
        self._notifier: can.Notifier | None = None
        self._notifier_lock = threading.Lock()
        self._logger: can.Listener | None = None
        self._dispatch = _Dispatch(self)
        self._listeners: list[can.Listener] = [self._dispatch]
        self._fast: dict[int, Callable[[bytearray, float], None]] = {}
        self._drives: list[_Drive] = []
        self._cycle_thread: threading.Thread | None = None
        self._cycle_stop = threading.Event()
        self._tpdo_complete = False    # every drive's TPDO1 of the latest SYNC has come
        self._command_event = threading.Event()
        self._recovery_thread: threading.Thread | None = None
        self._closing = threading.Event()
        self._sync_msg = Frame(arbitration_id=SYNC_COB_ID, data=b"", is_extended_id=False)
        self._command: tuple[Vec, float, int | None] | None = None   # values, arrival (s), sample stamp ns
        self._published_ns: int | None = None                      # stamp of the last sample published
        self._published_before: deque[int] = deque()               # ... and of the PUBLISHED_MEMORY before it
        self._published_set: set[int] = set()
        self._sync_index = 0           # SYNCs sent (never reset: the lockstep clock)
        self._fresh_state = "none"
        self._published = 0
        self._sync_perf = np.zeros(self.SYNC_RING)      # perf_counter of each SYNC, by index mod ring
        self._sync_stamp = np.zeros(self.SYNC_RING)     # stamps of each SYNC
        self._periods = np.zeros(self.PERIOD_WINDOW)
        self._t_last_sync: float | None = None
        self._want_enabled = False
        self.bus_state = "down"
        self.fault = ""
        self.halted = False
        self.last_error = ""
        self.cycles = 0
        self.missed_cycles = 0
        self.late_tpdo = 0
        self.tx_frames = 0
        self.rx_frames = 0
        self.tx_bits = 0
        self.rx_bits = 0
        self.send_failures = 0
        self.receive_errors = 0
        self.bus_off = 0
        self.reinitialisations = 0
        self.malformed = 0
        self.commands = 0
        self.commands_on_time = 0
        self.commands_late = 0
        self.command_timeouts = 0
        self.limited = 0
        self._fail_streak = 0
        self._cycle_failed = False
        self._send_failed = False
        self.cycle_nice = 0

    # ------------------------------------------------------------------------------- properties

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

    # -------------------------------------------------------------------------------- bring-up

    def configure(self) -> None:
        """Open the bus, configure every drive by SDO, NMT start, and start the cycle (drives disabled)."""
        with self._lock:
            self._closing.clear()
            self._connect()
            try:
                self._configure_drives()
            except Exception:
                self._disconnect()
                raise
            self._start_cycle()
            self.bus_state = "up"

    def _connect(self) -> None:
        cfg = self.bus_config
        log = bool(cfg.can_log)
        try:
            if self.bus_factory is not None:
                bus = self.bus_factory(log)
            elif cfg.interface == "virtual":
                bus = can.Bus(interface=cfg.interface, channel=cfg.channel, receive_own_messages=log)
            else:
                bus = can.Bus(interface=cfg.interface, channel=cfg.channel, receive_own_messages=log,
                              bitrate=cfg.bitrate)
        except (can.CanError, OSError, ValueError, ImportError) as exc:
            raise MasterError(f"cannot open CAN interface {cfg.interface!r} channel {cfg.channel!r}: {exc}") from exc
        self._bus = bus
        network = _CountingNetwork(self, bus)
        self._network = network
        self._drives = []
        self._fast = {}
        for spec in self.hw.drives:
            node = canopen.RemoteNode(spec.node_id, canopen.ObjectDictionary())
            node.sdo.RESPONSE_TIMEOUT = self.SDO_TIMEOUT
            node.sdo.MAX_RETRIES = 1
            network.add_node(node)
            self._drives.append(self._drive_runtime(spec, node))
        for d in self._drives:
            self._fast[tpdo_cob_id(1, d.spec.node_id)] = self._tpdo1_handler(d)
            if d.tpdo2 is not None:
                self._fast[tpdo_cob_id(2, d.spec.node_id)] = self._tpdo2_handler(d)
            self._fast[emcy_cob_id(d.spec.node_id)] = self._emcy_handler(d)
        if log and self._logger is None:
            try:
                self._logger = can.Logger(cfg.can_log)
            except (OSError, ValueError) as exc:
                bus.shutdown()
                self._bus = None
                raise MasterError(f"can_log: cannot write {cfg.can_log!r}: {exc}") from exc
        self._listeners = [self._dispatch]
        if self._logger is not None:
            self._listeners.append(_LogForward(self._logger))
        self._start_notifier()

    def _start_notifier(self) -> None:
        """Receive on a python-can Notifier thread (SDO, NMT, EMCY, the log) while no cycle runs."""
        with self._notifier_lock:
            if self._bus is not None and self._notifier is None:
                self._notifier = can.Notifier(self._bus, self._listeners, timeout=0.05)

    def _stop_notifier(self) -> None:
        """Stop the Notifier thread (the cycle receives itself while it runs)."""
        with self._notifier_lock:
            notifier, self._notifier = self._notifier, None
        if notifier is not None:
            with contextlib.suppress(Exception):
                notifier.stop(timeout=1.0)

    def _drive_runtime(self, spec: DriveSpec, node: canopen.RemoteNode) -> _Drive:
        rpdo1 = PdoLayout(spec.rpdo1)
        tpdo1 = PdoLayout(spec.tpdo1)
        tpdo2 = PdoLayout(spec.tpdo2) if spec.tpdo2 else None

        def at(layout: PdoLayout | None, name: str) -> int | None:
            return layout.names.index(name) if layout is not None and name in layout.names else None

        encoder = next((e for e in self.hw.joint_encoders if e.drive == spec.name), None)
        return _Drive(
            spec=spec, node=node, rpdo1=rpdo1, tpdo1=tpdo1, tpdo2=tpdo2,
            msg_rpdo1=Frame(arbitration_id=rpdo_cob_id(1, spec.node_id), data=bytes(rpdo1.size), is_extended_id=False),
            msg_rpdo2=Frame(arbitration_id=rpdo_cob_id(2, spec.node_id), data=bytes(2), is_extended_id=False),
            encoder=encoder, i_position=tpdo1.names.index("position_actual"),
            i_status1=at(tpdo1, "statusword"), i_status2=at(tpdo2, "statusword"),
            i_torque1=at(tpdo1, "torque_actual"), i_torque2=at(tpdo2, "torque_actual"),
            i_additional=at(tpdo1, "additional_position"))

    def _sdo_write(self, d: _Drive, name: str, index: int, sub: int, value: int, fmt: str) -> None:
        data = struct.pack("<" + fmt, value)
        try:
            self._sdo_retry(lambda: d.node.sdo.download(index, sub, data))
        except SdoCommunicationError as exc:
            raise MasterError(
                f"drive {d.spec.name} (node {d.spec.node_id}) does not answer SDO writes ({name} 0x{index:04X}:{sub}): "
                f"{exc}; check power, wiring, node id and can_interface/can_channel") from exc
        except SdoAbortedError as exc:
            raise MasterError(f"drive {d.spec.name} (node {d.spec.node_id}) refused {name} 0x{index:04X}:{sub} = "
                              f"{value}: {exc}") from exc
        except can.CanError as exc:
            raise MasterError(f"drive {d.spec.name}: sending an SDO failed: {exc}") from exc

    def _sdo_read(self, d: _Drive, name: str) -> int:
        obj = OBJECTS[name]
        try:
            data = self._sdo_retry(lambda: d.node.sdo.upload(obj.index, obj.subindex))
        except SdoCommunicationError as exc:
            raise MasterError(
                f"drive {d.spec.name} (node {d.spec.node_id}) does not answer SDO ({name} 0x{obj.index:04X}): {exc}; "
                "check power, wiring, node id and can_interface/can_channel") from exc
        except SdoAbortedError as exc:
            raise MasterError(f"drive {d.spec.name} (node {d.spec.node_id}) refused reading {name}: {exc}") from exc
        except can.CanError as exc:
            raise MasterError(f"drive {d.spec.name}: sending an SDO failed: {exc}") from exc
        return obj.unpack(bytes(data).ljust(obj.size, b"\x00"))

    def _sdo_retry(self, transfer: Callable[[], T_]) -> T_:
        """An SDO transfer, tried again after a timeout or a stray late answer (a slow drive or host)."""
        for attempt in range(self.SDO_RETRIES):
            try:
                return transfer()
            except SdoCommunicationError:
                if attempt == self.SDO_RETRIES - 1:
                    raise
                time.sleep(0.05)                  # let a late answer arrive before asking again
        raise AssertionError("unreachable")

    def _write_obj(self, d: _Drive, name: str, value: int) -> None:
        obj = OBJECTS[name]
        self._sdo_write(d, name, obj.index, obj.subindex, value, obj.fmt)

    def _map_pdo(self, d: _Drive, comm: int, mapping: int, cob: int, layout: PdoLayout, transmission: int,
                 event_timer_ms: int = 0, inhibit: int = 0) -> None:
        """CiA 301 order: invalidate, clear the mapping, write entries and count, parameters, validate."""
        what = f"PDO 0x{comm:04X}"
        self._sdo_write(d, what, comm, 1, cob | _INVALID, "I")
        self._sdo_write(d, what, mapping, 0, 0, "B")
        for i, obj in enumerate(layout.objects, start=1):
            self._sdo_write(d, what, mapping, i, mapping_entry(obj), "I")
        self._sdo_write(d, what, mapping, 0, len(layout.objects), "B")
        self._sdo_write(d, what, comm, 2, transmission, "B")
        self._sdo_write(d, what, comm, 3, inhibit, "H")
        self._sdo_write(d, what, comm, 5, event_timer_ms, "H")
        self._sdo_write(d, what, comm, 1, cob, "I")

    def _configure_drives(self) -> None:
        network = self._network
        assert network is not None
        hw = self.hw
        for d in self._drives:
            d.node.nmt.send_command(NMT_ENTER_PREOPERATIONAL)
        for d in self._drives:
            s = d.spec
            device = self._sdo_read(d, "device_type")
            if device & 0xFFFF != 402:
                raise MasterError(f"drive {s.name} (node {s.node_id}) is not a CiA 402 drive: device type "
                                  f"0x{device:08X}")
            modes = self._sdo_read(d, "supported_modes")
            bit = 7 if hw.mode == "csp" else 9
            if not modes >> bit & 1:
                raise MasterError(f"drive {s.name} (node {s.node_id}) does not support {hw.mode} (0x6502 = "
                                  f"0x{modes:08X})")
            rated_mNm = self._sdo_read(d, "rated_torque")
            if abs(rated_mNm - s.rated_torque * 1000.0) > 1.0:
                raise MasterError(f"drive {s.name} (node {s.node_id}) has rated torque 0x6076 = {rated_mNm} mN m; the "
                                  f"hardware file {hw.source} says {s.rated_torque * 1000.0:g} mN m")
            nid = s.node_id
            for n in (1, 2, 3, 4):
                self._sdo_write(d, "RPDO", 0x1400 + n - 1, 1, rpdo_cob_id(n, nid) | _INVALID, "I")
                self._sdo_write(d, "TPDO", 0x1800 + n - 1, 1, tpdo_cob_id(n, nid) | _INVALID, "I")
            timeout_ms = max(1, round(hw.rpdo_timeout * 1000.0))
            self._map_pdo(d, 0x1400, 0x1600, rpdo_cob_id(1, nid), d.rpdo1, 1, timeout_ms)
            self._map_pdo(d, 0x1401, 0x1601, rpdo_cob_id(2, nid), PdoLayout((OBJECTS["controlword"],)), 255)
            self._map_pdo(d, 0x1800, 0x1A00, tpdo_cob_id(1, nid), d.tpdo1, 1)
            if d.tpdo2 is not None:
                self._map_pdo(d, 0x1801, 0x1A01, tpdo_cob_id(2, nid), d.tpdo2, 255,
                              round(s.tpdo2_event_timer * 1000.0), inhibit=10)
            self._write_obj(d, "modes_of_operation", hw.mode_code)
            self._write_obj(d, "max_torque", s.max_torque_permille)
            self._write_obj(d, "max_motor_speed", s.max_motor_speed_rpm)
            self._write_obj(d, "quick_stop_option", 6)
            self._write_obj(d, "cycle_period", round(self.sync_period * 1e6))
            d.target = DriveState.SWITCH_ON_DISABLED
            d.last_cw = None
            d.state = None
            d.sampled = False
            d.raw = d.jraw = None
            d.missing = 0
        for d in self._drives:
            d.node.nmt.send_command(NMT_START)

    # ------------------------------------------------------------------------------ state steps

    def enable(self, timeout: float = 2.0) -> None:
        """Bring every drive to operation enabled (faults reset); MasterError if one does not get there."""
        with self._lock:
            self._require_cycle()
            self.fault = ""
            self.halted = False
            self._command = None            # nothing from before: a controller's next command is the first
            self._want_enabled = True
            for d in self._drives:
                d.target = DriveState.OPERATION_ENABLED
                d.cw_age = 0
            try:
                self._wait_states(lambda d: d.state is DriveState.OPERATION_ENABLED, timeout, "operation enabled")
            except MasterError:
                self._want_enabled = False             # a failed bring-up leaves the power stages off
                for d in self._drives:
                    d.target = DriveState.READY_TO_SWITCH_ON
                raise

    def disable(self, timeout: float = 1.0) -> None:
        """Power the drives off: shutdown (0x06) to ready to switch on; commands are no longer applied."""
        with self._lock:
            self._want_enabled = False
            self._command = None
            if not self.cycle_running:
                return
            for d in self._drives:
                d.target = DriveState.READY_TO_SWITCH_ON
            self._wait_states(lambda d: d.state in (DriveState.READY_TO_SWITCH_ON, DriveState.FAULT), timeout,
                              "ready to switch on")

    def halt(self, timeout: float = 1.0) -> None:
        """Quick stop every drive (zero torque, or hold position); ``recover`` or ``enable`` resumes."""
        with self._lock:
            self._require_cycle()
            self.halted = True
            for d in self._drives:
                if d.state is not DriveState.FAULT:
                    d.target = DriveState.QUICK_STOP_ACTIVE
            self._wait_states(lambda d: d.state in (DriveState.QUICK_STOP_ACTIVE, DriveState.SWITCH_ON_DISABLED,
                                                    DriveState.FAULT), timeout, "quick stop")

    def recover(self, timeout: float = 2.0) -> None:
        """Clear a fault stop or a halt: fault reset where needed, then every drive to operation enabled."""
        self.enable(timeout)

    def _require_cycle(self) -> None:
        if not self.cycle_running:
            raise MasterError(f"the bus is {self.bus_state}: no cycle runs (configure or re-initialise first)")

    def _wait_states(self, ok: Callable[[_Drive], bool], timeout: float, what: str) -> None:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if all(d.state is not None and ok(d) for d in self._drives):
                return
            if not self.cycle_running:
                break
            time.sleep(0.002)
        bad = [f"{d.spec.name} is {d.state or 'silent'}" + (f" ({d.emcy})" if d.emcy else "")
               for d in self._drives if d.state is None or not ok(d)]
        raise MasterError(f"drives did not reach {what} within {timeout:g} s: {'; '.join(bad)}")

    # ----------------------------------------------------------------------------------- commands

    def set_command(self, values: npt.ArrayLike, stamp_ns: int | None = None) -> None:
        """The latest command: actuator-side torques, N m (CST), or actuator-side positions, rad (CSP).

        ``stamp_ns``: the stamp of the sample it answers (a controller copies it): counted on time when it
        is the sample published last at the SYNC that applies it (:attr:`commands_on_time`), late when it
        is an earlier one (:attr:`commands_late`); a command stamped otherwise answers no sample."""
        v = np.array(values, dtype=float).reshape(-1)
        if v.shape != (self.n,):
            raise ValueError(f"a command has {self.n} values, got {v.shape[0]}")
        if not np.all(np.isfinite(v)):
            raise ValueError(f"a command must be finite, got {v.tolist()}")
        self._command = (v, self.now, stamp_ns)
        self.commands += 1
        self._command_event.set()

    # ------------------------------------------------------------------------------------ cycle

    def _start_cycle(self) -> None:
        for d in self._drives:
            d.rx_count = 0
            d.base = self._sync_index
            d.data1_index = d.decoded_index = -1
        self._published = self._sync_index
        self._cycle_stop.clear()
        self._cycle_failed = False
        self._fail_streak = 0
        self._t_last_sync = None
        self._stop_notifier()              # the cycle thread receives from now on
        self._cycle_thread = threading.Thread(target=self._loop, name="cia402-cycle", daemon=True)
        self._cycle_thread.start()

    def _stop_cycle(self) -> None:
        self._cycle_stop.set()
        self._command_event.set()
        t = self._cycle_thread
        if t is not None and t is not threading.current_thread():
            t.join(timeout=2.0)
        self._cycle_thread = None
        self._resume_notifier(t)

    def _resume_notifier(self, cycle: threading.Thread | None) -> None:
        """Receive on a Notifier again once the cycle thread has ended (frames keep coming: EMCY, the log)."""
        if (cycle is None or not cycle.is_alive()) and self.bus_state != "recovering":
            self._start_notifier()     # (shutting down too: it logs the NMT stop that follows)

    def _loop(self) -> None:
        try:
            self._run_cycles()
        except Exception as exc:       # keep the drives safe: report, stop the cycle, re-initialise
            self._emit("error", f"cycle failed: {type(exc).__name__}: {exc}")
            self._bus_error(f"cycle failed: {exc}")

    def _run_cycles(self) -> None:
        _set_timer_slack(1000)
        self.cycle_nice = _raise_priority(self.CYCLE_NICE)
        T = self.sync_period
        deadline = time.perf_counter()
        while not self._cycle_stop.is_set():
            if not self.lockstep:
                self._receive_until(deadline)      # late TPDOs, EMCY, heartbeats; else asleep until the deadline
                if self._cycle_failed:
                    return
                late = time.perf_counter() - deadline
                if late > T:
                    skipped = int(late // T)
                    self.missed_cycles += skipped
                    deadline += skipped * T
                if self._cycle_stop.is_set():
                    break
            try:
                self._cycle()
            except Exception as exc:   # keep the drives safe: report, stop the cycle, re-initialise
                self._emit("error", f"cycle failed: {type(exc).__name__}: {exc}")
                self._bus_error(f"cycle failed: {exc}")
                return
            if self._cycle_failed:
                return
            deadline += T
            if self.lockstep and self._commands_allowed() and self._controller_present():
                self._command_event.wait(self.lockstep_wait)
                self._command_event.clear()

    def _controller_present(self) -> bool:
        """Lockstep: whether commands are coming (the last one is younger than command_timeout)."""
        cmd = self._command
        return cmd is not None and self.now - cmd[1] <= self.command_timeout

    def _commands_allowed(self) -> bool:
        return (self._want_enabled and not self.fault and not self.halted
                and all(d.state is DriveState.OPERATION_ENABLED for d in self._drives))

    def _receive_until(self, deadline: float, complete: bool = False) -> bool:
        """Receive and dispatch frames until ``deadline`` (perf_counter s) or, with ``complete``, until every
        drive's TPDO1 of the latest SYNC has come; whether they had."""
        bus = self._bus
        listeners = self._listeners
        while not (complete and self._tpdo_complete):
            remaining = deadline - time.perf_counter()
            if remaining <= 0.0 or bus is None:
                return complete and self._tpdo_complete
            try:
                msg = bus.recv(remaining)
            except (can.CanError, OSError, ValueError) as exc:
                self.receive_errors += 1
                self._bus_error(f"receive failed: {exc}")
                return False
            if msg is not None:
                try:
                    for listener in listeners:
                        listener.on_message_received(msg)
                except Exception as exc:   # as the Notifier's on_error: a receive path that fails is a lost bus
                    self.receive_errors += 1
                    self._bus_error(f"handling a received frame failed: {type(exc).__name__}: {exc}")
                    return False
        return True

    def _send(self, msg: can.Message) -> bool:
        bus = self._bus
        if bus is None:
            return False
        try:
            with self._send_lock:
                bus.send(msg)
        except (can.CanError, OSError, ValueError) as exc:
            self.send_failures += 1
            if not self._cycle_failed:
                self.last_error = f"send failed: {exc}"
            self._send_failed = True
            return False
        self.tx_frames += 1
        self.tx_bits += frame_bits(msg.dlc, msg.is_extended_id)
        return True

    def _cycle(self) -> None:
        T = self.sync_period
        drives = self._drives
        self._send_failed = False
        now = self.now
        cmd = self._command
        fresh = cmd is not None and now - cmd[1] <= self.command_timeout
        allowed = self._commands_allowed()
        state = "none" if cmd is None else ("fresh" if fresh else "stale")
        if state == "stale" and self._fresh_state == "fresh":
            self.command_timeouts += 1
            self._emit("warn", f"no command for {self.command_timeout:g} s: "
                       + ("holding position" if self.csp else "zero torque"))
        elif state == "fresh" and self._fresh_state == "stale":
            self._emit("info", "commands resumed")
        self._fresh_state = state
        apply = allowed and fresh
        # 1. controlwords that change (event-driven RPDO2)
        for d in drives:
            if (d.state is DriveState.OPERATION_ENABLED and d.target is DriveState.OPERATION_ENABLED
                    and d.last_cw == CW_ENABLE_OPERATION):
                d.cw_age += 1                 # enabled and told so: what the general case below does
                continue
            cw = None if d.state is None else controlword_towards(d.state, d.target)
            if cw is None or (d.last_cw is None and self._reached(d)):
                continue                      # nothing to ask (a drive already where it should be)
            repeat = d.cw_age >= self.CW_REPEAT and not self._reached(d)
            if repeat and cw == CW_FAULT_RESET == d.last_cw:
                cw = CW_DISABLE_VOLTAGE       # the fault reset acts on a rising edge of bit 7: drop it first
            if cw != d.last_cw or repeat:
                d.msg_rpdo2.data[0] = cw & 0xFF
                d.msg_rpdo2.data[1] = (cw >> 8) & 0xFF
                self._send(d.msg_rpdo2)
                d.last_cw = cw
                d.cw_age = 0
            else:
                d.cw_age += 1
        # 2. set-points (RPDO1)
        values = cmd[0] if (apply and cmd is not None) else None
        if values is not None and cmd is not None and cmd[2] is not None:
            if cmd[2] == self._published_ns:
                self.commands_on_time += 1
            elif cmd[2] in self._published_set:       # (a command stamped otherwise answers no sample)
                self.commands_late += 1
        for i, d in enumerate(drives):
            s = d.spec
            if self.csp:
                if d.state is not DriveState.OPERATION_ENABLED or not d.sampled:
                    d.sent = d.hold = d.position          # follow the motor while it is not driven
                    target = d.position
                elif values is not None:
                    target = float(values[i])
                    d.hold = d.position
                else:
                    target = d.hold
                sent, cut = limit_setpoint(s, target, d.sent, T)
                d.sent = sent
                d.rpdo1.pack_into(d.msg_rpdo1.data, wrap_int32(s.to_counts(sent)))
            else:
                tau = float(values[i]) if values is not None else 0.0
                sent, cut = limit_torque(s, tau, d.velocity, d.position)
                d.sent = sent
                d.rpdo1.pack_into(d.msg_rpdo1.data, s.to_permille(sent))
            if cut and values is not None:
                self.limited += 1
            self._send(d.msg_rpdo1)
        # 3. SYNC
        self._tpdo_complete = False
        self._sync_index += 1
        k = self._sync_index % self.SYNC_RING
        self._sync_perf[k] = time.perf_counter()
        self._sync_stamp[k] = self.now
        if not self._send(self._sync_msg):
            self._sync_index -= 1
        t_sync = time.perf_counter()
        if self._t_last_sync is not None:
            self._periods[self.cycles % self.PERIOD_WINDOW] = t_sync - self._t_last_sync
            self.cycles += 1
        self._t_last_sync = t_sync
        if self._send_failed:
            self._fail_streak += 1
            if self._fail_streak >= self.BUS_FAIL_CYCLES:
                self._bus_error(f"sends failed in {self._fail_streak} consecutive cycles: {self.last_error}")
                return
        else:
            self._fail_streak = 0
        # 4. this SYNC's TPDO1s, received here (no hand-off from another thread)
        if not self._receive_until(t_sync + (0.1 if self.lockstep else 0.8 * T), complete=True):
            if self._cycle_failed:
                return
            self.late_tpdo += 1
        self._decode()

    def _reached(self, d: _Drive) -> bool:
        """Whether a drive is where its target says (a faulted drive counts as off)."""
        t = d.target
        if t in (DriveState.READY_TO_SWITCH_ON, DriveState.SWITCH_ON_DISABLED):
            return d.state in (t, DriveState.FAULT)
        return d.state is t

    def _decode(self) -> None:
        drives = self._drives
        index = self._sync_index
        ring = self.SYNC_RING
        for d in drives:
            s = d.spec
            j = d.data1_index
            if j <= d.decoded_index or not d.data1:
                d.missing += 1
                d.missing_total += 1
                if d.missing == self._lost_cycles and d.sampled:
                    self._fault_stop(f"drive {s.name} (node {s.node_id}) stopped answering: no TPDO1 for "
                                     f"{self._lost_cycles} SYNCs")
                continue
            try:
                v = d.tpdo1.unpack(d.data1)
            except FrameError as exc:
                self.malformed += 1
                self.last_error = f"{s.name}: {exc}"
                continue
            d.missing = 0
            prev = d.decoded_index
            if not d.sampled or prev < 0 or j - prev >= ring:
                dt = 0.0
            elif self.lockstep:
                dt = (j - prev) * self.sync_period
            else:
                dt = float(self._sync_perf[j % ring] - self._sync_perf[prev % ring])
            d.decoded_index = j
            raw = v[d.i_position]
            d.counts = _extended(d.counts, d.raw, raw)
            d.raw = raw
            pos = s.to_position(d.counts)
            d.velocity = (pos - d.position) / dt if dt > 0.0 else 0.0
            d.position = pos
            if d.i_status1 is not None:
                self._status(d, v[d.i_status1])
            if d.i_torque1 is not None:
                d.effort = s.to_torque(v[d.i_torque1])
            enc = d.encoder
            if enc is not None and d.i_additional is not None:
                jraw = v[d.i_additional]
                d.jcounts = _extended(d.jcounts, d.jraw, jraw)
                d.jraw = jraw
                jpos = enc.to_angle(d.jcounts)
                d.jvelocity = (jpos - d.jposition) / dt if dt > 0.0 else 0.0
                d.jposition = jpos
            d.sampled = True
            d.history[j % self.HISTORY] = (j, d.position, d.velocity, d.effort, d.jposition, d.jvelocity)
        cb = self.on_sample
        if cb is None or not all(d.sampled for d in drives):
            return
        # Publish the newest SYNC every drive has answered, each drive's values of that very SYNC.
        newest = min(d.decoded_index for d in drives)
        if newest <= self._published:
            return
        self._published = newest
        rows = []
        for d in drives:
            e = d.history[newest % self.HISTORY]
            rows.append(e if e is not None and e[0] == newest else
                        (newest, d.position, d.velocity, d.effort, d.jposition, d.jvelocity))
        by_name = {d.spec.name: row for d, row in zip(drives, rows, strict=True)}
        enc_rows = [by_name[e.drive] for e in self.hw.joint_encoders]
        sample = Sample(
            stamp=float(self._sync_stamp[newest % ring]),
            position=np.array([r[1] for r in rows]),
            velocity=np.array([r[2] for r in rows]),
            effort=np.array([r[3] for r in rows]),
            joint_position=np.array([r[4] for r in enc_rows]), joint_velocity=np.array([r[5] for r in enc_rows]),
            fresh=tuple(r[0] == index for r in rows))
        if self._published_ns is not None:
            before, seen = self._published_before, self._published_set
            before.append(self._published_ns)
            seen.add(self._published_ns)
            if len(before) > self.PUBLISHED_MEMORY:
                seen.discard(before.popleft())
        self._published_ns = round(sample.stamp * 1e9)     # as the states' header.stamp carries it
        try:
            cb(sample)
        except Exception as exc:
            self.last_error = f"publishing a sample failed: {exc}"

    def _status(self, d: _Drive, sw: int) -> None:
        state = decode_statusword(sw)
        before = d.state
        d.statusword = sw
        d.state = state
        if state is DriveState.FAULT and before not in (None, DriveState.FAULT, DriveState.FAULT_REACTION_ACTIVE):
            why = f": {d.emcy}" if d.emcy is not None else ""
            self._fault_stop(f"drive {d.spec.name} (node {d.spec.node_id}) faulted{why}", source=d)

    def _fault_stop(self, why: str, source: _Drive | None = None) -> None:
        """Latch a fault stop: quick stop for the other drives, the faulted one powered off (never reset here);
        commands are ignored until recover."""
        first = not self.fault
        if first:
            self.fault = why
        for d in self._drives:
            if d.target is not DriveState.OPERATION_ENABLED:
                continue
            if d is source or d.state is DriveState.FAULT:
                d.target = DriveState.READY_TO_SWITCH_ON     # power off; only recover resets the fault
            else:
                d.target = DriveState.QUICK_STOP_ACTIVE
        if first:
            self._emit("error", f"fault stop: {why}")

    # --------------------------------------------------------------------------- receive path

    def _tpdo1_handler(self, d: _Drive) -> Callable[[bytearray, float], None]:
        def handle(data: bytearray, timestamp: float) -> None:
            current = self._sync_index
            d.rx_count += 1
            j = d.base + d.rx_count
            if j > current or j < current - self.MAX_LAG:   # more TPDOs than SYNCs, or SYNCs skipped
                d.base = current - d.rx_count
                d.resyncs += 1
                j = current
            d.data1 = bytes(data)
            d.data1_index = j
            if j == current and all(x.data1_index >= current for x in self._drives):
                self._tpdo_complete = True
        return handle

    def _tpdo2_handler(self, d: _Drive) -> Callable[[bytearray, float], None]:
        layout = d.tpdo2
        assert layout is not None

        def handle(data: bytearray, timestamp: float) -> None:
            try:
                v = layout.unpack(data)
            except FrameError as exc:
                self.malformed += 1
                self.last_error = f"{d.spec.name}: {exc}"
                return
            if d.i_status2 is not None:
                self._status(d, v[d.i_status2])
            if d.i_torque2 is not None:
                d.effort = d.spec.to_torque(v[d.i_torque2])
        return handle

    def _emcy_handler(self, d: _Drive) -> Callable[[bytearray, float], None]:
        def handle(data: bytearray, timestamp: float) -> None:
            try:
                rec = decode_emcy(data)
            except FrameError as exc:
                self.malformed += 1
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

    def _on_error_frame(self, msg: can.Message) -> None:
        if msg.arbitration_id & CAN_ERR_BUSOFF:
            self.bus_off += 1
            self._bus_error("bus-off")

    # ------------------------------------------------------------------------------- recovery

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
                    self._connect()
                    self._configure_drives()
                    self._start_cycle()
                    if enable:
                        self.enable()
                except Exception as exc:
                    self._emit("error", f"re-initialisation failed: {exc}")
                    self._stop_cycle()
                    self._disconnect()
                else:
                    self.reinitialisations += 1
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
            self._connect()
            try:
                self._configure_drives()
            except Exception:
                self._disconnect()
                self.bus_state = "down"
                raise
            self._start_cycle()
            self.bus_state = "up"
            self.reinitialisations += 1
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

    # ---------------------------------------------------------------------------------- closing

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

    def _disconnect(self) -> None:
        self._stop_notifier()
        if self._network is not None:
            for node_id in list(self._network.nodes):
                with contextlib.suppress(Exception):
                    del self._network[node_id]
            self._network = None
        if self._bus is not None:
            with contextlib.suppress(Exception):
                self._bus.shutdown()
            self._bus = None
        if self.bus_state not in ("killed", "recovering"):   # a recovery stays one until it succeeds
            self.bus_state = "down"

    # ---------------------------------------------------------------------------------- status

    def status(self) -> MasterStatus:
        """A snapshot for diagnostics."""
        k = min(self.cycles, self.PERIOD_WINDOW)
        if k:
            periods = self._periods[:k] if self.cycles <= self.PERIOD_WINDOW else self._periods
            p50, p99, pmax = (float(x) for x in np.percentile(periods, [50.0, 99.0, 100.0]))
        else:
            p50 = p99 = pmax = 0.0
        drives = tuple(
            DriveStatus(name=d.spec.name, node_id=d.spec.node_id, state=str(d.state or "silent"),
                        statusword=d.statusword, target=str(d.target), emcy=str(d.emcy or ""),
                        emcy_count=d.emcy_count, missing_tpdo=d.missing_total, position=d.position,
                        velocity=d.velocity, effort=d.effort)
            for d in self._drives)
        return MasterStatus(
            bus_state=self.bus_state, cycle_running=self.cycle_running, cycles=self.cycles,
            missed_cycles=self.missed_cycles, late_tpdo=self.late_tpdo, period_p50=p50, period_p99=p99,
            period_max=pmax, cycle_nice=self.cycle_nice, tx_frames=self.tx_frames, rx_frames=self.rx_frames,
            tx_bits=self.tx_bits, rx_bits=self.rx_bits, send_failures=self.send_failures,
            receive_errors=self.receive_errors, bus_off=self.bus_off,
            reinitialisations=self.reinitialisations, malformed_frames=self.malformed, commands=self.commands,
            commands_on_time=self.commands_on_time, commands_late=self.commands_late,
            command_timeouts=self.command_timeouts, command_state=self._fresh_state, limited=self.limited,
            fault=self.fault, halted=self.halted, enabled=self._want_enabled, drives=drives,
            last_error=self.last_error)

