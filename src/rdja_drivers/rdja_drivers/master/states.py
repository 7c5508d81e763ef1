"""The drive states: the only writer of each drive's CiA 402 target, the fault stop, the halt and the holds.

:class:`DriveStates` decides where every drive goes (its target, which the cycle steps it towards with
controlwords) and which command the drives get at each SYNC (:meth:`DriveStates.command_to_apply`). The
safety :class:`~rdja_drivers.safety.supervisor.Supervisor` is an object it consults (its watchdog, its
hold after a recovery); the events a drive's frames produce (:class:`~rdja_drivers.master.drive.DriveEvent`)
come here.

**Fault stop.** An EMCY, a drive entering its fault path (Fault reaction active or Fault, however it got
there: with an EMCY or by its statusword alone), a drive with no TPDO1 for ``rpdo_timeout`` (and at least
``DRIVE_LOST_CYCLES`` SYNCs) or one whose heartbeat stopped latches a fault stop: the other drives get the
``fault_reaction`` (default limp: disable voltage; hold: quick stop, holding position;
:mod:`rdja_drivers.safety.stop`), the faulted one is powered off (never reset here), and commands are
ignored until ``recover`` (fault reset, re-enable). A drive whose fault came without an EMCY has its error
code 0x603F read by SDO off the cycle (:mod:`rdja_drivers.master.fault_query`), reported when it answers.
The supervisor's stops (timing watchdog, URDF limits) latch the same way with the ``stop_reaction``. A
drive held in CSP (:mod:`rdja_drivers.master.hold`) is in operation enabled while its target is quick stop
active: it holds.

**Commands.** A command older than ``command_timeout`` is a controller loss: the drives stop with the
``stop_reaction`` (default hold) until a fresh command comes (the bumpless hand-over of
:mod:`rdja_drivers.safety.supervisor`), reported as an event; the timing watchdog
(:mod:`rdja_drivers.safety.watchdog`) judges every applied command first, and its breach latches. A
stall of the cycle (SYNCs it never sent) of at least ``watchdog_stop_cycles`` SYNCs while the drives
follow a controller's commands (answering published samples) latches the watchdog's stop whatever the
freshness of the command after it, and whether the watchdog is armed yet: the drives applied the last
command open loop that long. None is applied unless every drive is operation enabled, no
fault stop is latched and no halt is on; after a recovery (and, in torque mode with the hold reaction,
after the first enable) the drives hold until a fresh command releases them.
"""

from __future__ import annotations

from collections.abc import Callable, Collection

from rdja_drivers.cia402 import DriveState
from rdja_drivers.master.commands import CommandSlot
from rdja_drivers.master.drive import EMCY, FAULT, LOST, MALFORMED, NOTICE, Drive, DriveEvent
from rdja_drivers.master.hold import PositionHold
from rdja_drivers.master.report import Reporter
from rdja_drivers.master.sample import Values
from rdja_drivers.safety.link_hold import LinkHold
from rdja_drivers.safety.stop import stop_target
from rdja_drivers.safety.supervisor import SafetyConfig, Supervisor, hold_text
from rdja_msgs_py.loop import FOLLOWING, DriveHold

__all__ = ["DriveStates"]

_ENABLED = DriveState.OPERATION_ENABLED
_QUICK_STOP = DriveState.QUICK_STOP_ACTIVE


class DriveStates:
    """Every drive's target, the fault stop, the halt, and which command the drives get (see the module)."""

    def __init__(self, drives: list[Drive], supervisor: Supervisor, safety: SafetyConfig, slot: CommandSlot,
                 reporter: Reporter, *, csp: bool, hardware_id: str, link_hold: LinkHold | None = None,
                 encoder_drives: tuple[int, ...] = (), hold: PositionHold | None = None,
                 query: Callable[[Drive], None] | None = None) -> None:
        """``hold``: the CSP hold (consulted: a drive held in CSP counts as holding); ``query``: asks for the
        error code of a drive whose fault came without an EMCY (off the cycle)."""
        self._drives = drives
        self._position_hold = hold
        self._query = query
        self._supervisor = supervisor
        self._safety = safety
        self._slot = slot
        self._reporter = reporter
        self._csp = csp
        self._hardware_id = hardware_id
        #: The arm's stop reaction (set-points that hold the links, :mod:`rdja_drivers.safety.link_hold`), or None;
        #: it reads the joint encoders of the drives at ``encoder_drives``.
        self.link_hold = link_hold
        self._encoder_drives = encoder_drives
        #: The CiA 402 state each drive is stepped towards (by index of ``drives``; one list, changed in place).
        self.targets = [DriveState.SWITCH_ON_DISABLED] * len(drives)
        self.fault = ""                   # the latched fault stop's cause; empty: none
        self.halted = False
        self.want_enabled = False         # enabled by the user (activate, ~/recover); False: powered off
        self.enabled_once = False         # enabled before: a later enable holds until a fresh command
        self.take_overs_lost = 0          # take-overs after a recovery lost to a controller that fell behind
        self._hold = FOLLOWING
        self._hold_key: tuple[str, bool, bool, bool] | None = None      # (the first call makes the hold)

    # ------------------------------------------------------------------------------ bring-up

    def reset(self) -> None:
        """A bring-up: every drive's target is switch on disabled (the cycle starts them powered off)."""
        self.targets[:] = [DriveState.SWITCH_ON_DISABLED] * len(self._drives)

    def startup_hold(self) -> bool:
        """Whether the first enable holds position until the first command: in torque mode with the ``hold``
        stop reaction (no controller yet is a controller not there; a free loaded joint would run away). A
        position-mode drive holds its position set-point anyway."""
        return not self._csp and self._safety.stop_reaction == "hold"

    def enabled_text(self) -> str:
        """What the drives do once enabled, for the log and ``~/init``."""
        sup = self._supervisor
        if sup.holding:
            return f"drives enabled, {hold_text(sup.startup)}"
        return "drives in operation enabled"

    # ----------------------------------------------------------------------------- the steps

    def will_hold(self) -> bool:
        """Whether the next enable holds until a (the first) command."""
        return self.enabled_once or self.startup_hold()

    def begin_enable(self) -> tuple[bool, bool]:
        """Enable: faults and the halt cleared, every drive to operation enabled (one already holding keeps
        holding: no moment of operation enabled at zero torque in between); (whether it then holds until a
        fresh command (enabled before), whether it holds until the first one (the start-up hold))."""
        hold = self.enabled_once
        startup = not hold and self.startup_hold()
        self._supervisor.cancel_hold()
        self.fault = ""
        self.halted = False
        self.want_enabled = True
        held = self._position_hold
        self.targets[:] = [_QUICK_STOP if hold and (d.state is _QUICK_STOP or (held is not None and held.held(i)))
                           else _ENABLED for i, d in enumerate(self._drives)]
        for d in self._drives:
            d.retarget()
        return hold, startup

    def enable_failed(self) -> None:
        """The drives did not get to operation enabled: the power stages stay off."""
        self.want_enabled = False
        self.targets[:] = [DriveState.READY_TO_SWITCH_ON] * len(self._drives)

    def enabled(self, hold: bool, startup: bool, now: float) -> None:
        """Every drive is operation enabled (at ``now``, s): the supervisor starts afresh; with ``hold`` or
        ``startup`` the drives hold position (quick stop active) until a fresh (the first) command."""
        self.enabled_once = True
        self._supervisor.restart(hold or startup, now, startup=startup)
        if hold or startup:
            self.targets[:] = [_QUICK_STOP] * len(self._drives)

    def disable(self) -> None:
        """Commands are no longer applied (the drives are powered off by :meth:`power_off`)."""
        self.want_enabled = False

    def power_off(self, target: DriveState = DriveState.READY_TO_SWITCH_ON) -> None:
        """Every drive to ``target`` (shutdown 0x06: ready to switch on; or switch on disabled)."""
        self.targets[:] = [target] * len(self._drives)

    def homing(self, indices: Collection[int], target: DriveState) -> None:
        """Homing (no user's enable: no command applies): the drives at ``indices`` to ``target`` (operation
        enabled, to home; switch on disabled, done)."""
        for i in indices:
            self.targets[i] = target

    def halt(self) -> None:
        """Quick stop every drive not in Fault (the drives hold position); ``recover`` or ``enable`` resumes."""
        self.halted = True
        self.targets[:] = [t if d.state is DriveState.FAULT else _QUICK_STOP
                        for d, t in zip(self._drives, self.targets, strict=True)]

    # -------------------------------------------------------------------------------- stops

    def fault_stop(self, why: str, source: Drive | None = None, reaction: str | None = None) -> None:
        """Latch a fault stop: the other drives to the stop ``reaction`` (default: the fault reaction; hold =
        quick stop, limp = disable voltage; :mod:`rdja_drivers.safety.stop`), the faulted one powered off
        (never reset here); commands are ignored until recover."""
        first = not self.fault
        if first:
            self.fault = why
        target = stop_target(reaction or self._safety.fault_reaction)
        self._supervisor.cancel_hold()
        # the arm's hold: its drives stay enabled and the cycle sends them the set-points that hold the links
        links, drives = self.link_hold, self._drives
        held = (first and links is not None and source is None and target is _QUICK_STOP
                and all(d.state is _ENABLED for d in drives))
        how = "" if links is None or not first else (
            links.engage(self._joints()[0]) if held else links.release())
        targets = self.targets
        for i, d in enumerate(drives):
            t = targets[i]
            if t is not _ENABLED and t is not _QUICK_STOP:
                continue
            if d is source or d.state is DriveState.FAULT:
                targets[i] = DriveState.READY_TO_SWITCH_ON     # power off; only recover resets the fault
            elif not held and not (t is _QUICK_STOP and target is _QUICK_STOP):
                targets[i] = target
        if first:
            self._reporter.emit("error", f"fault stop: {why}" + (f"; {how}" if how else ""))

    def hold_setpoints(self) -> Values | None:
        """During a fault stop the arm's link hold engaged: the set-points that hold the links at this SYNC
        (from the joint encoders' angles and speeds); else None."""
        links = self.link_hold
        if links is None or not self.fault or not links.engaged:
            return None
        return links.setpoints(*self._joints())

    def _joints(self) -> tuple[list[float], list[float]]:
        """The joint encoders' angles (rad) and speeds (rad/s) as the drives reading them decoded them last."""
        tracks = [self._drives[k].joint for k in self._encoder_drives]
        return ([0.0 if j is None else j.position for j in tracks], [0.0 if j is None else j.velocity for j in tracks])

    def on_drive_event(self, d: Drive, event: DriveEvent) -> None:
        """What decoding a frame of ``d`` found: a fault stop (Fault, EMCY, lost), or a report."""
        kind = event.kind
        if kind == FAULT:
            self.fault_stop(event.text, source=d)
            emcy = event.emcy
            self._reporter.emit("error", f"{d.map.label}: {event.detail}, " + (
                f"with {emcy}" if emcy is not None else "no EMCY: error code 0x603F requested by SDO"))
            if emcy is None and self._query is not None:
                self._query(d)
        elif kind == EMCY:
            self.fault_stop(event.text, source=d)
            self._reporter.emit("error", f"{d.map.label}: {event.emcy}")
        elif kind == LOST:
            self.fault_stop(event.text)
        elif kind == NOTICE:
            self._reporter.emit("info", event.text)
        elif kind == MALFORMED:
            self._reporter.note(event.text)

    def on_hold_failure(self, why: str) -> None:
        """A drive could not be held in (or released from) cyclic synchronous position: a stop with the stop
        reaction, naming it."""
        self.fault_stop(why, reaction=self._safety.stop_reaction)

    def on_limit(self, why: str) -> None:
        """The supervisor found a sample beyond a URDF limit: a stop with the stop reaction, if enabled."""
        if self.want_enabled and not self.fault:
            self.fault_stop(why, reaction=self._safety.stop_reaction)

    # ------------------------------------------------------------------------------ commands

    def commands_allowed(self) -> bool:
        """Whether the drives take commands: every one operation enabled, or leaving a hold for it (quick stop
        active with operation enabled as its target: the command that released the hold, and those after
        it, go out while the drive confirms; it holds until then), with no fault stop or halt."""
        if not self.want_enabled or self.fault or self.halted:
            return False
        targets = self.targets
        for i, d in enumerate(self._drives):
            state = d.state
            if state is _ENABLED:
                if targets[i] is _QUICK_STOP and self._held_in_csp(i):     # (enabled, holding in CSP)
                    return False
                continue
            if not (state is _QUICK_STOP and targets[i] is _ENABLED and not self._supervisor.holding):
                return False
        return True

    def _held_in_csp(self, i: int) -> bool:
        held = self._position_hold
        return held is not None and held.overrides[i] is not None

    def command_to_apply(self, now: float, skipped: int) -> Values | None:
        """The command values this SYNC (at ``now``, s) applies, or None (zero torque, or hold): the latest
        command if it is fresh and commands are allowed, after ``skipped`` SYNCs the cycle never sent (a
        stall). Reports a stall, a timeout or a resumption; counts on-time and late answers."""
        slot = self._slot
        cmd, fresh, timed_out, new = slot.take(now)
        allowed = self.commands_allowed()
        sup = self._supervisor
        reporter = self._reporter
        if skipped and allowed and cmd is not None:   # a stall while the drives followed commands: the watchdog
            stall = sup.on_stall(skipped, cmd[2])
            if stall:
                self.fault_stop(stall, reaction=self._safety.stop_reaction)
                allowed = False
                skipped = 0
        if timed_out:
            reporter.emit("warn", f"no command for {slot.timeout:g} s")
            if allowed:                       # controller lost: the stop reaction, until a fresh command
                self.hold_until_fresh(now)
                allowed = False
        startup = sup.startup
        if (fresh and cmd is not None and sup.holding and self.want_enabled and not self.fault
                and not self.halted and sup.releases_hold(cmd[2], cmd[1])):
            self.targets[:] = [_ENABLED] * len(self._drives)    # the hold ends with this command: apply it
            allowed = self.commands_allowed()
            reporter.emit("info", "the first command: the drives follow commands" if startup
                          else "a fresh command after the recovery: the drives follow commands again")
        if not (allowed and fresh) or cmd is None:
            return None
        breach = sup.on_command(cmd[2], new, skipped)
        if breach:                            # the timing watchdog
            self.fault_stop(breach, reaction=self._safety.stop_reaction)
            return None
        lost = sup.take_over_lost
        if lost:                              # a controller that fell behind in its take-over: hold again
            reporter.emit("warn", f"{lost}: holding position until a fresh command")
            self.take_overs_lost += 1
            self.hold_until_fresh(now)
            return None
        slot.count_answer(cmd[2])
        return cmd[0]

    def hold_until_fresh(self, now: float) -> None:
        """The stop reaction (hold) until a fresh command answering a sample after ``now`` (s) takes over:
        a lost controller or take-over, not a fault."""
        self.targets[:] = [stop_target(self._safety.stop_reaction)] * len(self._drives)
        self._supervisor.restart(True, now)

    # --------------------------------------------------------------------------------- hold

    def drive_hold(self) -> DriveHold:
        """The driver's hold state for the loop (one object while it does not change)."""
        sup = self._supervisor
        key = (self.fault, self.halted, sup.holding, sup.startup)
        if key != self._hold_key:
            fault, halted, holding, startup = key
            reason = (f"fault stop: {fault}" if fault else "halted (quick stop)" if halted
                      else hold_text(startup) if holding else "")
            self._hold = DriveHold(holding=bool(reason), reason=reason, startup=holding and startup and not fault
                                   and not halted, stop_reaction=self._safety.stop_reaction,
                                   hardware_id=self._hardware_id)
            self._hold_key = key
        return self._hold
