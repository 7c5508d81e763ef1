"""The driver's hold on /diagnostics (rdja_msgs_py.drive_status): written and read back by one definition."""

from __future__ import annotations

import pytest

from rdja_msgs_py.conversions import diagnostic_status
from rdja_msgs_py.drive_status import DriverHold, hold_values, read_hold, safety_status_name
from rdja_msgs_py.loop import DriveHold


def _status(message: str, **hold: object) -> object:
    values = {**hold_values(**hold), "enabled": True, "watchdog_missing": 0}   # type: ignore[arg-type]
    return diagnostic_status(safety_status_name("can_motor_driver"), "nagai2011", "warn", message, values)


@pytest.mark.parametrize(("message", "fault", "halted", "holding", "held"), [
    ("fault stop: timing watchdog: 20 SYNCs without a fresh command", "timing watchdog: 20 SYNCs", False, False, True),
    ("halted (quick stop)", "", True, False, True),
    ("holding: waiting for a fresh command (answering a sample after the recovery)", "", False, True, True),
    ("no fault", "", False, False, False),
])
def test_a_hold_written_into_the_safety_status_reads_back_as_the_drivers_hold(
        message: str, fault: str, halted: bool, holding: bool, held: bool) -> None:
    status = _status(message, fault=fault, halted=halted, holding=holding, stop_reaction="limp",
                     node="/left/can_motor_driver")
    got = read_hold(status)
    assert got == DriverHold("/left/can_motor_driver", DriveHold(
        holding=held, reason=message if held else "", stop_reaction="limp", hardware_id="nagai2011"))


def test_other_statuses_are_not_a_drivers_hold() -> None:
    assert read_hold(diagnostic_status("impedance_controller: impedance", "nagai2011", "ok", "controlling",
                                       {"stop_reaction": "hold"})) is None
    assert read_hold(diagnostic_status("someone: safety", "x", "ok", "fine", {"fault": "none"})) is None
    assert safety_status_name("can_motor_driver") == "can_motor_driver: safety"
