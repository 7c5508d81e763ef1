"""Emulated drives alone on a python-can bus (a test bus): no plant, each shaft a free motor.

:class:`DriveHost` serves one or more :class:`~rdja_drivers.sim.emulated.EmulatedDrive` on a bus of
their own (python-can's ``virtual`` interface by default) from a thread, in wall-clock time: every frame
is handed to the drives (NMT and heartbeats to all, the others to the node they address), a SYNC samples
each shaft and the drives answer it, and every ``tick`` the drives' timers run (heartbeats, deadlines).
Each shaft is a rigid motor, J theta'' = tau - b theta' (semi-implicit Euler in ``step`` s steps, the
drive's torque held over each), so torque, position and homing commands move something. For tests of a
master, or of a drive, against one emulated drive without the simulated mechanism.
"""

from __future__ import annotations

import contextlib
import threading
import time

import can

from rdja_drivers.frame import Frame
from rdja_drivers.pdo import SYNC_COB_ID
from rdja_drivers.sim.emulated import EmulatedDrive
from rdja_drivers.sim.od_server import CanFrame

__all__ = ["DriveHost", "FreeShaft"]


class FreeShaft:
    """A rigid motor shaft: inertia ``inertia`` (kg m^2), viscous friction ``damping`` (N m s/rad)."""

    def __init__(self, inertia: float, damping: float) -> None:
        if not (inertia > 0.0 and damping >= 0.0):
            raise ValueError(f"a shaft needs inertia > 0 and damping >= 0, got {inertia}, {damping}")
        self.inertia = inertia
        self.damping = damping
        self.theta = 0.0          # rad
        self.omega = 0.0          # rad/s

    def step(self, tau: float, h: float) -> None:
        """Apply ``tau`` N m for ``h`` s."""
        self.omega += (tau - self.damping * self.omega) / self.inertia * h
        self.theta += self.omega * h


class DriveHost:
    """Drives on a bus of their own, served from a thread (see the module)."""

    def __init__(self, drives: list[EmulatedDrive], channel: str, interface: str = "virtual", *,
                 inertia: float = 1e-4, damping: float = 1e-4, step: float = 1e-4, tick: float = 0.002) -> None:
        self.drives = drives
        self.shafts = [FreeShaft(inertia, damping) for _ in drives]
        self.channel = channel
        self.interface = interface
        self.step = step
        self.tick = tick
        self.error: str | None = None
        self._by_id = {d.id: d for d in drives}
        self._bus: can.BusABC | None = None
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._t = 0.0             # the shafts' time, s (wall clock)

    def start(self) -> None:
        """Open the bus and serve it from a thread of its own."""
        bus = self._bus = can.Bus(interface=self.interface, channel=self.channel, receive_own_messages=False)
        self._t = time.time()
        stop = self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, args=(bus, stop), name="drive-host", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        """Stop serving and close the bus."""
        thread, bus = self._thread, self._bus
        self._thread = self._bus = None
        self._stop.set()
        if thread is not None:
            thread.join(timeout=2.0)
        if bus is not None:
            bus.shutdown()

    def __enter__(self) -> DriveHost:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def _run(self, bus: can.BusABC, stop: threading.Event) -> None:
        last_poll = 0.0
        try:
            while not stop.is_set():
                msg = bus.recv(timeout=self.tick)
                now = time.time() if msg is None else max(float(msg.timestamp), self._t)
                self._advance(now)
                if msg is not None and not (msg.is_error_frame or msg.is_remote_frame):
                    self._frame(msg.arbitration_id, bytes(msg.data), now)
                if now - last_poll >= self.tick:
                    last_poll = now
                    for d in self.drives:
                        self._send(d.poll(now))
        except Exception as exc:   # report, do not die silently
            self.error = f"drive host stopped: {type(exc).__name__}: {exc}"

    def _frame(self, can_id: int, data: bytes, t: float) -> None:
        if can_id == SYNC_COB_ID:
            for d, shaft in zip(self.drives, self.shafts, strict=True):
                self._send(d.sync(t, shaft.theta, shaft.omega))
            return
        if can_id == 0x000 or 0x700 < can_id < 0x780:
            for d in self.drives:
                self._send(d.receive(can_id, data, t))
            return
        drive = self._by_id.get(can_id & 0x7F)
        if drive is not None:
            self._send(drive.receive(can_id, data, t))

    def _advance(self, t: float) -> None:
        """The shafts up to ``t`` (at most 0.1 s at once: a longer gap is skipped)."""
        dt = min(t - self._t, 0.1)
        self._t = t
        h = self.step
        while dt > 1e-9:
            hh = min(h, dt)
            for d, shaft in zip(self.drives, self.shafts, strict=True):
                shaft.step(d.motor_torque(shaft.theta, shaft.omega, hh), hh)
            dt -= hh

    def _send(self, frames: list[CanFrame]) -> None:
        bus = self._bus
        if bus is None:
            return
        for cob, data in frames:
            with contextlib.suppress(can.CanError):
                bus.send(Frame(arbitration_id=cob, data=data, is_extended_id=False))
