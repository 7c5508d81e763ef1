"""Who commands the driver (rdja_drivers.node.command_source): the controller answering its samples, and
the publishers that are not it."""

from __future__ import annotations

from rdja_drivers.node.command_source import CommandSource, foreign_publishers
from rdja_msgs_py.taps import TAPS

MS = 1_000_000


def test_once_a_controller_answered_the_samples_a_command_answering_none_is_refused() -> None:
    """Samples every ms: an open-loop user's commands are taken until a controller answers a sample; from
    then on an outside stream (stamped with its own clock, or not at all) is refused, with the controller's
    commands going on or gone, until the driver is configured anew."""
    src = CommandSource()
    assert src.refusal(777) == ""                                # no controller yet: open loop is taken
    for k in range(1, 11):
        src.published(k * MS)
    assert src.refusal(10 * MS) == "" and src.controller         # the controller, answering SYNC 10
    why = src.refusal(1_798_000_000_000_000_000)
    assert "answers no sample" in why and "configure the driver anew" in why and src.refused == 1
    assert src.refusal(None) != ""                               # an unstamped command likewise
    assert src.refusal(9 * MS) == ""                             # a late answer is still the controller's
    assert src.refusal(555) != ""                                # the controller gone: still refused
    src.reset()                                                  # configured anew: a new master
    assert src.refusal(555) == "" and not src.answers(10 * MS)


def test_only_the_last_samples_are_remembered() -> None:
    src = CommandSource()
    for k in range(1, CommandSource.MEMORY + 101):
        src.published(k * MS)
    assert not src.answers(50 * MS) and src.answers(150 * MS) and src.answers((CommandSource.MEMORY + 100) * MS)


class _Source:
    def __init__(self, topic: str, node_key: tuple[str, str]) -> None:
        self.topic, self.node_key = topic, node_key


def test_the_publishers_that_are_not_the_drivers_controller() -> None:
    topic = "/rdja/actuator_commands"
    # separate: the graph cannot tell the controller: every publisher once there are two
    assert foreign_publishers(topic, [("/", "impedance_controller")], composed=False) == []
    assert foreign_publishers(topic, [("/", "test_probe"), ("/", "impedance_controller")], composed=False) == [
        "/impedance_controller", "/test_probe"]
    # composed: the loop's controller is a publisher of this process; any other is foreign
    controller = _Source(topic, ("/", "impedance_controller"))
    TAPS.add_source(controller)
    assert foreign_publishers(topic, [("/", "impedance_controller")], composed=True) == []
    assert foreign_publishers(topic, [("/", "impedance_controller"), ("/b", "impedance_controller")],
                              composed=True) == ["/b/impedance_controller"]
    del controller
