"""A lockstep rig for the master's tests: the simulated RDJ-DA (emulated drives of any vendor profile, the
plant) on a python-can virtual bus, the master on the same bus, an optional controller answering every
sample, and what happened (samples, events, the plant's ground truth at every SYNC)."""

from __future__ import annotations

import itertools
import time
from collections.abc import Callable, Sequence
from dataclasses import replace
from types import TracebackType
from typing import Any

from rdja_drivers.hardware import HardwareSpec, load_hardware
from rdja_drivers.master import BusConfig, Cia402Master, Sample
from rdja_drivers.master.timing import MasterTiming
from rdja_drivers.safety.supervisor import SafetyConfig
from rdja_drivers.sim.profile import DriveProfile
from rdja_drivers.sim.simulated_hardware import SimulatedHardware

RDJA = load_hardware("nagai2011")
T = 1e-3
_channels = itertools.count()

#: A controller: the sample -> the command answering it (None: no answer).
Controller = Callable[[Sample], Sequence[float] | None]


def rdja_with(profiles: Sequence[DriveProfile] = (), **drive_changes: Any) -> HardwareSpec:
    """The nagai2011 hardware with emulated drives of ``profiles`` and each drive's entry changed by
    ``drive_changes`` (e.g. ``hold="csp"``, or ``actuator2={"homing": ...}`` for one drive)."""
    drives = []
    for d in RDJA.drives:
        own = drive_changes.get(d.name, {})
        common = {k: v for k, v in drive_changes.items() if k not in RDJA.actuator_names}
        drives.append(replace(d, **{**common, **own}))
    return replace(RDJA, drives=tuple(drives), profiles=tuple(profiles) or RDJA.profiles)


class Truth:
    """The plant's ground truth, one row a SYNC (from the simulation's thread)."""

    def __init__(self) -> None:
        self.rows: list[tuple[float, tuple[float, ...], tuple[float, ...], tuple[float, ...]]] = []

    def __call__(self, stamp: float, names: Sequence[str], position: Sequence[float], velocity: Sequence[float],
                 effort: Sequence[float]) -> None:
        self.rows.append((stamp, tuple(position), tuple(velocity), tuple(effort)))


class Rig:
    """The simulated RDJ-DA and its master in lockstep (a context: started, then shut down)."""

    def __init__(self, hw: HardwareSpec, *, controller: Controller | None = None, safety: SafetyConfig | None = None,
                 timing: MasterTiming | None = None, command_timeout: float = 0.1) -> None:
        self.hw = hw
        self.channel = f"test-master-rig-{next(_channels)}"
        self.truth = Truth()
        self.sim = SimulatedHardware(hw, self.channel, T, lockstep=True, on_ground_truth=self.truth)
        self.samples: list[Sample] = []
        self.events: list[tuple[str, str]] = []
        self.event_times: list[float] = []             # the master's clock at each event, s
        self.controller = controller
        extra: dict[str, Any] = {} if timing is None else {"timing": timing}   # (the base has no timing)
        self.m = Cia402Master(hw, BusConfig("virtual", self.channel), T, lockstep=True, lockstep_wait=0.001,
                              command_timeout=command_timeout, on_sample=self._sample,
                              on_event=self._event, safety=safety, **extra)

    def _event(self, level: str, text: str) -> None:
        self.event_times.append(self.m.now)
        self.events.append((level, text))

    def _sample(self, s: Sample) -> None:
        self.samples.append(s)
        controller = self.controller
        if controller is not None:
            cmd = controller(s)
            if cmd is not None:
                self.m.set_command(list(cmd), stamp_ns=round(s.stamp * 1e9))

    def __enter__(self) -> Rig:
        self.sim.start()
        return self

    def __exit__(self, kind: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None) -> None:
        try:
            self.m.shutdown()
        finally:
            self.sim.stop()

    def texts(self, level: str) -> list[str]:
        return [text for lv, text in self.events if lv == level]

    def wait(self, predicate: Callable[[], object], timeout: float, what: str) -> None:
        """Wait (wall clock) until ``predicate`` holds."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if predicate():
                return
            time.sleep(0.005)
        raise AssertionError(f"timed out waiting for {what}; events: {self.events[-8:]}")

    def run(self, seconds: float, timeout: float = 60.0) -> None:
        """Let ``seconds`` of simulated time pass."""
        end = self.sim.now() + seconds
        self.wait(lambda: self.sim.now() >= end - 1e-9, timeout, f"{seconds:g} s of simulated time")

    def output_since(self, t0: float) -> list[float]:
        """The output's true angle (rad) at every SYNC from simulated time ``t0`` on."""
        return [pos[2] for t, pos, _, _ in list(self.truth.rows) if t >= t0 - 1e-9]
