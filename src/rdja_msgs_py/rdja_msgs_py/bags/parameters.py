"""Parameters recorded with a bag, in the ``custom_data`` of its ``metadata.yaml``.

rosbag2 metadata version >= 6; ``ros2 bag info`` and every rosbag2 reader ignore keys they do not know.
Each value is a JSON text:

* ``rdja.parameters``: ``{"/impedance_controller": {"Kd": 50.0, "zeta": 0.7, ...}, ...}``: every
  parameter of each node read at the start of the recording (fully qualified node names);
* ``rdja.parameter_changes``: ``[[t_ns, node, name, value], ...]``: the changes the nodes announced on
  ``/parameter_events`` while recording (receive time, ns);
* ``rdja.recorded_by``: the tool and the topics it was asked for.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from rdja_msgs_py.bags.reading import BagError

__all__ = ["CHANGES_KEY", "PARAMETERS_KEY", "RECORDER_KEY", "ParameterChange", "RecordedParameters",
           "decode_parameters", "encode_parameters"]

PARAMETERS_KEY = "rdja.parameters"
CHANGES_KEY = "rdja.parameter_changes"
RECORDER_KEY = "rdja.recorded_by"


@dataclass(frozen=True)
class ParameterChange:
    """A parameter a node changed while the bag was recorded."""

    t_ns: int      # receive time of the parameter event, ns
    node: str      # fully qualified node name
    name: str
    value: Any


@dataclass(frozen=True)
class RecordedParameters:
    """Parameters of the nodes read when the recording started, and their changes during it."""

    nodes: dict[str, dict[str, Any]] = field(default_factory=dict)
    changes: tuple[ParameterChange, ...] = ()

    def find(self, name: str, node: str | None = None) -> tuple[str, Any] | None:
        """(node, value) of a parameter: of ``node`` (its fully qualified or base name) if given, else of
        the first recorded node that has it; None if none has."""
        for fqn in sorted(self.nodes):
            if node is not None and node not in (fqn, fqn.rsplit("/", 1)[-1]):
                continue
            if name in self.nodes[fqn]:
                return fqn, self.nodes[fqn][name]
        return None

    def changed(self, node: str, name: str) -> list[ParameterChange]:
        """The recorded changes of one parameter of one node (fully qualified)."""
        return [c for c in self.changes if c.node == node and c.name == name]


def encode_parameters(nodes: Mapping[str, Mapping[str, Any]], changes: Sequence[ParameterChange] = (),
                      recorded_by: str | None = None) -> dict[str, str]:
    """The ``custom_data`` entries of recorded parameters (see the module docstring)."""
    out = {PARAMETERS_KEY: json.dumps({str(k): dict(v) for k, v in nodes.items()}, sort_keys=True),
           CHANGES_KEY: json.dumps([[c.t_ns, c.node, c.name, c.value] for c in changes])}
    if recorded_by is not None:
        out[RECORDER_KEY] = recorded_by
    return out


def decode_parameters(custom: Mapping[str, str] | None, source: str = "bag") -> RecordedParameters:
    """The parameters in a bag's ``custom_data`` (empty when it records none)."""
    if not custom or PARAMETERS_KEY not in custom:
        return RecordedParameters()
    try:
        nodes = json.loads(custom[PARAMETERS_KEY])
        raw_changes = json.loads(custom.get(CHANGES_KEY, "[]"))
        if not isinstance(nodes, dict) or not all(isinstance(v, dict) for v in nodes.values()):
            raise ValueError("expected a mapping of node names to parameter mappings")
        changes = tuple(ParameterChange(int(t), str(n), str(k), v) for t, n, k, v in raw_changes)
    except (ValueError, TypeError) as exc:
        raise BagError(f"{source}: the recorded parameters in metadata.yaml are malformed: {exc}") from None
    return RecordedParameters(nodes={str(k): dict(v) for k, v in nodes.items()}, changes=changes)
