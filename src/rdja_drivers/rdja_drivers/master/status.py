"""What the master counts and shows: all its counters, a drive's and the master's status snapshot.

Each part of the master counts what it does in counters of its own (the link's
:class:`~rdja_drivers.master.link.LinkCounters`, the cycle's :class:`~rdja_drivers.master.cycle.CycleCounters`,
the command slot's :class:`~rdja_drivers.master.commands.CommandCounters`, the clock's ``cycles``, the drive
states' ``take_overs_lost``, the recovery's ``reinitialisations``); :class:`MasterCounters` is the snapshot of
all of them, with the same fields as before they were split.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass

import numpy as np
import numpy.typing as npt

from rdja_drivers.cia402 import DriveState
from rdja_drivers.master.commands import CommandCounters
from rdja_drivers.master.cycle import CycleCounters
from rdja_drivers.master.drive import Drive
from rdja_drivers.master.link import LinkCounters
from rdja_drivers.safety.supervisor import SafetySnapshot

__all__ = ["DriveStatus", "MasterCounters", "MasterStatus", "drive_status", "period_percentiles"]


@dataclass
class MasterCounters(CommandCounters, CycleCounters, LinkCounters):
    """The master's running counts since it was made (never reset; the diagnostics take differences): a
    snapshot of the counters of its parts."""

    cycles: int = 0
    reinitialisations: int = 0
    take_overs_lost: int = 0      # take-overs after a recovery lost to a controller that fell behind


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
    at_target: bool = False       # where its target says (a drive held in CSP counts as quick stop active)
    hold: str = ""                # its CSP hold ("" for a drive that holds by its quick stop)
    homing: str = "absolute"      # absolute, homed or not homed
    error_code: str = ""          # 0x603F of a fault that came without an EMCY, as read ("" none asked for)
    heartbeat_age: float = math.nan   # s since its last heartbeat (nan: none watched)


@dataclass(frozen=True)
class MasterStatus:
    """A snapshot of the master for diagnostics: the counters of :class:`MasterCounters` and these."""

    bus_state: str                # down, configuring, up, recovering, killed
    cycle_running: bool
    period_p50: float             # s, over the last PERIOD_WINDOW cycles
    period_p99: float
    period_max: float
    command_state: str            # none, fresh, stale
    fault: str                    # empty: no fault stop latched
    halted: bool
    enabled: bool
    drives: tuple[DriveStatus, ...]
    last_error: str
    safety: SafetySnapshot
    cycles: int
    missed_cycles: int
    late_tpdo: int
    cycle_nice: int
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
    commands_on_time: int
    commands_late: int
    command_timeouts: int
    take_overs_lost: int
    limited: int

    @classmethod
    def of(cls, counters: MasterCounters, *, bus_state: str, cycle_running: bool,
           periods: tuple[float, float, float], command_state: str, fault: str, halted: bool, enabled: bool,
           drives: tuple[DriveStatus, ...], last_error: str, safety: SafetySnapshot) -> MasterStatus:
        """The snapshot of ``counters`` with the master's state; ``periods`` = (p50, p99, max), s."""
        p50, p99, pmax = periods
        return cls(bus_state=bus_state, cycle_running=cycle_running, period_p50=p50, period_p99=p99,
                   period_max=pmax, command_state=command_state, fault=fault, halted=halted, enabled=enabled,
                   drives=drives, last_error=last_error, safety=safety, **asdict(counters))


def drive_status(d: Drive, target: DriveState, *, at_target: bool | None = None, hold: str = "",
                 homing: str = "absolute", error_code: str = "", heartbeat_age: float = math.nan) -> DriveStatus:
    """The diagnostics' view of one drive on its way to ``target`` (``at_target``: whether it is there, by
    default its state is the target)."""
    return DriveStatus(name=d.spec.name, node_id=d.spec.node_id, state=str(d.state or "silent"),
                       statusword=d.statusword, target=str(target), emcy=str(d.emcy or ""),
                       emcy_count=d.emcy_count, missing_tpdo=d.missing_total, position=d.position,
                       velocity=d.velocity, effort=d.effort,
                       at_target=d.state is target if at_target is None else at_target, hold=hold, homing=homing,
                       error_code=error_code, heartbeat_age=heartbeat_age)


def period_percentiles(periods: Sequence[float] | npt.NDArray[np.float64], cycles: int) -> tuple[float, float, float]:
    """p50, p99 and max of the SYNC periods, s, from the ring ``periods`` after ``cycles`` cycles (zeros
    before the first)."""
    window = len(periods)
    k = min(cycles, window)
    if not k:
        return 0.0, 0.0, 0.0
    kept = periods[:k] if cycles <= window else periods
    p50, p99, pmax = (float(x) for x in np.percentile(kept, [50.0, 99.0, 100.0]))
    return p50, p99, pmax
