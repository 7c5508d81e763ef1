"""The cycle: one thread that runs one SYNC at each deadline (or, in lockstep, as fast as the loop answers).

One SYNC k (:meth:`Cycle.sync`, the read → update → write of ros2_control's loop, starting from its write):

1. **write** – the command to apply (:meth:`~rdja_drivers.master.states.DriveStates.command_to_apply`), the
   controlwords that changed (event-driven RPDO2, :meth:`~rdja_drivers.master.drive.Drive.write_controlword`),
   one RPDO1 per drive with its set-point after the limits
   (:meth:`~rdja_drivers.master.drive.Drive.write_setpoint`), then SYNC: every drive applies its new
   set-point and samples its state on it;
2. **read** – this SYNC's TPDO1s, received here (no hand-off from another thread), decoded
   (:meth:`~rdja_drivers.master.drive.Drive.decode`) into the :class:`Sample` of the newest SYNC every
   drive has answered, with the driver's :class:`~rdja_msgs_py.loop.DriveHold`;
3. **update** – the safety supervisor checks the sample against the URDF limits; the composed loop
   (:meth:`Cycle.install_loop`) computes the command answering it, taken at once (it goes out with SYNC k+1);
4. **observe** – ``on_sample`` (the driver node's publishing), then the loop's observers.

After the read, the heartbeats (:class:`~rdja_drivers.master.heartbeat.Heartbeats`: the master's own sent,
the drives' judged) and, with drives held in CSP, the hold (:class:`~rdja_drivers.master.hold.PositionHold`,
whose controlword targets the write uses) take their turn: one call each. In lockstep the cycle waits
for the master's SDO (its jobs on :class:`~rdja_drivers.master.worker.SdoWorker`: the hold's mode switches,
a fault's 0x603F; and the transfers of the steps and of homing) before the next SYNC, receiving their
answers: the simulated time does not run on while the master talks to a drive by SDO.

So the state sampled at SYNC k → command computed → sent before SYNC k+1 → acts from k+1 to k+2.

The thread runs on absolute deadlines on ``time.perf_counter``, sleeping in between (receiving what comes:
late TPDOs, EMCY), timer slack 1 µs and nice -10 where Linux permits, so that it wakes on time on a loaded
host. A deadline missed by more than a period is skipped and counted; the SYNCs skipped are a stall the
drive states judge with the next SYNC.

Lockstep (``lockstep=True``): no deadlines; after a sample the cycle waits up to ``lockstep_wait`` s (wall
clock) for the command answering it and then runs the next SYNC at once (:meth:`Cycle._await_answer`: an
answer to an earlier sample does not end the wait at once). It waits only while commands are coming (the
last one younger than ``command_timeout`` of simulated time): with no controller it simulates as fast as
it can, with one it keeps step with it, and a controller that stalls costs a cycle per ``lockstep_wait``,
not a run of cycles without commands. Time is (SYNCs sent) x ``sync_period``
(:class:`~rdja_drivers.master.clock.SyncClock`), the clock of
:class:`~rdja_drivers.sim.simulated_hardware.SimulatedHardware` in lockstep. ``lockstep_rate`` > 0 caps the
pace at that real-time factor (the cycle sleeps when the simulated time runs ahead of ``lockstep_rate`` x
the wall-clock time since the cycle started; a stall is not made up by a burst beyond ``PACE_SLACK`` s of
simulated time), so that observers in other processes (a bag recorder) keep up with a composed graph that
could otherwise outrun them.

The per-SYNC path is tuned (the figures of ``test_cycle_fast_paths.py`` and ``test_sync_fast_paths.py``):
attributes bound to locals, no properties, one call per drive and step.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

from rdja_drivers.cia402 import DriveState
from rdja_drivers.emcy import emcy_cob_id
from rdja_drivers.frame import Frame
from rdja_drivers.master.bus import raise_priority, set_timer_slack
from rdja_drivers.master.clock import SyncClock
from rdja_drivers.master.commands import CommandSlot
from rdja_drivers.master.drive import HISTORY, LOST, MALFORMED, Drive, DriveEvent
from rdja_drivers.master.heartbeat import Heartbeats
from rdja_drivers.master.hold import PositionHold
from rdja_drivers.master.link import BusLink, Handler
from rdja_drivers.master.report import Reporter
from rdja_drivers.master.sample import Floats, Sample, Values, make_sample
from rdja_drivers.master.sdo_client import SdoClient
from rdja_drivers.master.states import DriveStates
from rdja_drivers.master.worker import SdoWorker
from rdja_drivers.pdo import SYNC_COB_ID, tpdo_cob_id
from rdja_drivers.safety.supervisor import Supervisor
from rdja_msgs_py.loop import ControlLoop

__all__ = ["Cycle", "CycleCounters"]

_NONE = Floats()        # the joint values of a mechanism without joint encoders


@dataclass
class CycleCounters:
    """What the cycle counts (never reset)."""

    missed_cycles: int = 0
    late_tpdo: int = 0
    cycle_nice: int = 0           # scheduling priority of the cycle thread (not a count)
    malformed_frames: int = 0
    limited: int = 0


class Cycle:
    """The cycle thread and one SYNC (see the module)."""

    #: Consecutive cycles with a failed send before the bus counts as lost.
    BUS_FAIL_CYCLES = 3
    #: Lockstep: wall-clock seconds to wait for a SYNC's TPDO1s while every drive answers (a host stall must
    #: not drop a simulated sample), and once a drive has missed one (a dead drive costs little time).
    LOCKSTEP_TPDO_WAIT = 2.0
    LOCKSTEP_TPDO_WAIT_MISSING = 0.01
    #: Lockstep: s more to wait for the answer to the newest sample once an answer to an earlier one came.
    LOCKSTEP_LATE_PATIENCE = 0.02
    #: Lockstep pacing: simulated time, s, the cycle may catch up by in a burst after a stall.
    PACE_SLACK = 0.02
    #: Scheduling priority (nice) the cycle thread asks for: it sleeps most of each period, and a late wake
    #: on a loaded host is a late SYNC. Without the permission it keeps the process's priority.
    CYCLE_NICE = -10
    #: A TPDO1 more SYNCs behind than this means the drive skipped SYNCs: re-pair it with the latest.
    MAX_LAG = SyncClock.RING // 2

    def __init__(self, clock: SyncClock, link: BusLink, drives: list[Drive], slot: CommandSlot, states: DriveStates,
                 supervisor: Supervisor, reporter: Reporter, *, csp: bool, encoder_drives: tuple[int, ...],
                 hold: PositionHold, heartbeats: Heartbeats, worker: SdoWorker, sdo: SdoClient,
                 job_wait: float = 5.0,
                 lockstep_wait: float = 0.1, lockstep_rate: float = 0.0,
                 on_sample: Callable[[Sample], None] | None = None) -> None:
        """``hold``, ``heartbeats``: the CSP hold and the heartbeats, their turn once a SYNC; ``worker``,
        ``sdo``: the SDO jobs and transfers lockstep waits for, at most ``job_wait`` s."""
        self._sdo = sdo
        self._hold = hold
        self._holding = bool(hold.indices)      # drives held in CSP: the hold takes its turn
        self._heartbeats = heartbeats
        self._worker = worker
        self._job_wait = job_wait
        self._clock = clock
        self._link = link
        self._drives = drives
        self._slot = slot
        self._states = states
        self._supervisor = supervisor
        self._reporter = reporter
        self._csp = csp
        self._encoder_drives = encoder_drives   # for each joint encoder, the index of the drive reading it
        self._lockstep_wait = lockstep_wait
        self._lockstep_rate = lockstep_rate
        self._on_sample = on_sample
        self._loop: ControlLoop | None = None
        self._sync_msg = Frame(arbitration_id=SYNC_COB_ID, data=b"", is_extended_id=False)
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._failed = False              # stopped for a lost bus or a kill: no SYNC more
        self._fail_streak = 0             # cycles in a row with a failed send
        self._skipped = 0                 # SYNCs never sent (a stall) since the last one, for the drive states
        self._published = 0               # SYNC index of the last sample
        self.counters = CycleCounters()

    # ------------------------------------------------------------------------ routes, thread

    def routes(self) -> dict[int, Handler]:
        """The receive handlers of the drives' cyclic and event frames, by COB-ID (the link's dispatch)."""
        out: dict[int, Handler] = {}
        for d in self._drives:
            nid = d.spec.node_id
            out[tpdo_cob_id(1, nid)] = self._tpdo1_handler(d)
            if d.map.tpdo2 is not None:
                out[tpdo_cob_id(2, nid)] = self._event_handler(d, d.on_tpdo2)
            out[emcy_cob_id(nid)] = self._event_handler(d, d.on_emcy)
        out.update(self._heartbeats.routes())
        return out

    def _tpdo1_handler(self, d: Drive) -> Handler:
        clock, drives, take, max_lag = self._clock, self._drives, d.on_tpdo1, self.MAX_LAG

        def handle(data: bytearray, timestamp: float) -> bool:
            current = clock.index
            if take(data, current, max_lag):
                for x in drives:          # (a loop, not all(): no generator per frame)  # noqa: SIM110
                    if x.data1_index < current:
                        return False
                return True               # every drive's TPDO1 of this SYNC has come
            return False
        return handle

    def _event_handler(self, d: Drive, decode: Callable[[bytearray], DriveEvent | None]) -> Handler:
        def handle(data: bytearray, timestamp: float) -> bool:
            event = decode(data)
            if event is not None:
                self._event(d, event)
            return False
        return handle

    def _event(self, d: Drive, event: DriveEvent) -> None:
        if event.kind == MALFORMED:
            self.counters.malformed_frames += 1
        self._states.on_drive_event(d, event)

    def install_loop(self, loop: ControlLoop | None) -> None:
        """Run ``loop`` at every SYNC (see the module; None: no loop)."""
        self._loop = loop

    @property
    def running(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    def start(self) -> None:
        """Start the cycle thread (it receives from now on: the link's Notifier stops)."""
        index = self._clock.index
        for d in self._drives:
            d.start_pairing(index)
        self._published = index
        self._stop.clear()
        self._failed = False
        self._fail_streak = 0
        self._skipped = 0
        self._clock.restart()
        self._heartbeats.start(self._clock.now())
        self._link.stop_notifier()
        self._thread = threading.Thread(target=self._run, name="cia402-cycle", daemon=True)
        self._thread.start()

    def abort(self) -> None:
        """Stop at once, sending no SYNC more (a lost bus, a kill); from any thread, the cycle's own too."""
        self._failed = True
        self._stop.set()
        self._heartbeats.stop()

    def stop(self) -> bool:
        """Stop the cycle thread and wait for it; whether it has ended."""
        self._stop.set()
        self._heartbeats.stop()
        self._slot.wake()
        t = self._thread
        if t is not None and t is not threading.current_thread():
            t.join(timeout=2.0)
        self._thread = None
        return t is None or not t.is_alive()

    def _run(self) -> None:
        try:
            self._run_cycles()
        except Exception as exc:       # keep the drives safe: report, stop the cycle, re-initialise
            self._reporter.emit("error", f"cycle failed: {type(exc).__name__}: {exc}")
            self._link.lost(f"cycle failed: {exc}")

    def _run_cycles(self) -> None:
        set_timer_slack(1000)
        clock = self._clock
        lockstep = clock.lockstep
        # Lockstep has no deadlines and runs flat out: a raised priority would only starve its observers
        # (a bag recorder) on a busy host.
        self.counters.cycle_nice = raise_priority(0 if lockstep else self.CYCLE_NICE)
        T = clock.period
        deadline = time.perf_counter()
        pace = lockstep and self._lockstep_rate > 0.0
        pace_wall, pace_index = deadline, clock.index
        stop = self._stop
        receive_until = self._link.receive_until
        while not stop.is_set():
            if not lockstep:
                receive_until(deadline)            # late TPDOs, EMCY, heartbeats; else asleep until the deadline
                if self._failed:
                    return
                late = time.perf_counter() - deadline
                if late > T:
                    skipped = int(late // T)
                    self.counters.missed_cycles += skipped
                    self._skipped += skipped       # SYNCs never sent: a stall, judged with the next SYNC
                    deadline += skipped * T
                if stop.is_set():
                    break
            try:
                self.sync()
            except Exception as exc:   # keep the drives safe: report, stop the cycle, re-initialise
                self._reporter.emit("error", f"cycle failed: {type(exc).__name__}: {exc}")
                self._link.lost(f"cycle failed: {exc}")
                return
            if self._failed:
                return
            deadline += T
            if pace:
                pace_wall, pace_index = self._pace(pace_wall, pace_index)
            if lockstep and self._states.commands_allowed() and self._slot.present(clock.now()):
                self._await_answer()
            if lockstep and (self._worker.busy or self._sdo.busy):
                self._await_jobs()

    def _await_jobs(self) -> None:
        """Lockstep: receive (the SDO answers) until the master's SDO jobs and transfers are done, at most
        ``job_wait`` s."""
        end = time.perf_counter() + self._job_wait
        worker, sdo, receive_until, stop = self._worker, self._sdo, self._link.receive_until, self._stop
        while (worker.busy or sdo.busy) and not stop.is_set():
            now = time.perf_counter()
            if now >= end:
                return
            receive_until(min(end, now + 0.001))

    def _await_answer(self) -> None:
        """Lockstep: wait up to ``lockstep_wait`` s for the answer to the sample just published, a new
        command stamped with its stamp (or one that answers no sample: unstamped, or stamped with the wall
        clock). A new command answering an earlier sample (a controller working through a queue of
        samples, say after a stall of the host) gives the answer ``LOCKSTEP_LATE_PATIENCE`` s more, while
        the queue drains: the loop keeps step with the newest sample instead of staying a few SYNCs
        behind for good, which the delay compensation does not expect and which made the loop unstable. A
        controller that always answers late costs that much per cycle."""
        end = time.perf_counter() + self._lockstep_wait
        slot = self._slot
        published, seen = slot.published_ns, slot.published
        late = False
        while not self._stop.is_set():
            cmd = slot.latest
            if cmd is not None and cmd is not slot.last_applied:
                stamp = cmd[2]
                if stamp is None or stamp == published or stamp not in seen:
                    break
                if not late:
                    late = True
                    end = min(end, time.perf_counter() + self.LOCKSTEP_LATE_PATIENCE)
            remaining = end - time.perf_counter()
            if remaining <= 0.0:
                break
            slot.wait(remaining)

    def _pace(self, wall0: float, index0: int) -> tuple[float, int]:
        """Lockstep at most ``lockstep_rate`` x real time: sleep while the simulated time since ``index0``
        runs ahead of the wall-clock time since ``wall0`` (perf_counter s); the origin, moved on after a
        stall longer than ``PACE_SLACK``."""
        clock = self._clock
        rate = self._lockstep_rate
        ahead = (clock.index - index0) * clock.period / rate - (time.perf_counter() - wall0)
        if ahead > 0.0:
            self._stop.wait(ahead)
        elif -ahead * rate > self.PACE_SLACK:
            return time.perf_counter(), clock.index
        return wall0, index0

    # ------------------------------------------------------------------------------ one SYNC

    def sync(self) -> None:
        """One SYNC: write (command → controlwords → set-points → SYNC), read (this SYNC's TPDOs → decode
        → Sample), update (limits, the control loop's command), observe (``on_sample``, the loop's
        observers)."""
        clock, link, drives, states = self._clock, self._link, self._drives, self._states
        send = link.send
        failures = link.counters.send_failures
        # ---- write
        skipped, self._skipped = self._skipped, 0
        values = states.command_to_apply(clock.now(), skipped)
        targets = states.targets
        steer = self._hold.steer(targets) if self._holding else targets    # (drives held in CSP: enabled)
        for i, d in enumerate(drives):
            d.write_controlword(steer[i], send)
        self._write_setpoints(values, steer)
        clock.advance()
        t_sync = clock.after_send(send(self._sync_msg))
        if link.counters.send_failures != failures:
            self._fail_streak += 1
            if self._fail_streak >= self.BUS_FAIL_CYCLES:
                link.lost(f"sends failed in {self._fail_streak} consecutive cycles: {self._reporter.last_error}")
                return
        else:
            self._fail_streak = 0
        # ---- read
        if clock.lockstep:
            wait = self.LOCKSTEP_TPDO_WAIT          # while every drive answers; else LOCKSTEP_TPDO_WAIT_MISSING
            for d in drives:
                if d.missing:
                    wait = self.LOCKSTEP_TPDO_WAIT_MISSING
                    break
        else:
            wait = 0.8 * clock.period
        if not link.receive_until(t_sync + wait, complete=True):
            if self._failed:
                return
            self.counters.late_tpdo += 1
        sample = self._read()
        now = clock.now()
        beats = self._heartbeats.tick(now, skipped, send)
        if beats is not None:                      # a drive's heartbeat lost, a drive rebooted or not operational
            for i, text in beats:
                states.on_drive_event(drives[i], DriveEvent(LOST, text))
        if self._holding:
            failed = self._hold.observe(targets, now)
            if failed:
                states.on_hold_failure(failed)
        if sample is None:
            return
        # ---- update
        slot = self._slot
        ns = slot.publish(sample.stamp)
        why = self._supervisor.on_sample(ns, sample.position, sample.velocity, sample.effort,
                                         sample.joint_position, sample.joint_velocity, clock.now())
        if why:
            states.on_limit(why)                   # a URDF limit, or an overload
        alarm = self._supervisor.take_alarm()      # an overload: an ERROR also under a stop latched before
        if alarm and alarm != states.fault:
            self._reporter.emit("error", alarm)
        loop = self._loop
        if loop is not None:                       # the composed loop's command answering the sample
            try:
                cmd = loop.update(sample)
                if cmd is not None:
                    slot.set(cmd.values, cmd.stamp_ns)
            except Exception as exc:
                self._reporter.note(f"the control loop failed: {type(exc).__name__}: {exc}")
        # ---- observe
        cb = self._on_sample
        if cb is not None:
            try:
                cb(sample)
            except Exception as exc:
                self._reporter.note(f"publishing a sample failed: {exc}")
        if loop is not None:                       # observers of the loop's results, off the command's path
            try:
                loop.observe()
            except Exception as exc:
                self._reporter.note(f"observing the control loop failed: {type(exc).__name__}: {exc}")

    def _write_setpoints(self, values: Values | None, targets: list[DriveState]) -> None:
        """One RPDO1 per drive: ``values`` (or zero torque / hold for None) cut to the soft URDF limits
        (torque mode) and to each drive's limits."""
        drives = self._drives
        counters = self.counters
        send = self._link.send
        if values is None:
            values = self._states.hold_setpoints()     # the arm's stop reaction: set-points that hold the links
        if values is None:
            for i, d in enumerate(drives):
                d.write_setpoint(None, targets[i], send)
            return
        if not self._csp:
            cut = list(values)
            if self._supervisor.cut_torques(cut, [d.position for d in drives], [d.velocity for d in drives]):
                values = tuple(cut)
                counters.limited += 1
        for i, d in enumerate(drives):
            if d.write_setpoint(values[i], targets[i], send):
                counters.limited += 1

    def _read(self) -> Sample | None:
        """Decode every drive's latest TPDO1; the Sample of the newest SYNC every drive has answered, each
        drive's values of that very SYNC, or None when a drive has not answered yet or that SYNC was the
        last sample (built without a listener too: the safety supervisor checks every sample)."""
        clock = self._clock
        drives = self._drives
        newest = None
        for d in drives:
            event = d.decode(clock)
            if event is not None:
                self._event(d, event)
        for d in drives:
            if not d.sampled:
                return None
            j = d.decoded_index
            if newest is None or j < newest:
                newest = j
        if newest is None or newest <= self._published:
            return None
        self._published = newest
        k = newest % HISTORY
        rows = []
        for d in drives:
            e = d.history[k]
            rows.append(e if e is not None and e[0] == newest else d.row(newest))
        # every row is of SYNC ``newest``: each drive's TPDO1 of it is fresh if it is the latest SYNC
        fresh = (newest == clock.index,) * len(rows)
        _, position, velocity, effort, jposition, jvelocity = zip(*rows, strict=True)
        enc = self._encoder_drives
        return make_sample(
            float(clock.stamp[newest % clock.RING]), Floats(position), Floats(velocity), Floats(effort),
            Floats([jposition[i] for i in enc]) if enc else _NONE,
            Floats([jvelocity[i] for i in enc]) if enc else _NONE, fresh, self._states.drive_hold())
