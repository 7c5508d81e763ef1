"""A bag that ``rdja-stack`` records with the graph: in the composed container (``composed_stack --record``,
:mod:`rdja_control.composed.recorder`), or by ``rdja-bag record`` as one more process of a separate stack."""

from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path

from rdja_msgs_py.names import all_topics

__all__ = ["RECORDER", "Recording"]


@dataclass(frozen=True)
class Recording:
    """A bag the stack records: ``bag`` (a new rosbag2 directory), ``topics`` (default: every topic of the
    mechanism), ``params_from`` (default: the controller), ``on_request`` (composed only: recording
    starts when ``/rdja_bag_recorder/record`` is called)."""

    bag: Path
    topics: tuple[str, ...] = ()
    params_from: tuple[str, ...] = ()
    on_request: bool = False

    def container_args(self) -> list[str]:
        """The composed container's options for it."""
        args = ["--record", str(self.bag)]
        if self.topics:
            args += ["--record-topics", *self.topics]
        for node in self.params_from:
            args += ["--record-params-from", node]
        return args + (["--record-on-request"] if self.on_request else [])

    def recorder_command(self, mechanism: str) -> list[str]:
        """``rdja-bag record``'s command line for it (separate processes)."""
        cmd = [sys.executable, "-m", "rdja_control.tools.bag_cli", "record", "-o", str(self.bag),
               *(self.topics or all_topics(mechanism))]
        for node in self.params_from:
            cmd += ["--params-from", node]
        return cmd


#: The name of the recorder's process in a stack.
RECORDER = "rdja_bag_recorder"
