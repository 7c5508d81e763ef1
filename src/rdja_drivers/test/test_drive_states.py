"""The drive states, alone: the only writer of each drive's target, the fault stop, the halt, the holds and
the command each SYNC applies, with the safety supervisor and the command slot, on two RDJ-DA drives that
report what they are told (no bus, no thread: the SYNCs are driven here, a stall is SYNCs skipped)."""

from __future__ import annotations

import struct
import time

import pytest

from rdja_drivers.cia402 import DriveState, statusword_of
from rdja_drivers.emcy import encode_emcy
from rdja_drivers.hardware import load_hardware
from rdja_drivers.master.clock import SyncClock
from rdja_drivers.master.commands import CommandSlot
from rdja_drivers.master.cycle import Cycle
from rdja_drivers.master.drive import Drive
from rdja_drivers.master.report import Reporter
from rdja_drivers.master.sample import Values
from rdja_drivers.master.states import DriveStates
from rdja_drivers.safety.supervisor import SafetyConfig, Supervisor

HW = load_hardware("nagai2011")
T = 0.001
TPDO1 = struct.Struct("<Hih")
ENABLED, HOLD, OFF = DriveState.OPERATION_ENABLED, DriveState.QUICK_STOP_ACTIVE, DriveState.READY_TO_SWITCH_ON
LIMP = DriveState.SWITCH_ON_DISABLED


class Rig:
    """Two drives that reach every target at once, the supervisor, the slot and the states (wall clock)."""

    def __init__(self, **safety: str) -> None:
        self.config = SafetyConfig(**safety)  # type: ignore[arg-type]
        self.clock = SyncClock(T, lockstep=False)
        self.drives = [Drive(HW, spec, lost_cycles=250, period=T) for spec in HW.drives]
        self.supervisor = Supervisor(self.config, None, T)
        self.events: list[tuple[str, str]] = []
        self.reporter = Reporter(lambda level, text: self.events.append((level, text)))
        self.slot = CommandSlot(2, self.clock, 0.1)
        self.states = DriveStates(self.drives, self.supervisor, self.config, self.slot, self.reporter, csp=False,
                                  hardware_id=HW.name)
        self.report()

    def report(self, state: DriveState | None = None) -> int:
        """SYNC: every drive reports ``state`` (default: its target) in its TPDO1, the sample is published;
        its stamp, ns."""
        self.clock.advance()
        self.clock.after_send(True)
        for d, target in zip(self.drives, self.states.targets, strict=True):
            sw = statusword_of(state or target)
            d.on_tpdo1(bytearray(TPDO1.pack(sw, 0, 0)), self.clock.index, Cycle.MAX_LAG)
            event = d.decode(self.clock)
            if event is not None:
                self.states.on_drive_event(d, event)
        ns = self.slot.publish(self.clock.stamp[self.clock.index % self.clock.RING])
        self.supervisor.on_sample(ns, (0.0, 0.0), (0.0, 0.0), (0.0, 0.0), now=self.clock.now())
        return ns

    def answer(self, ns: int, skipped: int = 0, after: float = 0.0) -> Values | None:
        """A controller answers the sample ``ns``; the command the next SYNC (``after`` s later, past
        ``skipped`` SYNCs never sent) applies."""
        self.slot.set([0.5, -0.25], ns)
        return self.states.command_to_apply(time.time() + after, skipped)

    def enable(self) -> tuple[bool, bool]:
        hold, startup = self.states.begin_enable()
        self.report()
        self.states.enabled(hold, startup, self.clock.now())
        self.report()
        return hold, startup

    def follow(self) -> None:
        """Enabled and following commands (the start-up hold released by the first command)."""
        self.enable()
        for _ in range(3):
            self.answer(self.report())
        assert self.states.commands_allowed() and self.states.targets == [ENABLED, ENABLED]
        assert self.events == [("info", "the first command: the drives follow commands")]
        self.events.clear()


@pytest.mark.parametrize(("reaction", "others"), [("hold", HOLD), ("limp", LIMP)])
def test_a_fault_stop_stops_the_others_with_the_fault_reaction_and_powers_the_faulted_drive_off(
        reaction: str, others: DriveState) -> None:
    rig = Rig(fault_reaction=reaction)
    rig.follow()
    d = rig.drives[0]
    event = d.on_emcy(bytearray(encode_emcy(0x2310, 0x03)))
    assert event is not None
    rig.states.on_drive_event(d, event)
    assert rig.states.targets == [OFF, others]
    assert rig.states.fault.startswith("drive actuator1 (node 1) sent EMCY 0x2310")
    errors = [text for level, text in rig.events if level == "error"]
    assert errors == [f"fault stop: {rig.states.fault}", f"drive actuator1 (node 1): {d.emcy}"]
    rig.states.fault_stop("a second cause")                  # latched once: the first cause stays
    assert rig.states.fault.startswith("drive actuator1") and len(rig.events) == 2
    for _ in range(50):                                      # fresh commands change nothing
        assert rig.answer(rig.report()) is None
    assert rig.states.targets == [OFF, others] and rig.states.drive_hold().holding


def test_a_drive_that_faults_is_powered_off_and_the_limit_stop_holds_with_the_stop_reaction() -> None:
    rig = Rig()
    rig.follow()
    rig.report(DriveState.FAULT)                             # both drives report Fault: the first one stops all
    # actuator 1 powered off, actuator 2 limp (its own Fault came after the stop: nothing more to do)
    assert rig.states.fault == "drive actuator1 (node 1) faulted" and rig.states.targets == [OFF, LIMP]
    rig = Rig(stop_reaction="hold", fault_reaction="limp")
    rig.follow()
    rig.states.on_limit("limit: output position +3.2000 rad beyond <= 3.1416 rad")
    assert rig.states.targets == [HOLD, HOLD] and rig.states.fault.startswith("limit: output")


def test_a_halt_holds_every_drive_until_recover() -> None:
    rig = Rig()
    rig.follow()
    rig.states.halt()
    assert rig.states.targets == [HOLD, HOLD] and rig.states.halted
    assert rig.answer(rig.report()) is None and not rig.states.commands_allowed()
    assert rig.states.drive_hold().reason == "halted (quick stop)"
    hold, _ = rig.enable()                                   # ~/recover
    assert hold and not rig.states.halted and rig.states.targets == [HOLD, HOLD]    # held until fresh


def test_enable_after_a_stop_holds_until_a_fresh_command_answering_a_sample_after_the_recovery() -> None:
    rig = Rig()
    rig.follow()
    before = rig.report()
    rig.states.on_limit("limit: actuator1 position")
    assert rig.states.targets == [HOLD, HOLD]
    hold, startup = rig.enable()                             # ~/recover: fault cleared, holding
    assert hold and not startup and rig.states.fault == "" and rig.supervisor.holding
    assert rig.states.targets == [HOLD, HOLD] and rig.states.enabled_text().endswith("until a fresh command")
    assert rig.answer(before) is None                        # what the controller computed before the stop
    assert rig.states.targets == [HOLD, HOLD]
    rig.events.clear()
    assert rig.answer(rig.report()) == (0.5, -0.25)          # released: applied at once
    assert rig.states.targets == [ENABLED, ENABLED] and not rig.supervisor.holding
    assert rig.events == [("info", "a fresh command after the recovery: the drives follow commands again")]
    assert rig.answer(rig.report()) == (0.5, -0.25)


def test_a_command_timeout_holds_and_a_fresh_command_releases_the_hold_by_itself() -> None:
    rig = Rig()
    rig.follow()
    ns = rig.report()
    rig.slot.set([0.5, -0.25], ns)
    assert rig.states.command_to_apply(time.time() + 0.15, 0) is None      # 0.15 s without a command
    assert ("warn", "no command for 0.1 s") in rig.events and rig.slot.counters.command_timeouts == 1
    assert rig.states.targets == [HOLD, HOLD] and not rig.states.fault
    rig.answer(rig.report())                                 # a fresh one: the hold ends (no fault latched)
    assert rig.states.targets == [ENABLED, ENABLED] and rig.answer(rig.report()) == (0.5, -0.25)


@pytest.mark.parametrize("fresh_after", [False, True], ids=["stale-after", "fresh-after"])
@pytest.mark.parametrize("stall", [0.3, 2.0])
def test_a_stall_of_the_cycle_latches_the_watchdog_stop_whatever_the_command_after_it(
        stall: float, fresh_after: bool) -> None:
    """The cycle stalled ``stall`` s (its SYNCs never sent) while the drives followed commands (the watchdog
    still in its start-up grace): the drives applied the last command open loop that long. The SYNC after
    it latches the watchdog's stop (hold), whether the command it finds is the stale one from before the
    stall or a fresh one; fresh commands do not release it, only a recovery does."""
    rig = Rig()
    rig.follow()
    assert not rig.supervisor.watchdog.armed
    ns = rig.report()
    skipped = round(stall / T)
    if fresh_after:                                          # the controller answered right after the stall
        assert rig.answer(ns, skipped) is None
    else:                                                    # the command from before the stall, now stale
        rig.slot.set([0.5, -0.25], ns)
        assert rig.states.command_to_apply(time.time() + stall, skipped) is None
    fault = rig.states.fault
    assert fault.startswith("timing watchdog:") and f"the last {skipped} never sent" in fault
    assert f"stalled {skipped} SYNCs, {skipped * T:.3f} s" in fault
    assert ("error", f"fault stop: {fault}") in rig.events
    assert rig.states.targets == [HOLD, HOLD]
    for _ in range(1000):                                    # a second of fresh commands: still held, latched
        assert rig.answer(rig.report()) is None
    assert rig.states.targets == [HOLD, HOLD] and rig.states.fault == fault
    rig.enable()                                             # ~/recover
    assert not rig.states.fault
    rig.answer(rig.report())
    assert rig.states.targets == [ENABLED, ENABLED]


def test_a_short_stall_or_one_while_the_drives_hold_latches_nothing() -> None:
    rig = Rig()
    rig.follow()
    assert rig.answer(rig.report(), skipped=10) == (0.5, -0.25)     # 10 SYNCs: below the 20 of the stop
    assert not rig.states.fault and rig.supervisor.watchdog.bursts == 1
    rig.states.halt()
    rig.answer(rig.report(), skipped=500)                    # halted: the drives hold by themselves
    assert not rig.states.fault
