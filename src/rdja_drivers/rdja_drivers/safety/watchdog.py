"""The timing watchdog: whether each SYNC applies a new command, how old it is, and when that stops the drives.

Each SYNC applies the latest command. It is **new** when it arrived since the SYNC before; its **age** is
how many samples the driver has published since the sample it answers (0: on time, the answer to the
sample of the SYNC before; 1: late by one SYNC).

What they mean for safety, and so what the thresholds are:

* **Late but steady** (a new command every SYNC, age 1 or more): the torque was computed from a state a
  SYNC or a few older than the newest; the loop has that much more delay (phase lag the controller's
  lead can take). It is the normal state of a wall-clock graph of separate processes on a loaded 2-core
  host, so it is counted (the on-time share is reported) but does not stop anything, up to ``max_age``.
* **Missing** (no new command this SYNC, or one more than ``max_age`` SYNCs old): the driver re-applies an
  old torque open loop. ``stop_cycles`` missing SYNCs in a row (default 20, as libfranka's communication
  constraint) is a stall: a breach. So is a share of SYNCs with a fresh (new, not too old) command below
  ``min_fresh`` over the last ``window`` SYNCs: a controller running at a fraction of the rate.
* **Skipped** (a SYNC the driver never sent: its cycle thread woke more than a period late, a stall of
  the host): the drives re-apply the old torque open loop as for a missing command, so each skipped SYNC
  counts as missing, in the run and in the window, before the SYNC that follows the stall is judged. A
  stall of the driver of at least ``stop_cycles`` periods while the drives follow commands is a breach
  whatever the command after it, on time, late or stale, and armed or not (:meth:`TimingWatchdog.stall`):
  a long stall ends the freshness of the last command too, and judged only as a stale command it would
  give a hold that the next fresh command releases by itself.
* Before that, a warning: ``warn_cycles`` missing SYNCs in a row is a **burst** (a stall of the
  controller or of the host, reported with its length); a fresh share below ``warn_fresh`` over the
  window is **degraded running**.

**The take-over** (the first ``take_over_cycles`` SYNCs after a hold of a recovery ended) is judged more
strictly: a new command more than ``take_over_max_age`` SYNCs old **loses** it
(:attr:`TimingWatchdog.take_over_lost`). The driver then holds the drives again until a fresh command,
instead of letting a controller that falls behind at once (a restarted process still cold, a host stall)
lurch the joint away from the held pose with torques computed from ever older states. Not a fault: the
next fresh command takes over again. Missing commands are left to the rules above (bursts of a few are
the normal running of separate processes on a loaded host).

On a breach the driver stops the drives (:mod:`rdja_drivers.safety.stop`). Only SYNCs that apply a
command answering a published sample are observed (not before the first command after an enable, not
while stopped), so a driver with no controller yet is not in breach. After the first enable the stops
are **armed** once the loop is established: ``arm_cycles`` fresh SYNCs in a row, or ``grace_cycles``
observed SYNCs at the latest, so the start-up of a graph (discovery, the first samples through cold
processes) is not taken for a stall; after a recovery (:meth:`TimingWatchdog.reset` with ``armed``) they
are armed at once. The warnings and counts run from the first command. ROS-free; one ``observe`` per SYNC.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["TimingWatchdog", "WatchdogConfig"]


@dataclass(frozen=True)
class WatchdogConfig:
    """Thresholds of the timing watchdog (SYNCs and shares)."""

    max_age: int = 10           # a new command answering a sample older than this many SYNCs counts as missing
    warn_cycles: int = 5        # consecutive missing SYNCs: warning (a burst)
    stop_cycles: int = 20       # consecutive missing SYNCs: stop
    window: int = 1000          # SYNCs of the sliding window
    warn_fresh: float = 0.9     # fresh share in the window below this: warning
    min_fresh: float = 0.5      # fresh share in the window below this: stop
    arm_cycles: int = 100       # fresh SYNCs in a row after the first enable before a breach can stop ...
    grace_cycles: int = 500     # ... or this many observed SYNCs at the latest
    take_over_cycles: int = 200     # SYNCs after a recovery's hold ended that are judged as a take-over
    take_over_max_age: int = 5      # a new command older than this in the take-over loses it (re-hold)

    def check(self) -> None:
        """ValueError naming the first threshold out of its range or out of order."""
        if not 0 <= self.max_age <= 1000:
            raise ValueError(f"max_age must be in [0, 1000] SYNCs, got {self.max_age}")
        if not 1 <= self.warn_cycles <= self.stop_cycles:
            raise ValueError(f"warn_cycles must be in [1, stop_cycles = {self.stop_cycles}], got {self.warn_cycles}")
        if not 2 <= self.stop_cycles <= 10_000:
            raise ValueError(f"stop_cycles must be in [2, 10000], got {self.stop_cycles}")
        if not 10 <= self.window <= 100_000:
            raise ValueError(f"window must be in [10, 100000] SYNCs, got {self.window}")
        if not 0.0 <= self.min_fresh <= self.warn_fresh <= 1.0:
            raise ValueError(f"need 0 <= min_fresh ({self.min_fresh}) <= warn_fresh ({self.warn_fresh}) <= 1")
        if not 0 <= self.take_over_cycles <= 100_000:
            raise ValueError(f"take_over_cycles must be in [0, 100000] SYNCs, got {self.take_over_cycles}")
        if not 0 <= self.take_over_max_age <= self.max_age:
            raise ValueError(f"take_over_max_age must be in [0, max_age = {self.max_age}] SYNCs, "
                             f"got {self.take_over_max_age}")


class TimingWatchdog:
    """Counts fresh, late and missing SYNCs; reports a warning and, once, a breach with the figures."""

    def __init__(self, config: WatchdogConfig | None = None) -> None:
        self.config = config or WatchdogConfig()
        self.config.check()
        self.reset()

    def reset(self, armed: bool = False, take_over: bool = False) -> None:
        """Forget everything (a new enable): the window starts empty, no breach; ``armed``: the stops act
        from the first SYNC (a recovery of an established loop); ``take_over``: the SYNCs from here on are
        a take-over (a recovery's hold just ended)."""
        n = self.config.window
        self._ring = bytearray(n)       # 1: fresh
        self._k = 0
        self._filled = 0
        self._fresh_in_window = 0
        self.observed = 0
        self.on_time = 0
        self.late = 0
        self.missing = 0
        self.consecutive = 0            # missing SYNCs in a row now
        self.longest = 0                # longest run of missing SYNCs since the last take_longest
        self.bursts = 0                 # runs of >= warn_cycles missing SYNCs
        self.breach = ""                # the first breach, with its figures; empty: none
        self.armed = armed
        self._run = 0                   # fresh SYNCs in a row
        self.take_over_left = self.config.take_over_cycles if take_over else 0
        self.take_over_lost = ""        # why the take-over was lost (the driver holds again), empty if not

    @property
    def fresh_share(self) -> float:
        """Share of SYNCs with a fresh command (new, age <= max_age) in the window so far (1.0 when empty)."""
        return self._fresh_in_window / self._filled if self._filled else 1.0

    def _skip(self, skipped: int) -> None:
        """``skipped`` SYNCs were never sent (a stall of the driver's cycle): each is a missing one."""
        c = self.config
        self.observed += skipped
        self.missing += skipped
        self._run = 0
        before = self.consecutive
        consecutive = self.consecutive = before + skipped
        self.longest = max(self.longest, consecutive)
        if before < c.warn_cycles <= consecutive:
            self.bursts += 1
        for _ in range(min(skipped, c.window)):     # zeros into the window (a rare event: a stall)
            self._push(0)

    def _push(self, bit: int) -> None:
        """One SYNC into the window: 1 fresh, 0 not."""
        ring, k, window = self._ring, self._k, self.config.window
        if self._filled == window:
            self._fresh_in_window += bit - ring[k]
        else:
            self._filled += 1
            self._fresh_in_window += bit
        ring[k] = bit
        self._k = (k + 1) % window

    def stall(self, skipped: int, period: float) -> str:
        """The driver's cycle stalled: ``skipped`` SYNCs of ``period`` s were never sent while the drives
        followed commands. At least ``stop_cycles`` of them are counted as missing and are a breach, armed
        or not and whatever the command after the stall (the drives applied the last one open loop that
        long); "" for a shorter stall, which :meth:`observe` counts with the next command."""
        c = self.config
        if skipped < c.stop_cycles:
            return ""
        self._skip(skipped)
        if not self.breach:
            self.breach = (f"timing watchdog: {self.consecutive} consecutive SYNCs without a fresh command "
                           f"(limit {c.stop_cycles}; the last {skipped} never sent: the driver's cycle stalled "
                           f"{skipped} SYNCs, {skipped * period:.3f} s)")
        return self.breach

    def observe(self, age: int, new: bool = True, skipped: int = 0) -> str:
        """One SYNC applied a command ``age`` samples old, ``new`` since the SYNC before or not, after
        ``skipped`` SYNCs the driver's cycle never sent since the one before; the breach if this SYNC (or
        the stall before it) makes one, else ""."""
        c = self.config
        if skipped > 0:
            self._skip(skipped)
            if self.consecutive >= c.stop_cycles and self.armed and not self.breach:
                self.breach = (f"timing watchdog: {self.consecutive} consecutive SYNCs without a fresh command "
                               f"(limit {c.stop_cycles}; the last {skipped} never sent: the driver's cycle woke "
                               f"{skipped + 1} periods late)")
                return self.breach
        observed = self.observed = self.observed + 1
        fresh = new and age <= c.max_age
        if not fresh:
            self.missing += 1
        elif age <= 0:
            self.on_time += 1
        else:
            self.late += 1
        self._push(1 if fresh else 0)
        if fresh:
            self.consecutive = 0
            run = self._run = self._run + 1
            if run >= c.arm_cycles:
                self.armed = True
        else:
            self._run = 0
            consecutive = self.consecutive = self.consecutive + 1
            self.longest = max(self.longest, consecutive)
            if consecutive == c.warn_cycles:
                self.bursts += 1
        if observed >= c.grace_cycles:
            self.armed = True
        if self.take_over_left:
            self.take_over_left -= 1
            if new and age > c.take_over_max_age:
                self.take_over_left = 0
                self.take_over_lost = (f"take-over lost: a command answering a sample {age} SYNCs old (at most "
                                       f"{c.take_over_max_age} in the first {c.take_over_cycles} SYNCs)")
        if self.breach or not self.armed:
            return ""
        if self.consecutive >= c.stop_cycles:
            self.breach = (f"timing watchdog: {self.consecutive} consecutive SYNCs without a fresh command "
                           f"(limit {c.stop_cycles}; the last applied answers a sample {age} SYNCs old)")
        elif self._filled == c.window and self._fresh_in_window / c.window < c.min_fresh:     # (fresh_share)
            self.breach = (f"timing watchdog: {self.fresh_share:.0%} of the last {c.window} SYNCs had a fresh "
                           f"command (minimum {c.min_fresh:.0%}; {self.missing} missing, {self.late} late, "
                           f"{self.on_time} on time since enabled)")
        return self.breach

    def take_longest(self) -> int:
        """The longest run of missing SYNCs since the last call (what a diagnostics period saw)."""
        out, self.longest = self.longest, self.consecutive
        return out

    def warning(self, longest: int) -> str:
        """The warning for a diagnostics period whose longest missing run was ``longest``; "" when normal."""
        c = self.config
        if self.breach:
            return ""
        if longest >= c.warn_cycles:
            return (f"burst: {longest} consecutive SYNCs without a fresh command (stop at {c.stop_cycles}); "
                    f"{self.bursts} bursts since enabled")
        if self._filled >= min(c.window, 100) and self.fresh_share < c.warn_fresh:
            return (f"degraded: {self.fresh_share:.0%} of the last {self._filled} SYNCs had a fresh command "
                    f"(stop below {c.min_fresh:.0%})")
        return ""
