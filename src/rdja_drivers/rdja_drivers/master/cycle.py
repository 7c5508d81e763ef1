"""The cycle: one thread that, at each deadline, sends controlwords, set-points and SYNC, then decodes.

The cycle thread runs on absolute deadlines on ``time.perf_counter``, sleeping in between (receiving what
comes: late TPDOs, EMCY), timer slack 1 µs and nice -10 where Linux permits, so that it wakes on time on a
loaded host. One cycle (:meth:`Cycle._cycle`):

1. the command to apply is picked (:meth:`~rdja_drivers.master.commands.Commands._command_to_apply`);
2. the controlwords that changed go out (event-driven RPDO2, :meth:`Cycle._send_controlwords`);
3. one RPDO1 per drive with the command, limited and packed
   (:meth:`~rdja_drivers.master.commands.Commands._send_setpoints`);
4. SYNC (:meth:`Cycle._send_sync`): every drive applies the new set-point and samples its state on it;
5. the TPDO1s of this SYNC are received and decoded into a Sample for ``on_sample``
   (:meth:`~rdja_drivers.master.decoding.Decoding._decode`).

So the state sampled at SYNC k → command computed → sent before SYNC k+1 → acts from k+1 to k+2. A
deadline missed by more than a period is skipped and counted.

Lockstep (``lockstep=True``): no deadlines; after publishing a sample the cycle waits up to
``lockstep_wait`` s (wall clock) for the command answering it and then runs the next cycle at once
(:meth:`Cycle._await_answer`: an answer to an earlier sample does not end the wait at once). It waits only
while commands are coming (the last one younger than ``command_timeout`` of simulated time): with no
controller it simulates as fast as it can, with one it keeps step with it, and a controller that stalls
costs a cycle per ``lockstep_wait``, not a run of cycles without commands. Time is (SYNCs sent) x
``sync_period``, the clock of :class:`~rdja_drivers.sim.simulated_hardware.SimulatedHardware` in lockstep;
stamps and the command timeout use it. ``lockstep_rate`` > 0 caps the pace at that real-time factor (the
cycle sleeps when the simulated time runs ahead of ``lockstep_rate`` x the wall-clock time since the cycle
started; a stall is not made up by a burst beyond ``PACE_SLACK`` s of simulated time), so that observers in
other processes (a bag recorder) keep up with a composed graph that could otherwise outrun them.
"""

from __future__ import annotations

import threading
import time

from rdja_drivers.cia402 import CW_DISABLE_VOLTAGE, CW_ENABLE_OPERATION, CW_FAULT_RESET, DriveState, controlword_towards
from rdja_drivers.master.bus import raise_priority, set_timer_slack
from rdja_drivers.master.commands import Commands

__all__ = ["Cycle"]


class Cycle(Commands):
    """The cycle thread and one cycle."""

    #: Lockstep pacing: simulated time, s, the cycle may catch up by in a burst after a stall.
    PACE_SLACK = 0.02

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
        set_timer_slack(1000)
        # Lockstep has no deadlines and runs flat out: a raised priority would only starve its observers
        # (a bag recorder) on a busy host.
        self.counters.cycle_nice = raise_priority(0 if self.lockstep else self.CYCLE_NICE)
        T = self.sync_period
        deadline = time.perf_counter()
        pace = self.lockstep and self.lockstep_rate > 0.0
        pace_wall, pace_index = deadline, self._sync_index
        while not self._cycle_stop.is_set():
            if not self.lockstep:
                self._receive_until(deadline)      # late TPDOs, EMCY, heartbeats; else asleep until the deadline
                if self._cycle_failed:
                    return
                late = time.perf_counter() - deadline
                if late > T:
                    skipped = int(late // T)
                    self.counters.missed_cycles += skipped
                    self._skipped += skipped       # missing SYNCs for the timing watchdog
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
            if pace:
                pace_wall, pace_index = self._pace(pace_wall, pace_index)
            if self.lockstep and self._commands_allowed() and self._controller_present():
                self._await_answer()

    def _await_answer(self) -> None:
        """Lockstep: wait up to ``lockstep_wait`` s for the answer to the sample just published, a new
        command stamped with its stamp (or one that answers no sample: unstamped, or stamped with the wall
        clock). A new command answering an earlier sample (a controller working through a queue of
        samples, say after a stall of the host) gives the answer ``LOCKSTEP_LATE_PATIENCE`` s more, while
        the queue drains: the loop keeps step with the newest sample instead of staying a few SYNCs
        behind for good, which the delay compensation does not expect and which made the loop unstable. A
        controller that always answers late costs that much per cycle."""
        end = time.perf_counter() + self.lockstep_wait
        published, seen = self._published_ns, self._published_set
        late = False
        while not self._cycle_stop.is_set():
            cmd = self._command
            if cmd is not None and cmd is not self._last_applied:
                stamp = cmd[2]
                if stamp is None or stamp == published or stamp not in seen:
                    break
                if not late:
                    late = True
                    end = min(end, time.perf_counter() + self.LOCKSTEP_LATE_PATIENCE)
            remaining = end - time.perf_counter()
            if remaining <= 0.0:
                break
            self._command_event.wait(remaining)
            self._command_event.clear()

    def _pace(self, wall0: float, index0: int) -> tuple[float, int]:
        """Lockstep at most ``lockstep_rate`` x real time: sleep while the simulated time since ``index0``
        runs ahead of the wall-clock time since ``wall0`` (perf_counter s); the origin, moved on after a
        stall longer than ``PACE_SLACK``."""
        ahead = (self._sync_index - index0) * self.sync_period / self.lockstep_rate - (time.perf_counter() - wall0)
        if ahead > 0.0:
            self._cycle_stop.wait(ahead)
        elif -ahead * self.lockstep_rate > self.PACE_SLACK:
            return time.perf_counter(), self._sync_index
        return wall0, index0

    def _cycle(self) -> None:
        """One SYNC: command, controlwords, set-points, SYNC, this SYNC's TPDO1s decoded and published."""
        T = self.sync_period
        self._send_failed = False
        values = self._command_to_apply()
        self._send_controlwords()
        self._send_setpoints(values)
        t_sync = self._send_sync()
        if self._send_failed:
            self._fail_streak += 1
            if self._fail_streak >= self.BUS_FAIL_CYCLES:
                self._bus_error(f"sends failed in {self._fail_streak} consecutive cycles: {self.last_error}")
                return
        else:
            self._fail_streak = 0
        # this SYNC's TPDO1s, received here (no hand-off from another thread)
        if self.lockstep:
            wait = self.LOCKSTEP_TPDO_WAIT          # while every drive answers; else LOCKSTEP_TPDO_WAIT_MISSING
            for d in self._drives:
                if d.missing:
                    wait = self.LOCKSTEP_TPDO_WAIT_MISSING
                    break
        else:
            wait = 0.8 * T
        if not self._receive_until(t_sync + wait, complete=True):
            if self._cycle_failed:
                return
            self.counters.late_tpdo += 1
        self._decode()

    def _send_controlwords(self) -> None:
        """The controlwords that step each drive towards its target (event-driven RPDO2), repeated when
        unanswered for ``CW_REPEAT`` cycles. A held drive (quick stop active) is told to enable operation only
        once a command's set-point has gone out with a SYNC before (``armed``): enable operation acts on
        receipt, and the drive then applies the target it latched last, which during the hold was zero
        torque (in the composed loop on a loaded host, zero torque for the 10 ms to the next SYNC let a held
        1 N m sag the output 4 mrad at the take-over)."""
        for d in self._drives:
            if (d.state is DriveState.OPERATION_ENABLED and d.target is DriveState.OPERATION_ENABLED
                    and d.last_cw == CW_ENABLE_OPERATION):
                d.cw_age += 1                 # enabled and told so: what the general case below does
                continue
            if (d.state is DriveState.QUICK_STOP_ACTIVE and d.target is DriveState.OPERATION_ENABLED
                    and not d.armed):
                continue                      # this cycle's set-point first (see above)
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

    def _send_sync(self) -> float:
        """Send SYNC k (recording its time and stamp, counting the period); the perf_counter after it, s."""
        self._tpdo_complete = False
        index = self._sync_index = self._sync_index + 1
        k = index % self.SYNC_RING
        self._sync_perf[k] = time.perf_counter()
        self._sync_stamp[k] = index * self.sync_period if self.lockstep else time.time()    # (self.now)
        if not self._send(self._sync_msg):
            self._sync_index -= 1
        t_sync = time.perf_counter()
        last = self._t_last_sync
        if last is not None:
            c = self.counters
            self._periods[c.cycles % self.PERIOD_WINDOW] = t_sync - last
            c.cycles += 1
        self._t_last_sync = t_sync
        return t_sync
