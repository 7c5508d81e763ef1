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
:meth:`~rdja_drivers.sim.drive.SimDrive.held_torque`), no stop is within reach and the plant has no dry
friction, the stretch is one exact ZOH step instead, the same state the substeps give for a tenth of the work.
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

The object is a few collaborators, each owning its state: the clock (``clock``,
:class:`~rdja_drivers.sim.sim_clock.SimClock`: time keeping and its counters), the drives and their frames
(``frames``, :class:`~rdja_drivers.sim.drive_frames.DriveFrames`), the physics (``stepper``,
:class:`~rdja_drivers.sim.plant_stepper.PlantStepper`), the wrench schedule (``wrenches``,
:class:`~rdja_drivers.sim.wrench_schedule.WrenchSchedule`) and the ground truth (``truth``,
:class:`GroundTruthOut`); this class runs the thread, the bus and the order of what a frame sets off.

The arm's motors have holding brakes, engaged whenever their drive's power stage is off (the
antagonistic springs are pre-tensioned and would otherwise unwind a free motor).

Ground truth is handed to ``on_ground_truth(stamp, names, position, velocity, effort)`` after every
SYNC (and every 2 ms while there is none), from the simulation thread; the names and fields are those
of :mod:`rdja_drivers.sim.plant`: the plant's own state, also where the plant is not the model (a plant
file's mechanism and non-ideal effects, ``plant``; the encoders' noise is the drives', not the truth's).
What a SYNC sets off besides the TPDOs (the drives' timers, the ground truth) waits until the bus has
been quiet for ``AFTER_SYNC`` s or the next frame comes, whichever is first, with the plant still at the
SYNC: the master's cycle, which shares the GIL, takes the TPDOs first.
"""

from __future__ import annotations

import contextlib
import math
import queue
import threading
import time
from collections.abc import Callable, Sequence

import can
import numpy as np
import numpy.typing as npt

from rdja_description.rdja.plant_file import PlantFile
from rdja_drivers.frame import Frame
from rdja_drivers.hardware import HardwareSpec
from rdja_drivers.master.bus import CAN_ERR_BUSOFF
from rdja_drivers.pdo import SYNC_COB_ID
from rdja_drivers.sim.drive_frames import DriveFrames, rdja_hold_gains, to_all
from rdja_drivers.sim.emulated import EmulatedDrive
from rdja_drivers.sim.encoder_noise import EncoderNoise
from rdja_drivers.sim.plant import ArmPlant, RdjaPlant, make_plant
from rdja_drivers.sim.plant_stepper import PlantStepper
from rdja_drivers.sim.sim_clock import MAX_CATCH_UP, SimClock
from rdja_drivers.sim.wrench_schedule import WrenchSchedule

__all__ = ["MAX_CATCH_UP", "GroundTruthCallback", "GroundTruthOut", "SimulatedHardware", "rdja_hold_gains"]

Vec = npt.NDArray[np.float64]
GroundTruthCallback = Callable[[float, Sequence[str], Sequence[float], Sequence[float], Sequence[float]], None]


class GroundTruthOut:
    """The plant's true state handed to a callback (``on_ground_truth``), stamped with the simulation's time."""

    def __init__(self, callback: GroundTruthCallback | None, plant: RdjaPlant | ArmPlant,
                 now: Callable[[], float], on_event: Callable[[str], None] | None = None) -> None:
        self.callback = callback
        self.plant = plant
        self.now = now
        self.on_event = on_event
        self.last = -math.inf          # wall clock of the last one, s

    def publish(self) -> None:
        if self.on_event is not None:
            for text in self.plant.events():       # (an end stop hit: reported as it happens)
                self.on_event(text)
        callback = self.callback
        if callback is None:
            return
        stamp = self.now()
        self.last = time.time()
        plant = self.plant
        pos, vel, eff = plant.ground_truth()
        callback(stamp, plant.ground_truth_names, pos, vel, eff)


def _encoder_noise(hw: HardwareSpec, plant: PlantFile | None) -> EncoderNoise | None:
    """The motor encoders' noise of a plant file (None: none)."""
    if plant is None or not any(plant.nonideal.encoder_noise):
        return None
    return EncoderNoise(plant.nonideal.encoder_noise, [d.counts_per_rev for d in hw.drives], plant.nonideal.seed)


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
    SCHEDULE_HORIZON = WrenchSchedule.HORIZON
    #: Wall clock: a scheduled wrench starts within half of this of its stamp (the plant's step up to the
    #: stamp is a whole number of these, so the ZOH steps of a few lengths are cached), s.
    SCHEDULE_RESOLUTION = 1e-5

    def __init__(self, hw: HardwareSpec, channel: str, sync_period: float, *, lockstep: bool = False,
                 on_ground_truth: GroundTruthCallback | None = None,
                 on_error: Callable[[str], None] | None = None, plant: PlantFile | None = None) -> None:
        """``plant``: the simulated plant's own mechanism and non-ideal effects (a plant file, checked against
        the hardware: :func:`~rdja_drivers.sim.plant.check_plant_file`); None: the hardware's parameter set."""
        if not (math.isfinite(sync_period) and sync_period > 0.0):
            raise ValueError(f"sync_period must be finite and > 0, got {sync_period}")
        self.hw = hw
        self.channel = channel
        self.on_error = on_error
        #: The plant's mechanism: a plant file's name, or the hardware's parameter set's.
        self.plant_name = plant.name if plant is not None else hw.parameter_set
        model = make_plant(hw, plant)
        self.clock = SimClock(model, sync_period, lockstep)
        self.frames = DriveFrames(hw, sync_period, model, self._send, _encoder_noise(hw, plant))
        self.stepper = PlantStepper(model, self.frames.drives)
        self.wrenches = WrenchSchedule(model)
        self.truth = GroundTruthOut(on_ground_truth, model, self.clock.now, on_error)
        self._requests: queue.SimpleQueue[tuple[str, object, object]] = queue.SimpleQueue()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._bus: can.BusABC | None = None
        self._after_sync: float | None = None   # the time of a SYNC answered whose timers and truth are due
        self._tick = max(self.IDLE_TICK, sync_period)
        self.frames_in = 0
        self.frames_out = 0
        self.error: str | None = None
        #: Where the drives' answers go instead of the virtual bus (the synchronous bus sets it).
        self.deliver: Callable[[list[tuple[int, bytes]]], None] | None = None
        #: With ``deliver``: hands an error frame (its error-class id) to the master's end of the bus.
        self.deliver_error: Callable[[int], None] | None = None

    # ------------------------------------------------------------------------------ the parts' figures

    @property
    def plant(self) -> RdjaPlant | ArmPlant:
        return self.stepper.plant

    @property
    def drives(self) -> list[EmulatedDrive]:
        return self.frames.drives

    @property
    def sync_period(self) -> float:
        return self.clock.sync_period

    @property
    def lockstep(self) -> bool:
        return self.clock.lockstep

    @property
    def syncs(self) -> int:
        return self.clock.syncs

    @property
    def skipped(self) -> float:
        """s of plant time skipped after stalls longer than MAX_CATCH_UP and to catch up with late frames."""
        return self.clock.skipped

    @property
    def stalls(self) -> int:
        """Stalls of the simulation thread longer than STALL."""
        return self.clock.stalls

    @property
    def late_frames(self) -> int:
        """Frames taken up more than MAX_LAG after they were sent."""
        return self.clock.late_frames

    @property
    def unanswered(self) -> int:
        """SYNCs among the late frames, not answered."""
        return self.clock.unanswered

    @property
    def sync_pending(self) -> bool:
        """Whether what the last SYNC set off besides the TPDOs (timers, ground truth) is still due."""
        return self._after_sync is not None

    @property
    def has_requests(self) -> bool:
        """Whether wrenches, faults or bus-off requests from other threads wait to be served."""
        return not self._requests.empty()

    # ---------------------------------------------------------------------------------- control

    def start(self) -> None:
        """Open the bus and start serving it."""
        if self._thread is not None:
            return
        self._bus = can.Bus(interface="virtual", channel=self.channel, receive_own_messages=False)
        self.restart_clock()
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name="sim-drives", daemon=True)
        self._thread.start()

    def restart_clock(self, t0: float | None = None) -> None:
        """Wall clock: the plant's time 0 is now (or ``t0``, epoch s)."""
        self.clock.t0 = time.time() if t0 is None else t0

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

    def pull_off_bus(self, drive: str, off: bool = True) -> None:
        """Take drive ``drive`` off the bus (it hears and sends nothing; its own monitoring goes on) or back."""
        self.drives[self.hw.actuator_names.index(self.hw.drive(drive).name)].pull_off_bus(off)

    def inject_bus_off(self) -> None:
        """Put a bus-off error frame on the bus (SocketCAN's error class CAN_ERR_BUSOFF, as a controller that
        left the bus after too many errors reports it): the master's bus-off handling re-initialises the bus."""
        self._requests.put(("bus_off", None, None))

    def now(self) -> float:
        """The plant's time as a stamp, s (wall clock: epoch seconds; lockstep: from the start)."""
        return self.clock.now()

    # ------------------------------------------------------------------------------------ thread

    def _run(self) -> None:
        bus = self._bus
        assert bus is not None
        last_run = time.time()
        try:
            while not self._stop.is_set():
                self.serve_requests()
                if self._after_sync is not None:
                    msg = bus.recv(timeout=self.AFTER_SYNC)
                    self.after_sync()           # the plant is still at the SYNC: nothing has advanced it
                else:
                    msg = bus.recv(timeout=self._tick if not self.lockstep else 0.05)
                if not self.lockstep:
                    now = time.time()
                    if now - last_run > self.STALL:
                        self.stalled(now - last_run - self._tick)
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
        clock = self.clock
        if clock.lockstep:
            if can_id == SYNC_COB_ID:
                if self.wrenches:
                    self.wrenches.apply_due(clock.syncs * clock.sync_period)     # (now())
                self.advance(clock.sync_period)
                syncs = clock.syncs = clock.syncs + 1
                self._handle_sync(syncs * clock.sync_period)      # (now())
                return
            t = clock.syncs * clock.sync_period                  # (now())
            if not to_all(can_id):                              # (DriveFrames.receive of a frame to one drive)
                drive = self.frames.by_id.get(can_id & 0x7F)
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
                clock.late_frames += 1
                self._skip_to(t)
            drive = self.frames.by_id.get(can_id & 0x7F)
            if drive is None or not drive.latches(can_id, data):
                self._advance_to(t)     # (a set-point acts from the next SYNC: the plant moves on then)
            if can_id == SYNC_COB_ID:
                clock.syncs += 1
                if late:
                    self._handle_sync(t, answer=False)
                    return
        if can_id == SYNC_COB_ID:
            self._handle_sync(t)
            return
        self.frames.receive(can_id, data, t)
        # The timers run on SYNC and when the bus is idle, never between the frames of one cycle: the
        # RPDOs queued behind this frame were sent before it was handled.

    def after_sync(self) -> None:
        """What the last SYNC set off besides the TPDOs (the drives' timers, the ground truth), if due."""
        t_sync, self._after_sync = self._after_sync, None
        if t_sync is not None:
            self.frames.poll(t_sync)
            self.truth.publish()

    def idle(self, now: float) -> None:
        """Wall clock, no frame for a while: the plant up to ``now``, the drives' timers, the ground truth."""
        self._advance_to(now)
        if now - self.frames.last_poll >= self.IDLE_TICK:
            self.frames.poll(now)
        if now - self.truth.last >= self.IDLE_TICK:
            self.truth.publish()

    def fail(self, exc: Exception) -> None:
        """The simulation must not die silently: report, then stop the drives."""
        self.error = f"simulation stopped: {type(exc).__name__}: {exc}"
        for d in self.drives:
            self._send(d.inject_fault(0x6000, self.now()))
        if self.on_error is not None:
            self.on_error(self.error)

    def stalled(self, gap: float) -> None:
        """The thread was not scheduled for ``gap`` s: the drives' timers move on by it."""
        if gap <= 0.0:
            return
        self.clock.stalls += 1
        for d in self.drives:
            d.shift_timers(gap)

    def serve_requests(self) -> None:
        """Serve what other threads asked for (wrenches, injected faults, bus-off), in the simulation's thread."""
        while not self._requests.empty():
            try:
                kind, a, b = self._requests.get_nowait()
            except queue.Empty:
                return
            if kind == "wrench":
                assert isinstance(a, tuple)
                force, torque = a
                self.wrenches.request(force, torque, b if isinstance(b, float) else None, self.now())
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

    def _handle_sync(self, t: float, answer: bool = True) -> None:
        """The drives take up SYNC at ``t`` (their set-points latch) and answer it, unless ``answer`` is
        False (a SYNC found too late: see MAX_LAG)."""
        out = self.frames.sync(t)
        if answer:
            self._send(out)
        else:
            self.clock.unanswered += 1
        self._after_sync = t                # timers and truth once the master has the TPDOs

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

    # ----------------------------------------------------------------------------------- physics

    def _advance_to(self, t_wall: float) -> None:
        """Wall clock: the plant up to ``t_wall``, each scheduled wrench due by then set at its stamp."""
        for stamp, force, torque in self.wrenches.due_by(t_wall):
            self._integrate_to(stamp)           # (nothing if the plant is past it: after a skip, at once)
            self._close_carry()
            self.plant.set_external(force, torque)
        self._integrate_to(t_wall)

    def _integrate_to(self, t_wall: float) -> None:
        dt = self.clock.behind(t_wall)
        if dt > 0.0:
            self.advance(dt)

    def _close_carry(self) -> None:
        """Wall clock: the time carried over (less than a substep) integrated now, to SCHEDULE_RESOLUTION,
        so that a scheduled wrench starts at its stamp and not up to a substep before it."""
        clock, res = self.clock, self.SCHEDULE_RESOLUTION
        n = round(clock.carry / res)
        if n <= 0:
            return
        h = min(n * res, self.plant.substep)
        clock.carry = max(0.0, clock.carry - h)
        self.stepper.advance(1, h)

    def _skip_to(self, t_wall: float) -> None:
        """The simulation's clock to ``t_wall`` with the plant standing still (see MAX_LAG)."""
        gap = self.clock.skip_to(t_wall)
        if gap > 0.0:
            for d in self.drives:
                d.shift_timers(gap)

    def advance(self, dt: float) -> None:
        """The plant ``dt`` s on in whole substeps (the remainder carried over to the next)."""
        h = self.plant.substep
        n = self.clock.substeps(dt, h)
        if n > 0:
            self.stepper.advance(n, h)
