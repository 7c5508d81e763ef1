"""What the ROS graph shows around the driver: publishers on its command topic that are not its controller,
and other nodes of its own name (a second stack on the domain).

:class:`GraphWatch` is asked by the diagnostics once a period (:mod:`rdja_drivers.node.diagnostics`); the
publishers that are not the controller are :func:`~rdja_drivers.node.command_source.foreign_publishers`'s.
A change of either is logged once (a new foreign publisher as a warning, a second node of the driver's name as
an error), and the texts are the diagnostics' messages.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

from rdja_drivers.node.command_source import foreign_publishers

__all__ = ["GraphWatch"]


class GraphWatch:
    """The command topic's publishers and the driver's namesakes, as last seen (see the module)."""

    def __init__(self, command_topic: str, name: tuple[str, str], qualified_name: str, *, composed: bool,
                 publishers: Callable[[str], Sequence[Any]], nodes: Callable[[], Sequence[tuple[str, str]]],
                 logger: Any) -> None:
        """``command_topic``: fully resolved; ``name``: the driver's (name, namespace); ``publishers`` and
        ``nodes``: the node's ``get_publishers_info_by_topic`` and ``get_node_names_and_namespaces``."""
        self.command_topic = command_topic
        self._name = name
        self._qualified = qualified_name
        self._composed = composed
        self._publishers = publishers
        self._nodes = nodes
        self._logger = logger
        self._foreign: list[str] = []   # the command topic's publishers that are not the controller, last seen
        self._namesakes = 1             # nodes of the driver's name in the graph, last seen

    def namesakes(self) -> int:
        """The nodes of the driver's name and namespace in the graph (1: itself only); a second one logged."""
        n = list(self._nodes()).count(self._name)
        if n > 1 and self._namesakes <= 1:
            self._logger.error(self.namesake_text(n))
        self._namesakes = n
        return n

    def namesake_text(self, n: int) -> str:
        return (f"{n} nodes named {self._qualified} in the graph: a second stack on this domain, whose states "
                "and commands mix with this one's; stop one of them")

    def command_publishers(self) -> tuple[int, list[str]]:
        """(publishers the graph shows on the command topic, those that are not the controller); a change of
        the latter logged."""
        topic = self.command_topic
        pubs = [(i.node_namespace, i.node_name) for i in self._publishers(topic)]
        foreign = foreign_publishers(topic, pubs, self._composed)
        if foreign != self._foreign:
            self._foreign = foreign
            if foreign:
                self._logger.warning(self.foreign_text(foreign))
            else:
                self._logger.info(f"{topic}: no publisher but the driver's controller any more")
        return len(pubs), foreign

    def foreign_text(self, foreign: list[str]) -> str:
        if self._composed:
            return (f"a publisher on {self.command_topic} that is not the driver's controller: {', '.join(foreign)} "
                    "(its commands are not taken: the driver's come from the control loop)")
        return (f"{len(foreign)} publishers on {self.command_topic}: {', '.join(foreign)} (one controller "
                "expected; while a controller answers the samples, commands that answer none are refused)")
