"""The simulated hardware: CiA 402 drive emulators and the plant on a python-can ``virtual`` bus.

:class:`SimulatedHardware` opens its own ``virtual`` Bus on the master's channel (python-can's virtual
buses connect within one process, so it runs in the driver's process) and serves it from a thread of its
own: every frame the master sends is answered by the :class:`~rdja_drivers.sim.drive.SimDrive` it is
addressed to, exactly as drives on a wire would.

Time. In wall-clock mode (the default) the plant follows the frames' timestamps: before a frame is
handled, the plant is integrated up to the moment it was sent, in steps of at most 0.1 ms, so a SYNC
samples the state at the SYNC and the set-points latched on it act from then on (zero-order hold).
Plant steps are a fixed 0.1 ms (the remainder carries over), so the plant's time trails the frames'
by less than a step; while every drive is off and the plant is at rest, time passes without steps.
While both RDJ-DA drives hold a torque that does not depend on the state (torque mode, no limit near:
:meth:`~rdja_drivers.sim.drive.SimDrive.held_torque`) and the hard stop is out of reach, the stretch is
one exact ZOH step instead, the same state the substeps give for a tenth of the work.
Without frames the plant is brought up to the present every 2 ms, so it keeps
moving when the master falls silent; the drives' RPDO deadline monitoring runs on the same clock. If
the simulation thread itself was not scheduled for more than ``STALL`` s (a loaded host), the plant
still integrates that time (at most ``MAX_CATCH_UP`` s; a longer gap is skipped and counted), but the
drives' timers move on by it: a stall of the simulation is not a dead master. In lockstep mode
each SYNC advances the plant by exactly one SYNC period and nothing else moves time: the simulation runs
as fast as the master cycles, and its time is (number of SYNCs) x period from the start.

In both modes an external wrench stamped ahead of the simulation's time (at most ``SCHEDULE_HORIZON``)
acts from its stamp: in lockstep from the first SYNC period starting at or after it, in wall clock from
the stamp itself (the plant is integrated up to it, the wrench set, the integration goes on), so a test or
a demo can schedule an excitation however late its messages go out and however loaded the host is. A
wrench stamped at or before the simulation's time (or unstamped) acts from its arrival and replaces the
schedule.

The arm's motors have holding brakes, engaged whenever their drive's power stage is off (the
antagonistic springs are pre-tensioned and would otherwise unwind a free motor).

Ground truth is handed to ``on_ground_truth(stamp, names, position, velocity, effort)`` after every
SYNC (and every 2 ms while there is none), from the simulation thread; the names and fields are those
of :mod:`rdja_drivers.sim.plant`. What a SYNC sets off besides the TPDOs (the drives' timers, the ground
truth) waits until the bus has been quiet for ``AFTER_SYNC`` s or the next frame comes, whichever is
first, with the plant still at the SYNC: the master's cycle, which shares the GIL, takes the TPDOs first.
"""

from __future__ import annotations

import bisect
import contextlib
import math
import queue
import threading
import time
from collections.abc import Callable, Sequence

import can
import numpy as np
import numpy.typing as npt

from rdja_drivers.frame import Frame
from rdja_drivers.hardware import ArmSimSpec, HardwareSpec
from rdja_drivers.master.bus import CAN_ERR_BUSOFF
from rdja_drivers.pdo import SYNC_COB_ID
from rdja_drivers.sim.drive import HoldGains, SimDrive
from rdja_drivers.sim.plant import ArmPlant, RdjaPlant, make_plant

__all__ = ["GroundTruthCallback", "SimulatedHardware"]

Vec = npt.NDArray[np.float64]
GroundTruthCallback = Callable[[float, Sequence[str], Sequence[float], Sequence[float], Sequence[float]], None]

#: Longest stretch integrated in one go after a stall, s; a longer gap is skipped (and counted).
MAX_CATCH_UP = 0.25


#: Bandwidth (Hz) and damping ratio of the simulated RDJ-DA drives' quick-stop position hold (assumption:
#: a servo drive's position loop; 40 Hz holds a few N m at the output within a few mrad).
HOLD_BANDWIDTH = 40.0
HOLD_DAMPING = 0.7


def rdja_hold_gains(plant: RdjaPlant) -> list[HoldGains]:
    """Motor-shaft PID gains of each torque-mode drive's quick-stop hold, placed on the actuator inertia
    reflected to its motor (M_A,ii / N_i^2): kp = J w^2, kd = 2 zeta J w, ki = kp w / 10."""
    w = 2.0 * math.pi * HOLD_BANDWIDTH
    out = []
    for i, N in enumerate(plant.N):
        J = float(plant.model.M_A[i, i]) / float(N) ** 2
        kp = J * w * w
        out.append(HoldGains(kp=kp, ki=kp * w / 10.0, kd=2.0 * HOLD_DAMPING * J * w))
    return out


class SimulatedHardware:
    """Drive emulators and plant physics serving a python-can virtual bus from their own thread."""

    #: Longest wait for a frame before the plant is brought up to the present, s.
    IDLE_TICK = 0.002
    #: A gap in the simulation thread's own schedule longer than this is not held against the master, s.
    STALL = 0.02
    #: After answering a SYNC, the drives' timers and the ground truth wait this long for the bus to go
    #: quiet, s: the master takes the TPDOs and publishes the states first (they share the GIL).
    AFTER_SYNC = 2.5e-4
    #: Wall clock: a frame taken up more than this after the master sent it finds the simulation behind
    #: the master (its thread starved of the GIL or the CPU), s. The simulation's clock jumps to this lag
    #: with the plant standing still (the time skipped is counted, the drives' timers move on with it, as
    #: after a stall of the thread), the frame is handled then, and a SYNC that old is not answered: a
    #: drive answers within its cycle. Handled in order at their own times instead, a backlog handed the
    #: loop samples and applied its commands that late (1.1 s on a loaded host: the loop ran away while
    #: the master saw fresh commands); integrated up to the present under the torque in force, it ran the
    #: motors open loop for that long. So the loop's delay stays bounded; the SYNCs unanswered are counted.
    MAX_LAG = 0.01
    #: An external wrench stamped at most this far ahead of the simulation's time acts from its stamp on (a
    #: schedule); any other stamp (the past, or another clock) acts from its arrival, s.
    SCHEDULE_HORIZON = 1.0
    #: Wall clock: a scheduled wrench starts within half of this of its stamp (the plant's step up to the
    #: stamp is a whole number of these, so the ZOH steps of a few lengths are cached), s.
    SCHEDULE_RESOLUTION = 1e-5

    def __init__(self, hw: HardwareSpec, channel: str, sync_period: float, *, lockstep: bool = False,
                 on_ground_truth: GroundTruthCallback | None = None,
                 on_error: Callable[[str], None] | None = None) -> None:
        if not (math.isfinite(sync_period) and sync_period > 0.0):
            raise ValueError(f"sync_period must be finite and > 0, got {sync_period}")
        self.hw = hw
        self.channel = channel
        self.sync_period = sync_period
        self.lockstep = lockstep
        self.on_ground_truth = on_ground_truth
        self.on_error = on_error
        self.plant: RdjaPlant | ArmPlant = make_plant(hw)
        encoders = {e.drive: e for e in hw.joint_encoders}
        servo = hw.sim if isinstance(hw.sim, ArmSimSpec) else None
        holds = rdja_hold_gains(self.plant) if isinstance(self.plant, RdjaPlant) else [None] * len(hw.drives)
        self.drives = [SimDrive(d, sync_period, encoders.get(d.name), servo, hold)
                       for d, hold in zip(hw.drives, holds, strict=True)]
        self._by_id = {d.id: d for d in self.drives}
        joints = list(hw.joint_names)
        self._joint_of = [joints.index(encoders[d.name].name) if d.name in encoders else -1 for d in hw.drives]
        self._joints_read = any(j >= 0 for j in self._joint_of)     # a drive reads a joint encoder
        self._requests: queue.SimpleQueue[tuple[str, object, object]] = queue.SimpleQueue()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._bus: can.BusABC | None = None
        self._t0 = 0.0
        self._last_poll = -math.inf
        self._last_truth = -math.inf
        self._after_sync: float | None = None   # the time of a SYNC answered whose timers and truth are due
        self._scheduled: list[tuple[float, Vec, Vec]] = []   # (stamp s, force, torque), by stamp
        self.syncs = 0
        self.frames_in = 0
        self.frames_out = 0
        self.skipped = 0.0          # s of plant time skipped after stalls longer than MAX_CATCH_UP
        self.stalls = 0             # stalls of the simulation thread longer than STALL
        self.late_frames = 0        # frames taken up more than MAX_LAG after they were sent
        self.unanswered = 0         # SYNCs among them, not answered
        self._tick = max(self.IDLE_TICK, sync_period)
        self._carry = 0.0
        self.error: str | None = None
        #: Where the drives' answers go instead of the virtual bus (the synchronous bus sets it).
        self.deliver: Callable[[list[tuple[int, bytes]]], None] | None = None
        #: With ``deliver``: hands an error frame (its error-class id) to the master's end of the bus.
        self.deliver_error: Callable[[int], None] | None = None

    # ---------------------------------------------------------------------------------- control

    def start(self) -> None:
        """Open the bus and start serving it."""
        if self._thread is not None:
            return
        self._bus = can.Bus(interface="virtual", channel=self.channel, receive_own_messages=False)
        self._t0 = time.time()
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name="sim-drives", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        """Stop the thread and close the bus."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None
        if self._bus is not None:
            self._bus.shutdown()
            self._bus = None

    @property
    def running(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    def set_external(self, force: npt.ArrayLike, torque: npt.ArrayLike, stamp: float | None = None) -> None:
        """External wrench on the plant (RDJ-DA: torque z at the output; arm: force x, y at the end effector).

        A ``stamp`` (s, the simulation's time: from the start in lockstep, epoch seconds in wall clock) up to
        ``SCHEDULE_HORIZON`` ahead schedules it: it acts from the first SYNC period starting at or after the
        stamp (lockstep) or from the stamp (wall clock), however late the message was sent. Otherwise it
        acts from its arrival and replaces what was scheduled."""
        f = np.asarray(force, dtype=float).reshape(3)
        tq = np.asarray(torque, dtype=float).reshape(3)
        if not (np.all(np.isfinite(f)) and np.all(np.isfinite(tq))):
            raise ValueError(f"external wrench must be finite, got force {f.tolist()} torque {tq.tolist()}")
        if stamp is not None and not math.isfinite(stamp):
            raise ValueError(f"external wrench stamp must be finite, got {stamp}")
        self._requests.put(("wrench", (f, tq), stamp))

    def inject_fault(self, drive: str, code: int = 0x2310) -> None:
        """Make drive ``drive`` fault (EMCY ``code`` on the bus, statusword Fault) as its own monitoring would."""
        self.hw.drive(drive)
        if not 0x1000 <= code <= 0xFFFF:
            raise ValueError(f"an EMCY error code is 0x1000..0xFFFF, got 0x{code:X}")
        self._requests.put(("fault", drive, code))

    def inject_bus_off(self) -> None:
        """Put a bus-off error frame on the bus (SocketCAN's error class CAN_ERR_BUSOFF, as a controller that
        left the bus after too many errors reports it): the master's bus-off handling re-initialises the bus."""
        self._requests.put(("bus_off", None, None))

    def now(self) -> float:
        """The plant's time as a stamp, s (wall clock: epoch seconds; lockstep: from the start)."""
        if self.lockstep:
            return self.syncs * self.sync_period
        return self._t0 + self.plant.t

    # ------------------------------------------------------------------------------------ thread

    def _run(self) -> None:
        bus = self._bus
        assert bus is not None
        last_run = time.time()
        try:
            while not self._stop.is_set():
                self._serve_requests()
                if self._after_sync is not None:
                    msg = bus.recv(timeout=self.AFTER_SYNC)
                    self.after_sync()           # the plant is still at the SYNC: nothing has advanced it
                else:
                    msg = bus.recv(timeout=self._tick if not self.lockstep else 0.05)
                if not self.lockstep:
                    now = time.time()
                    if now - last_run > self.STALL:
                        self._stalled(now - last_run - self._tick)
                    last_run = now
                if msg is None:
                    if not self.lockstep:
                        self.idle(now)
                    continue
                if msg.is_error_frame or msg.is_remote_frame:
                    continue
                self.frame(msg.arbitration_id, bytes(msg.data), float(msg.timestamp))
        except Exception as exc:   # the simulation must not die silently: report, then stop the drives
            self.fail(exc)

    def frame(self, can_id: int, data: bytes, timestamp: float) -> None:
        """One frame from the master, sent at ``timestamp`` (wall clock, s): the plant is brought up to
        that time (lockstep: a SYNC advances it one period; a set-point that waits for the SYNC, it leaves to
        the next frame) and the drive it is addressed to answers."""
        self.frames_in += 1
        if self.lockstep:
            if can_id == SYNC_COB_ID:
                if self._scheduled:
                    self._apply_scheduled()
                self._advance_by(self.sync_period)
                syncs = self.syncs = self.syncs + 1
                self._handle_sync(syncs * self.sync_period)      # (now())
                return
            t = self.syncs * self.sync_period                  # (now())
            if can_id != 0x000:                                 # (_handle of a frame to one drive)
                drive = self._by_id.get(can_id & 0x7F)
                if drive is not None:
                    frames = drive.receive(can_id, data, t)
                    if frames:
                        self._send(frames)
                return
        else:
            t = timestamp
            lag = time.time() - timestamp
            late = lag > self.MAX_LAG
            if late:
                t = timestamp + (lag - self.MAX_LAG)
                self.late_frames += 1
                self._skip_to(t)
            drive = self._by_id.get(can_id & 0x7F)
            if drive is None or not drive.latches(can_id, data):
                self._advance_to(t)     # (a set-point acts from the next SYNC: the plant moves on then)
            if can_id == SYNC_COB_ID:
                self.syncs += 1
                if late:
                    self._handle_sync(t, answer=False)
                    return
        self._handle(can_id, data, t)

    def after_sync(self) -> None:
        """What the last SYNC set off besides the TPDOs (the drives' timers, the ground truth), if due."""
        t_sync, self._after_sync = self._after_sync, None
        if t_sync is not None:
            self._last_poll = t_sync                # self._poll(t_sync), written out
            for d in self.drives:
                frames = d.poll(t_sync)
                if frames:
                    self._send(frames)
            if self.on_ground_truth is not None:
                self._publish_truth()

    def idle(self, now: float) -> None:
        """Wall clock, no frame for a while: the plant up to ``now``, the drives' timers, the ground truth."""
        self._advance_to(now)
        if now - self._last_poll >= self.IDLE_TICK:
            self._poll(now)
        if now - self._last_truth >= self.IDLE_TICK:
            self._publish_truth()

    def fail(self, exc: Exception) -> None:
        """The simulation must not die silently: report, then stop the drives."""
        self.error = f"simulation stopped: {type(exc).__name__}: {exc}"
        for d in self.drives:
            self._send(d.inject_fault(0x6000, self.now()))
        if self.on_error is not None:
            self.on_error(self.error)

    def _stalled(self, gap: float) -> None:
        """The thread was not scheduled for ``gap`` s: the drives' timers move on by it."""
        if gap <= 0.0:
            return
        self.stalls += 1
        for d in self.drives:
            d.shift_timers(gap)

    def _serve_requests(self) -> None:
        while not self._requests.empty():
            try:
                kind, a, b = self._requests.get_nowait()
            except queue.Empty:
                return
            if kind == "wrench":
                assert isinstance(a, tuple)
                force, torque = a
                now = self.now()
                if isinstance(b, float) and now + self._STAMP_TOLERANCE < b <= now + self.SCHEDULE_HORIZON:
                    bisect.insort(self._scheduled, (b, force, torque), key=lambda item: item[0])
                else:
                    self._scheduled.clear()     # a wrench that acts on arrival replaces any schedule
                    self.plant.set_external(force, torque)
            elif kind == "fault":
                drive = next(d for d in self.drives if d.spec.name == a)
                assert isinstance(b, int)
                self._send(drive.inject_fault(b, self.now()))
            elif kind == "bus_off":
                if self.deliver_error is not None:
                    self.deliver_error(CAN_ERR_BUSOFF)
                elif self._bus is not None:
                    with contextlib.suppress(can.CanError):
                        self._bus.send(can.Message(arbitration_id=CAN_ERR_BUSOFF, is_error_frame=True,
                                                   is_extended_id=False, data=bytes(8)))

    #: Stamps are ns from a float time: a stamp this close to the simulation's time is that time, s.
    _STAMP_TOLERANCE = 1e-7

    def _apply_scheduled(self) -> None:
        """Lockstep, before a SYNC period starts: the newest scheduled wrench due by now acts from here on."""
        due = self.now() + self._STAMP_TOLERANCE
        latest = None
        while self._scheduled and self._scheduled[0][0] <= due:
            latest = self._scheduled.pop(0)
        if latest is not None:
            self.plant.set_external(latest[1], latest[2])

    def _handle(self, can_id: int, data: bytes, t: float) -> None:
        if can_id == SYNC_COB_ID:
            self._handle_sync(t)
            return
        if can_id == 0x000:
            for d in self.drives:
                self._send(d.receive(can_id, data, t))
            return
        drive = self._by_id.get(can_id & 0x7F)
        if drive is not None:
            frames = drive.receive(can_id, data, t)
            if frames:                      # (a set-point has no answer)
                self._send(frames)
        # The timers run on SYNC and when the bus is idle, never between the frames of one cycle: the
        # RPDOs queued behind this frame were sent before it was handled.

    def _handle_sync(self, t: float, answer: bool = True) -> None:
        """The drives take up SYNC at ``t`` (their set-points latch) and answer it, unless ``answer`` is
        False (a SYNC found too late: see MAX_LAG)."""
        theta, omega = self.plant.shaft_state()
        out = []
        if self._joints_read:
            joints = self.plant.joint_angles()
            for d, j, th, om in zip(self.drives, self._joint_of, theta, omega, strict=True):
                out += d.sync(t, th, om, float(joints[j]) if j >= 0 else 0.0)
        else:
            for d, th, om in zip(self.drives, theta, omega, strict=True):
                out += d.sync(t, th, om, 0.0)
        if answer:
            self._send(out)
        else:
            self.unanswered += 1
        self._after_sync = t                # timers and truth once the master has the TPDOs

    def _poll(self, t: float) -> None:
        self._last_poll = t
        for d in self.drives:
            frames = d.poll(t)
            if frames:
                self._send(frames)

    def _send(self, frames: list[tuple[int, bytes]]) -> None:
        if self.deliver is not None:
            if frames:
                self.frames_out += len(frames)
                self.deliver(frames)
            return
        bus = self._bus
        if bus is None:
            return
        for cob, data in frames:
            try:
                bus.send(Frame(arbitration_id=cob, data=data, is_extended_id=False))
                self.frames_out += 1
            except can.CanError:
                return

    def _publish_truth(self) -> None:
        if self.on_ground_truth is None:
            return
        stamp = self.now()
        self._last_truth = time.time()
        pos, vel, eff = self.plant.ground_truth()
        self.on_ground_truth(stamp, self.plant.ground_truth_names, pos, vel, eff)

    # ----------------------------------------------------------------------------------- physics

    def _advance_to(self, t_wall: float) -> None:
        """Wall clock: the plant up to ``t_wall``, each scheduled wrench due by then set at its stamp."""
        scheduled = self._scheduled
        while scheduled and scheduled[0][0] <= t_wall:
            stamp, force, torque = scheduled.pop(0)
            self._integrate_to(stamp)           # (nothing if the plant is past it: after a skip, at once)
            self._close_carry()
            self.plant.set_external(force, torque)
        self._integrate_to(t_wall)

    def _close_carry(self) -> None:
        """Wall clock: the time carried over (less than a substep) integrated now, to SCHEDULE_RESOLUTION,
        so that a scheduled wrench starts at its stamp and not up to a substep before it."""
        res = self.SCHEDULE_RESOLUTION
        n = round(self._carry / res)
        if n <= 0:
            return
        plant = self.plant
        h = min(n * res, plant.substep)
        self._carry = max(0.0, self._carry - h)
        held = [not d.powered for d in self.drives]
        if all(held) and plant.at_rest():
            plant.t += h
            return
        theta, omega = plant.shaft_state()
        plant.step(h, [d.motor_torque(theta[i], omega[i], h) for i, d in enumerate(self.drives)], held)

    def _integrate_to(self, t_wall: float) -> None:
        dt = t_wall - (self._t0 + self.plant.t + self._carry)
        if dt <= 0.0:
            return
        if dt > MAX_CATCH_UP:
            skip = dt - MAX_CATCH_UP
            self._t0 += skip
            self.skipped += skip
            dt = MAX_CATCH_UP
        self._advance_by(dt)

    def _skip_to(self, t_wall: float) -> None:
        """The simulation's clock to ``t_wall`` with the plant standing still (see MAX_LAG)."""
        gap = t_wall - (self._t0 + self.plant.t + self._carry)
        if gap <= 0.0:
            return
        self._t0 += gap
        self.skipped += gap
        for d in self.drives:
            d.shift_timers(gap)

    def _advance_by(self, dt: float) -> None:
        h = self.plant.substep
        total = dt + self._carry
        n = math.floor(total / h + 1e-6)
        self._carry = max(0.0, total - n * h)
        if n <= 0:
            return
        plant = self.plant
        # (first: held torques need both drives powered, so the branch below would not have been taken)
        if n > 1 and isinstance(plant, RdjaPlant) and self._advance_held(plant, n * h):
            return
        held = [not d.powered for d in self.drives]
        if all(held) and plant.at_rest():
            plant.t += n * h                    # nothing can move: no torque, nothing out of balance
            return
        step, shaft_state = plant.step, plant.shaft_state
        torque = [d.motor_torque for d in self.drives]
        if len(torque) == 2:                    # the RDJ-DA: 10 substeps a SYNC, unrolled
            torque1, torque2 = torque
            for _ in range(n):
                (theta1, theta2), (omega1, omega2) = shaft_state()
                step(h, (torque1(theta1, omega1, h), torque2(theta2, omega2, h)), held)
            return
        if len(torque) == 3:                    # the arm: alike, 5 substeps a SYNC
            torque1, torque2, torque3 = torque
            for _ in range(n):
                (theta1, theta2, theta3), (omega1, omega2, omega3) = shaft_state()
                step(h, (torque1(theta1, omega1, h), torque2(theta2, omega2, h), torque3(theta3, omega3, h)), held)
            return
        for _ in range(n):
            theta, omega = shaft_state()
            step(h, [f(theta[i], omega[i], h) for i, f in enumerate(torque)], held)

    def _advance_held(self, plant: RdjaPlant, dt: float) -> bool:
        """The RDJ-DA over ``dt`` in one exact step, if both drives hold a torque that does not depend on the
        state at its start and at its end (:meth:`SimDrive.held_torque`) and the hard stop stays out of it:
        what the substeps would give, for a tenth of the work. False (nothing changed) if not."""
        d1, d2 = self.drives
        (theta1, theta2), (omega1, omega2) = plant.shaft_state()
        u1 = d1.held_torque(theta1, omega1)
        if u1 is None:
            return False
        u2 = d2.held_torque(theta2, omega2)
        if u2 is None:
            return False
        before = plant.saved()
        if not plant.step_held(dt, (u1, u2)):
            return False
        (theta1, theta2), (omega1, omega2) = plant.shaft_state()
        if d1.held_torque(theta1, omega1) != u1 or d2.held_torque(theta2, omega2) != u2:
            plant.restore(before)
            return False
        d1.torque, d2.torque = u1, u2
        return True
