"""A synchronous in-process CAN bus between the master and the simulated hardware.

python-can's ``virtual`` bus hands every frame to a receiver thread through a queue (a deep copy and a
Condition wake-up per frame and receiver), so the master's cycle and the simulation thread pass about six
frames a SYNC back and forth, each hand-off a thread switch under the GIL. :class:`SyncBus` is a
``can.BusABC`` whose :meth:`~SyncBus.send` hands the frame to the emulated drives at once, in the
sender's thread: the plant is brought up to the frame's time, the drive it is addressed to answers, and
its answers wait in the bus's receive queue for the master's next ``recv``. Real frames still flow, with
the same COB-IDs, data and timestamps, so the conformance of master and drives holds; only the thread
hand-off is gone. Hardware keeps its own interface (``socketcan``).

:class:`SyncSimulation` serves one :class:`~rdja_drivers.sim.simulated_hardware.SimulatedHardware` this
way. What a SYNC sets off besides the TPDOs (the drives' timers, the ground truth) runs when the master
has taken the SYNC's answers (its next ``recv`` finds the queue empty) or at the next frame, whichever is
first. A clock thread keeps time while the master is silent (a stopped or killed cycle): while frames
come it only looks every ``WATCH`` s (waking every 2 ms cost about a sixth of a core, mostly in taking
the GIL from the cycle); without frames it brings the plant to the present every ``IDLE_TICK`` and runs
the drives' timers, so their RPDO deadline monitoring stops a motor whose master died. A gap in the
clock thread's own schedule longer than ``STALL`` (the whole process was not scheduled) moves the
drives' timers on, as the simulation thread of the virtual transport does.
"""

from __future__ import annotations

import contextlib
import threading
import time
from collections import deque
from typing import Any

import can

from rdja_drivers.frame import Frame, rx_frame
from rdja_drivers.sim.simulated_hardware import SimulatedHardware

__all__ = ["SyncBus", "SyncSimulation"]


class SyncBus(can.BusABC):
    """The master's end of the synchronous bus (see the module); opened by :meth:`SyncSimulation.open_bus`."""

    def __init__(self, sim: SyncSimulation, channel: str, receive_own_messages: bool = False,
                 **kwargs: Any) -> None:
        super().__init__(channel=channel, **kwargs)
        self.channel_info = f"rdja synchronous simulation bus {channel!r}"
        self._channel = channel            # the frames' channel, as a CAN log writes it (no spaces)
        self._sim = sim
        self._own = receive_own_messages
        self._rx: deque[can.Message] = deque()
        # The receiver's wake-up: a lock held while nothing is signalled (released: a frame may have come).
        # One lock for the bus's life: a Condition's wait allocates a lock per call.
        self._wake = threading.Lock()
        self._wake.acquire()
        self._open = True

    def _signal(self) -> None:
        """Wake a receiver waiting in :meth:`recv` (a frame was queued, or the bus closed); any thread."""
        wake = self._wake
        if wake.locked():
            with contextlib.suppress(RuntimeError):   # another thread signalled in between
                wake.release()

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        """Hand ``msg`` to the simulated drives now; their answers wait for :meth:`recv`."""
        if not self._open:
            raise can.CanOperationError("the simulation bus is closed")
        t = time.time()
        if self._own:
            self._rx.append(Frame(timestamp=t, arbitration_id=msg.arbitration_id, data=bytes(msg.data),
                                  is_extended_id=msg.is_extended_id, is_remote_frame=msg.is_remote_frame,
                                  is_error_frame=msg.is_error_frame, is_rx=False, channel=self._channel))
            self._signal()                   # a receiver waiting for the log's frames wakes now
        if msg.is_error_frame or msg.is_remote_frame:
            return
        sync = self._sim                     # the frame to the simulation (under its lock), here: once a frame
        sim = sync.sim
        with sync._lock:
            if sim.error is not None:
                return
            sync._last_frame = t
            try:
                if sim.has_requests:
                    sim.serve_requests()
                if sim.sync_pending:
                    sim.after_sync()           # a frame before the master took the answers: due now
                sim.frame(msg.arbitration_id, bytes(msg.data), t)
            except Exception as exc:
                sim.fail(exc)

    def deliver(self, frames: list[tuple[int, bytes]]) -> None:
        """Frames from the drives (any thread): queued for :meth:`recv`."""
        t = time.time()
        rx, channel = self._rx, self._channel
        for cob, data in frames:
            rx.append(rx_frame(t, cob, data, channel))
        self._signal()

    def deliver_error(self, error_class: int) -> None:
        """An error frame of ``error_class`` (SocketCAN's error-class id, e.g. CAN_ERR_BUSOFF), queued for
        :meth:`recv` as a controller reports it."""
        self._rx.append(Frame(timestamp=time.time(), arbitration_id=error_class, data=bytes(8),
                              is_extended_id=False, is_error_frame=True, is_rx=True, channel=self._channel))
        self._signal()

    def recv(self, timeout: float | None = None) -> can.Message | None:
        rx = self._rx
        if rx:
            return rx.popleft()
        if not self._open:
            raise can.CanOperationError("the simulation bus is closed")
        self._sim.taken()                    # the master has every answer: the SYNC's other work runs now
        if rx:
            return rx.popleft()
        # Wait for a signal; one left from a frame taken already (or a frame and its signal racing) wakes
        # early: then wait again for the rest of ``timeout``. A closed bus ends the wait.
        wake = self._wake
        if timeout is None:
            while not rx and self._open:
                wake.acquire()
        elif timeout > 0.0:
            end = time.monotonic() + timeout
            while not rx and self._open and wake.acquire(timeout=timeout):
                timeout = end - time.monotonic()
                if timeout <= 0.0:
                    break
        if not self._open:
            self._signal()                   # the next waiter too
        return rx.popleft() if rx else None

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        return self.recv(timeout), True

    def shutdown(self) -> None:
        self._open = False
        self._sim.detach(self)
        self._signal()                       # every waiter: each passes the signal on (see recv)
        super().shutdown()


class SyncSimulation:
    """Simulated hardware served synchronously over :class:`SyncBus` (see the module)."""

    IDLE_TICK = SimulatedHardware.IDLE_TICK
    STALL = SimulatedHardware.STALL
    #: The clock's period while frames come, s: the master's silence is noticed within it (then IDLE_TICK).
    WATCH = 0.01

    def __init__(self, sim: SimulatedHardware) -> None:
        self.sim = sim
        self._lock = threading.Lock()
        self._bus: SyncBus | None = None
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._last_frame = 0.0
        sim.deliver = self._deliver
        sim.deliver_error = self._deliver_error

    # ---------------------------------------------------------------------------------- bus

    def open_bus(self, receive_own_messages: bool = False) -> SyncBus:
        """A new master's end of the bus (the previous one, if any, no longer gets frames)."""
        bus = SyncBus(self, self.sim.channel, receive_own_messages=receive_own_messages)
        with self._lock:
            self._bus = bus
            self.sim.deliver = bus.deliver   # the drives' answers straight to it
        return bus

    def detach(self, bus: SyncBus) -> None:
        with self._lock:
            if self._bus is bus:
                self._bus = None
                self.sim.deliver = self._deliver

    def _deliver(self, frames: list[tuple[int, bytes]]) -> None:
        """The drives' answers while no bus is open: nobody hears them (the current bus, if one opened)."""
        bus = self._bus
        if bus is not None:
            bus.deliver(frames)

    def _deliver_error(self, error_class: int) -> None:
        bus = self._bus
        if bus is not None:
            bus.deliver_error(error_class)

    def taken(self) -> None:
        """The master has taken every answer so far: run what the last SYNC set off."""
        sim = self.sim
        if not sim.sync_pending:
            return
        with self._lock:
            try:
                sim.after_sync()
            except Exception as exc:
                sim.fail(exc)

    # ---------------------------------------------------------------------------------- clock

    def start(self) -> None:
        if self._thread is not None:
            return
        self.sim.restart_clock()
        self._stop.clear()
        self._thread = threading.Thread(target=self._clock, name="sim-clock", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None
        bus = self._bus
        if bus is not None:
            bus.shutdown()

    @property
    def running(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    def _clock(self) -> None:
        sim = self.sim
        tick = self.IDLE_TICK
        last_run = time.time()
        wait = tick
        while not self._stop.wait(wait):
            now = time.time()
            with self._lock:
                if sim.error is not None:
                    return
                try:
                    sim.serve_requests()
                    silent = now - self._last_frame >= tick
                    if not sim.lockstep:
                        if now - last_run - wait > self.STALL:
                            sim.stalled(now - last_run - wait)
                        if silent:
                            sim.after_sync()
                            sim.idle(now)
                except Exception as exc:
                    sim.fail(exc)
                    return
            last_run = now
            # While the master's frames keep the simulation going, the clock only watches for its silence.
            wait = tick if silent else self.WATCH
