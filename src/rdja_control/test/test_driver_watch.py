"""A controller follows only its own driver's hold (rdja_control.nodes.driver_watch), from /diagnostics."""

from __future__ import annotations

from diagnostic_msgs.msg import DiagnosticArray

from rdja_control.nodes.driver_watch import DriverWatch
from rdja_msgs_py.conversions import diagnostic_status
from rdja_msgs_py.drive_status import hold_values, safety_status_name
from rdja_msgs_py.loop import DriveHold


def _array(node: str, halted: bool) -> DiagnosticArray:
    msg = DiagnosticArray()
    msg.status = [diagnostic_status(safety_status_name("can_motor_driver"), "nagai2011", "warn",
                                    "halted (quick stop)" if halted else "no fault",
                                    hold_values("", halted, False, "hold", node))]
    return msg


def test_the_halt_of_another_stacks_driver_is_not_followed() -> None:
    """Two stacks of the same hardware on one domain, in /a and /b: the controller of /a follows /a's driver
    (the subscriber of its command topic) and not /b's; the graph is asked again for a node it does not know,
    at most every REFRESH s."""
    looks: list[int] = []
    holds: list[DriveHold] = []

    def subscribers() -> list[str]:
        looks.append(1)
        return ["/a/can_motor_driver"]

    watch = DriverWatch(subscribers, holds.append)
    watch.on_diagnostics(_array("/b/can_motor_driver", halted=True))
    watch.on_diagnostics(_array("/b/can_motor_driver", halted=True))
    assert holds == [] and watch.ignored == 2 and len(looks) == 1        # (the second: within REFRESH)
    watch.on_diagnostics(_array("/a/can_motor_driver", halted=True))
    watch.on_diagnostics(_array("/a/can_motor_driver", halted=False))
    assert [(h.holding, h.reason) for h in holds] == [(True, "halted (quick stop)"), (False, "")]
    assert len(looks) == 1                                              # a known driver: no graph query


def test_a_driver_that_appears_later_is_followed_once_the_graph_shows_it() -> None:
    graph: list[str] = []
    holds: list[DriveHold] = []
    watch = DriverWatch(lambda: list(graph), holds.append)
    watch.REFRESH = 0.0
    watch.on_diagnostics(_array("/can_motor_driver", halted=True))
    assert holds == []
    graph.append("/can_motor_driver")
    watch.on_diagnostics(_array("/can_motor_driver", halted=True))
    assert [h.holding for h in holds] == [True]
