"""Commands: the latest one, its freshness, the limits, and its packing into the RPDO1s of a SYNC.

A command older than ``command_timeout`` is a controller loss: the drives stop with the ``stop_reaction``
(default hold, :mod:`rdja_drivers.safety.stop`) until a fresh command comes (the bumpless hand-over of
:mod:`rdja_drivers.safety.supervisor`), reported through ``on_event``; the timing watchdog
(:mod:`rdja_drivers.safety.watchdog`) judges every applied command first, and its breach latches. None
is applied unless every drive is operation enabled, no fault stop is latched and no halt is on; after a
recovery (and, in torque mode with the hold reaction, after the first enable) the drives hold until a
fresh command releases them. Every torque sent is cut at
the soft URDF limits, then to the drive's torque, power and speed limits and to the spring stroke
(:mod:`rdja_drivers.limits`); every position set-point moves at most at the motor's soft speed limit
(``soft_limit_margin`` inside the hard one the supervisor checks).
"""

from __future__ import annotations

import time

import numpy as np
import numpy.typing as npt

from rdja_description.fast import all_finite
from rdja_drivers.cia402 import DriveState
from rdja_drivers.limits import limit_setpoint, limit_torque
from rdja_drivers.master.bringup import BringUp
from rdja_drivers.master.runtime import DriveRuntime
from rdja_drivers.master.sample import Values
from rdja_drivers.object_dictionary import wrap_int32
from rdja_drivers.safety.stop import stop_target

__all__ = ["Commands"]


class Commands(BringUp):
    """The command path from ``set_command`` to the RPDO1 frames."""

    def set_command(self, values: npt.ArrayLike, stamp_ns: int | None = None) -> None:
        """The latest command: actuator-side torques, N m (CST), or actuator-side positions, rad (CSP).

        ``stamp_ns``: the stamp of the sample it answers (a controller copies it): counted on time when it
        is the sample published last at the SYNC that applies it (``counters.commands_on_time``), late when
        it is an earlier one (``counters.commands_late``); a command stamped otherwise answers no sample."""
        floats: Values | None = None
        if (type(values) is list or type(values) is tuple) and len(values) == self.n:
            floats = tuple(values)            # n Python floats: what numpy would make of them, without the array
            for x in floats:
                if type(x) is not float:
                    floats = None
                    break
        if floats is None:                    # anything else: through numpy
            v = np.array(values, dtype=float).reshape(-1)
            if v.shape != (self.n,):
                raise ValueError(f"a command has {self.n} values, got {v.shape[0]}")
            floats = tuple(v.tolist())
        if not all_finite(floats):
            raise ValueError(f"a command must be finite, got {list(floats)}")
        now = self._sync_index * self.sync_period if self.lockstep else time.time()     # (self.now)
        self._command = (floats, now, stamp_ns)
        self.counters.commands += 1
        event = self._command_event
        if not event.is_set():                # (set already: nobody waits, and the cycle reads _command first)
            event.set()

    def _commands_allowed(self) -> bool:
        """Whether the drives take commands: every one operation enabled, or leaving a hold for it (quick stop
        active with operation enabled as its target: the command that released the hold, and those after
        it, go out while the drive confirms; it holds until then), with no fault stop or halt."""
        if not self._want_enabled or self.fault or self.halted:
            return False
        for d in self._drives:
            if d.state is DriveState.OPERATION_ENABLED:
                continue
            if not (d.state is DriveState.QUICK_STOP_ACTIVE and d.target is DriveState.OPERATION_ENABLED
                    and not self.supervisor.holding):
                return False
        return True

    def _controller_present(self) -> bool:
        """Lockstep: whether commands are coming (the last one is younger than command_timeout)."""
        cmd = self._command
        if cmd is None:
            return False
        now = self._sync_index * self.sync_period if self.lockstep else time.time()     # (self.now)
        return now - cmd[1] <= self.command_timeout

    def _command_to_apply(self) -> Values | None:
        """The command values this SYNC applies, or None (zero torque, or hold): the latest command if it is
        fresh and commands are allowed. Reports a timeout or a resumption, counts on-time and late answers."""
        now = self._sync_index * self.sync_period if self.lockstep else time.time()     # (self.now)
        cmd = self._command
        fresh = cmd is not None and now - cmd[1] <= self.command_timeout
        allowed = self._commands_allowed()
        state = "none" if cmd is None else ("fresh" if fresh else "stale")
        sup = self.supervisor
        if state == "stale" and self._fresh_state == "fresh":
            self.counters.command_timeouts += 1
            self._emit("warn", f"no command for {self.command_timeout:g} s")
            if allowed:                       # controller lost: the stop reaction, until a fresh command
                self._hold_until_fresh(now)
                allowed = False
        self._fresh_state = state
        startup = sup.startup
        if (fresh and cmd is not None and sup.holding and self._want_enabled and not self.fault
                and not self.halted and sup.releases_hold(cmd[2], cmd[1])):
            for d in self._drives:            # the hold ends with this command: enable operation, apply it
                d.target = DriveState.OPERATION_ENABLED
            allowed = self._commands_allowed()
            self._emit("info", "the first command: the drives follow commands" if startup
                       else "a fresh command after the recovery: the drives follow commands again")
        new, self._last_applied = cmd is not self._last_applied, cmd
        skipped, self._skipped = self._skipped, 0
        if not (allowed and fresh) or cmd is None:
            return None
        breach = sup.on_command(cmd[2], new, skipped)
        if breach:                            # the timing watchdog
            self._fault_stop(breach, reaction=self.safety.stop_reaction)
            return None
        lost = sup.take_over_lost
        if lost:                              # a controller that fell behind in its take-over: hold again
            self._emit("warn", f"{lost}: holding position until a fresh command")
            self.counters.take_overs_lost += 1
            self._hold_until_fresh(now)
            return None
        if cmd[2] is not None:
            if cmd[2] == self._published_ns:
                self.counters.commands_on_time += 1
            elif cmd[2] in self._published_set:       # (a command stamped otherwise answers no sample)
                self.counters.commands_late += 1
        return cmd[0]

    def _hold_until_fresh(self, now: float) -> None:
        """The stop reaction (hold) until a fresh command answering a sample after ``now`` (s) takes over:
        a lost controller or take-over, not a fault."""
        target = stop_target(self.safety.stop_reaction)
        for d in self._drives:
            d.target = target
        self.supervisor.restart(True, now)

    def _send_setpoints(self, values: Values | None) -> None:
        """One RPDO1 per drive: ``values`` (or zero torque / hold for None) cut to the soft URDF limits
        (torque mode) and the drives' limits, and packed."""
        drives = self._drives
        counters = self.counters
        links = self.link_hold
        if values is None and self.fault and links is not None and links.engaged:     # the arm's stop reaction
            enc = self._encoder_drives
            values = links.setpoints([drives[k].jposition for k in enc], [drives[k].jvelocity for k in enc])
        if values is not None and not self.csp:
            cut = list(values)
            if self.supervisor.cut_torques(cut, [d.position for d in drives], [d.velocity for d in drives]):
                values = tuple(cut)
                counters.limited += 1
        enabled = DriveState.OPERATION_ENABLED
        for i, d in enumerate(drives):
            if self._pack_setpoint(d, None if values is None else values[i]) and values is not None:
                counters.limited += 1
            if self._send(d.msg_rpdo1) and values is not None and d.target is enabled:
                d.armed = True                # latched at this SYNC: enable operation may follow
            elif d.target is not enabled:
                d.armed = False

    def _pack_setpoint(self, d: DriveRuntime, value: float | None) -> bool:
        """Pack a drive's set-point (``value``, or zero torque / hold for None) into its RPDO1 after the
        limits; whether a limit cut it."""
        s = d.spec
        if self.csp:
            if d.state is not DriveState.OPERATION_ENABLED or not d.sampled:
                d.sent = d.hold = d.position          # follow the motor while it is not driven
                d.sent_velocity = 0.0
                target = d.position
            elif value is not None:
                target = value
                d.hold = d.position
            else:
                target = d.hold
            sent, d.sent_velocity, cut = limit_setpoint(s, target, d.sent, self.sync_period,
                                                        1.0 - self.safety.soft_limit_margin, d.sent_velocity)
            d.sent = sent
            d.rpdo1.codec.pack_into(d.msg_rpdo1.data, 0, wrap_int32(s.to_counts(sent)))
        else:
            tau = value if value is not None else 0.0
            sent, cut = limit_torque(s, tau, d.velocity, d.position)
            d.sent = sent
            v = round(s.direction * sent / s.torque_unit)       # s.to_permille(sent), written out
            m = s.max_torque_permille
            d.rpdo1.codec.pack_into(d.msg_rpdo1.data, 0, -m if v < -m else (m if v > m else v))
        return cut
