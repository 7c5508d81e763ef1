"""Who commands the driver (rdja_drivers.node.command_source): the controller answering its samples, and
the publishers that are not it."""

from __future__ import annotations

from rdja_drivers.node.command_source import CommandSource, foreign_publishers
from rdja_msgs_py.taps import TAPS

MS = 1_000_000


def test_while_a_controller_answers_the_samples_a_command_answering_none_is_refused() -> None:
    """Samples every ms; the controller answers them; an outside stream (stamped with its own clock) is
    refused while the controller's commands keep coming (command_timeout 0.1 s) and taken once it is gone:
    an open-loop user of the driver keeps its commands."""
    src = CommandSource(command_timeout=0.1)
    assert src.refusal(777, now=0.0) == ""                       # no controller yet: open loop is taken
    for k in range(1, 11):
        src.published(k * MS)
    assert src.refusal(10 * MS, now=1.0) == ""                   # the controller, answering SYNC 10
    why = src.refusal(1_798_000_000_000_000_000, now=1.05)
    assert "answers no sample" in why and src.refused == 1
    assert src.refusal(None, now=1.09) != ""                     # an unstamped command likewise
    assert src.refusal(9 * MS, now=1.095) == ""                  # a late answer is still the controller's
    assert src.refusal(555, now=1.2) == ""                       # the controller gone for 0.1 s: open loop again


def test_only_the_last_samples_are_remembered() -> None:
    src = CommandSource(command_timeout=0.1)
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
