"""The driver's safety supervisor: the object the CAN cycle calls at two points of every SYNC.

* :meth:`Supervisor.on_sample`, for each sample published: the sample is remembered (so a command can
  be aged by the sample it answers) and checked against the hard URDF limits
  (:class:`~rdja_drivers.safety.joint_limits.LimitMonitor`); a violation is returned for a stop. The
  check predicts over the **latency** as well: the time from the SYNC of the sample checked before to
  this check (how old a sample is when the stop it causes is decided; a stalled driver thread checks
  the newest sample only), plus one SYNC for the stop to reach the drives, peak-held over
  :data:`LATENCY_MEMORY` s and at most :data:`LATENCY_BOUND` s (a longer stall cannot be predicted
  without stopping every joint far from its limits);
* :meth:`Supervisor.on_command`, before the command of a SYNC is packed: it is aged and fed to the
  timing watchdog (:class:`~rdja_drivers.safety.watchdog.TimingWatchdog`), with the SYNCs the cycle
  skipped since the one before (a stall of the host: missing ones); a breach is returned for a
  stop; while the supervisor holds after a recovery it says whether this command releases the hold;
* :meth:`Supervisor.on_stall`, after a stall of the cycle while the drives follow commands (SYNCs it never
  sent: the drives applied the last command open loop meanwhile): a stall of at least the watchdog's
  ``stop_cycles`` SYNCs is a breach, whatever the freshness of the command after it;
* :meth:`Supervisor.cut_torques`, on the torques to pack (torque mode): the soft limits.

**Overload**: every sample also feeds :class:`~rdja_drivers.safety.overload.OverloadMonitor` (a drive at its
torque limit while its actuator runs the other way, no slower: a load no control holds). The first sample
that completes one returns it from :meth:`Supervisor.on_sample` as a violation (the stop it latches names it)
unless a limit violation comes first, and :meth:`Supervisor.take_alarm` hands it on once (an ERROR, also
under a stop latched already); the report stays in the diagnostics until the next recovery.
**Beyond the limits**: :meth:`Supervisor.beyond_limits` says which quantities of the last sample are beyond
their hard position limits, so that a recovery can refuse to enable there.

The watchdog judges the loop's timing, so it watches commands that answer a published sample (every
controller of the stack copies the stamp of the sample it answers); a command stamped otherwise (an
open-loop publisher) has no loop to time and is governed by ``command_timeout`` alone.

**Bumpless resume**: after a stop, :meth:`restart` with ``hold=True`` (``~/recover``) keeps the drives
holding position until a fresh command comes that answers a sample published after the recovery: the
controller starts from the held pose it has just measured, never from what it computed before the stop.
A command that answers no sample (an open-loop publisher) releases the hold by arriving after the
recovery only while no controller has answered a sample of this master (:attr:`Supervisor.closed_loop`):
once one has, the driver expects that controller, and an outside stream cannot take the drives over from
its hold. The state is in the driver's diagnostics
(``safety`` status: ``holding: waiting for a fresh command``) so a controller can re-initialise on it.
The first enable of a torque-mode driver with the ``hold`` stop reaction holds the same way until the
first command (``restart(..., startup=True)``): a loaded joint is not free while no controller runs yet;
the watchdog then keeps its start-up grace (the stops arm once the loop is established), where after a
recovery they act at once. ROS-free.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass, field

from rdja_drivers.safety.joint_limits import LimitMonitor
from rdja_drivers.safety.overload import OverloadMonitor
from rdja_drivers.safety.stop import stop_target
from rdja_drivers.safety.watchdog import TimingWatchdog, WatchdogConfig

__all__ = ["LATENCY_BOUND", "LATENCY_MEMORY", "SafetyConfig", "SafetySnapshot", "Supervisor", "hold_text"]

#: The most latency the limit check predicts over, s (a stall of the driver's thread longer than this is
#: not covered by the prediction; in position mode the drives' software position limits, 0x607D, remain).
LATENCY_BOUND = 0.03
#: The measured latency is the largest of the last this many seconds (of sample stamps).
LATENCY_MEMORY = 2.0


@dataclass(frozen=True)
class SafetyConfig:
    """The driver's safety settings (parameters of can_motor_driver)."""

    watchdog: WatchdogConfig = field(default_factory=WatchdogConfig)
    stop_reaction: str = "hold"       # timing, limit and controller-loss stops
    fault_reaction: str = "limp"      # drive faults: EMCY, a drive in Fault, a drive that stopped answering
    soft_limit_margin: float = 0.05   # fraction of each range inside the hard limits
    brake_time: float = 0.01          # s: a position that would pass its limit within this (plus the latency)
    #                                   at its speed stops
    limits: bool = True               # enforce the URDF limits

    def check(self) -> None:
        self.watchdog.check()
        stop_target(self.stop_reaction)
        stop_target(self.fault_reaction)


def hold_text(startup: bool) -> str:
    """What the drives wait for while the supervisor holds them: the first command (``startup``, the hold of
    the first enable) or a fresh one (after a stop)."""
    return "holding position until the first command" if startup else "holding position until a fresh command"


class Supervisor:
    """Per-SYNC safety decisions of the driver (see the module text)."""

    #: Published samples remembered to age the commands that answer them.
    MEMORY = 2000

    def __init__(self, config: SafetyConfig, monitor: LimitMonitor | None, period: float = 0.001, *,
                 torque_mode: bool = True) -> None:
        config.check()
        self.period = period              # s, SYNC period
        self._last_stamp: float | None = None
        self._lag_bucket = (0.0, 0.0, -float("inf"))   # peak lag of this and of the previous bucket, its start
        self.latency = 2.0 * period       # s, the peak-held latency the limit check predicts over
        self.config = config
        self.monitor = monitor if config.limits else None
        #: Loads the drives cannot balance (from the channels' torque limits; checked with or without limits).
        #: Torque mode only: a position-mode drive at its torque limit is its own loop saturating while it
        #: follows its set-point (the arm's fast moves), which its following-error monitoring judges.
        self.overload = OverloadMonitor(monitor.channels) if monitor is not None and torque_mode else None
        self._alarm = ""                  # a new overload, until taken
        self._limits = monitor            # for beyond_limits, also with enforce_limits off
        self._last_position: Sequence[float] = ()
        self._last_joint_position: Sequence[float] = ()
        self.watchdog = TimingWatchdog(config.watchdog)
        self._seq = 0
        self._seq_of: dict[int, int] = {}
        self._order: deque[int] = deque()
        self.holding = False              # after a recovery: holding until a fresh command
        self.startup = False              # ... the hold of the first enable, until the first command
        self._resume_seq = 0              # ... answering a sample at least this new
        self._resume_time = 0.0           # ... or (open loop) arriving after this
        self.last_age = -1                # age of the last command the watchdog saw, SYNCs
        self.closed_loop = False          # a command answering a published sample came (a controller)

    # ------------------------------------------------------------------------------ samples

    def on_sample(self, stamp_ns: int, position: Sequence[float], velocity: Sequence[float],
                  effort: Sequence[float], joint_position: Sequence[float] = (),
                  joint_velocity: Sequence[float] = (), now: float | None = None) -> str:
        """A sample was published with ``stamp_ns`` at the driver's time ``now`` (s; None: on time): remember
        it; the hard-limit violation, else an overload it completes (see the module), or ""."""
        seq = self._seq = self._seq + 1
        seq_of, order = self._seq_of, self._order
        seq_of[stamp_ns] = seq
        order.append(stamp_ns)
        if len(order) > self.MEMORY:
            seq_of.pop(order.popleft(), None)
        # The latency of this check: from the SYNC of the sample checked before to now, plus one SYNC for the
        # stop to reach the drives; peak-held (two buckets of LATENCY_MEMORY / 2) and bounded.
        stamp = stamp_ns * 1e-9
        before, self._last_stamp = self._last_stamp, stamp
        if now is not None and before is not None and not stamp - before > LATENCY_BOUND * 10.0:
            period = self.period            # (else the first sample, or one after the drives were off)
            lag = min(max(now - before, period) + period, LATENCY_BOUND)
            peak, prev, start = self._lag_bucket
            if stamp - start > LATENCY_MEMORY / 2.0:
                peak, prev, start = 0.0, peak, stamp
            peak = max(peak, lag)
            self._lag_bucket = (peak, prev, start)
            self.latency = max(peak, prev)
        self._last_position, self._last_joint_position = position, joint_position
        monitor = self.monitor
        why = "" if monitor is None else monitor.check(position, velocity, effort, joint_position, joint_velocity,
                                                       self.latency)
        overload = self.overload
        if overload is not None:
            found = overload.observe(stamp, velocity, effort)
            if found:
                self._alarm = found
                return why or found
        return why

    def take_alarm(self) -> str:
        """A new overload (once), or "": the driver reports it as an ERROR even under a stop latched before."""
        alarm, self._alarm = self._alarm, ""
        return alarm

    def beyond_limits(self) -> str:
        """The quantities of the last sample beyond their hard position limits ("; "-joined), or "" (none, or
        no sample yet)."""
        if self._limits is None:
            return ""
        return "; ".join(self._limits.beyond(self._last_position, self._last_joint_position))

    def age(self, stamp_ns: int | None) -> int | None:
        """Samples published since the one a command stamped ``stamp_ns`` answers (0: on time); None when
        it answers none remembered."""
        if stamp_ns is None:
            return None
        seq = self._seq_of.get(stamp_ns)
        return None if seq is None else self._seq - seq

    # ----------------------------------------------------------------------------- commands

    def on_command(self, stamp_ns: int | None, new: bool, skipped: int = 0) -> str:
        """Before packing a SYNC's command (stamped ``stamp_ns``, ``new`` since the SYNC before; ``skipped``
        SYNCs the cycle never sent since the one before): the watchdog's breach, or ""."""
        if stamp_ns is None:                # self.age(stamp_ns), written out
            return ""
        seq = self._seq_of.get(stamp_ns)
        if seq is None:
            return ""
        self.closed_loop = True
        age = self.last_age = self._seq - seq
        return self.watchdog.observe(age, new, skipped)

    def on_stall(self, skipped: int, stamp_ns: int | None) -> str:
        """The driver's cycle stalled while the drives followed commands: ``skipped`` SYNCs were never sent
        and the drives applied the last command (stamped ``stamp_ns``) open loop that long. At least the
        watchdog's ``stop_cycles`` of them: the breach, whatever the freshness of the command after the
        stall ("" for a shorter stall, judged with the next command by :meth:`on_command`, and for a
        command that answers no sample: an open-loop publisher has no loop to time)."""
        if stamp_ns is None or stamp_ns not in self._seq_of:
            return ""
        return self.watchdog.stall(skipped, self.period)

    @property
    def take_over_lost(self) -> str:
        """Why the take-over after a recovery was lost (the driver holds again until a fresh command), or ""."""
        return self.watchdog.take_over_lost

    def releases_hold(self, stamp_ns: int | None, arrival: float) -> bool:
        """While holding after a recovery: whether this fresh command (stamp, arrival time s) ends the hold
        (see the module: open loop, only while no controller has answered a sample)."""
        if not self.holding:
            return True
        seq = self._seq_of.get(stamp_ns) if stamp_ns is not None else None
        if seq is not None:         # a take-over needs a command as young as its stricter bound
            self.closed_loop = True
            c = self.config.watchdog
            ok = seq >= self._resume_seq and self._seq - seq <= (c.max_age if self.startup else c.take_over_max_age)
        else:
            ok = arrival > self._resume_time and not self.closed_loop
        if ok:
            self.holding = False
            self.watchdog.reset(armed=not self.startup, take_over=not self.startup and seq is not None)
            self.startup = False
        return ok

    def cut_torques(self, tau: list[float], position: Sequence[float], velocity: Sequence[float]) -> bool:
        """Soft limits on torques about to be packed (in place); whether one was cut."""
        if self.monitor is None:
            return False
        return self.monitor.cut_torques(tau, position, velocity)

    def cancel_hold(self) -> None:
        """A stop or a new enable: the hold until a fresh command ends (the drives stop, or start afresh)."""
        self.holding = False

    def restart(self, hold: bool, now: float, startup: bool = False) -> None:
        """Drives enabled (at time ``now``, s): the watchdog starts afresh; with ``hold`` the drives hold
        until a fresh command (:meth:`releases_hold`). ``startup``: the first enable, whose hold waits for
        the first command and leaves the watchdog its start-up grace; else (a recovery) the stops arm at
        once."""
        self.startup = hold and startup
        self.watchdog.reset(armed=hold and not startup)
        if self.monitor is not None:
            self.monitor.rearm()
        if self.overload is not None:
            self.overload.reset()
        self._alarm = ""
        self.last_age = -1
        self.holding = hold
        self._resume_seq = self._seq + 1
        self._resume_time = now

    def snapshot(self) -> SafetySnapshot:
        """The figures for diagnostics; the longest missing run is the one since the last snapshot."""
        w = self.watchdog
        longest = w.take_longest()
        return SafetySnapshot(
            holding=self.holding, startup=self.holding and self.startup, observed=w.observed, on_time=w.on_time,
            late=w.late, missing=w.missing,
            consecutive=w.consecutive, longest=longest, bursts=w.bursts, fresh_share=w.fresh_share,
            warning=w.warning(longest), limit_cuts=self.monitor.cuts if self.monitor is not None else 0,
            last_age=self.last_age, latency=self.latency,
            overload=self.overload.report if self.overload is not None else "")


@dataclass(frozen=True)
class SafetySnapshot:
    """What the diagnostics show of the supervisor."""

    holding: bool
    observed: int
    on_time: int
    late: int
    missing: int
    consecutive: int
    longest: int
    bursts: int
    fresh_share: float
    warning: str
    limit_cuts: int
    last_age: int
    latency: float = 0.0        # s, the latency the limit check predicts over
    startup: bool = False       # the hold is the first enable's, until the first command
    overload: str = ""          # the overload of this episode (until the next recovery), or ""
