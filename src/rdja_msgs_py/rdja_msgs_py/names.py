"""Topic, joint and frame names of the rdja topic contract (CONTRACT.md).

Topic names are relative: a node in the root namespace resolves ``rdja/actuator_states`` to
``/rdja/actuator_states``; ``--ros-args -r __ns:=/left`` moves a whole joint to ``/left/rdja/...``, and
every topic can be remapped on its own.
"""

from __future__ import annotations

from dataclasses import astuple, dataclass
from typing import Literal

__all__ = [
    "ARM",
    "ARM_ACTUATORS",
    "ARM_JOINTS",
    "BASE_FRAME",
    "CLOCK",
    "DIAGNOSTICS",
    "OUTPUT_FRAME",
    "RDJA",
    "RDJA_ACTUATORS",
    "RDJA_JOINTS",
    "Mechanism",
    "Topics",
    "all_topics",
    "qualified_node_name",
    "topics_for",
]

Mechanism = Literal["rdja", "arm"]

#: RDJ-DA actuator names on ``actuator_states`` / ``actuator_commands``.
RDJA_ACTUATORS: tuple[str, str] = ("actuator1", "actuator2")
#: RDJ-DA names on ``joint_states``: output q, q1 = J1 qA1, q2 = J2 qA2 and the spring (effort tau_A2k).
RDJA_JOINTS: tuple[str, str, str, str] = ("output", "q1", "q2", "spring")
#: 1m2b arm motor names (motor angles alpha1, phi12, epsilon12 as position).
ARM_ACTUATORS: tuple[str, str, str] = ("mono", "flexor", "extensor")
#: 1m2b arm joint names (measured theta).
ARM_JOINTS: tuple[str, str] = ("joint1", "joint2")

#: Frame of the RDJ-DA external wrench (torque about z of the output joint).
OUTPUT_FRAME = "output"
#: Frame of the arm's end-effector quantities (planar base frame).
BASE_FRAME = "base_link"

DIAGNOSTICS = "/diagnostics"
CLOCK = "/clock"


@dataclass(frozen=True)
class Topics:
    """Default topic names of one mechanism, relative to the node namespace."""

    actuator_states: str
    actuator_commands: str
    joint_states: str
    sim_external_wrench: str
    sim_ground_truth: str
    external_wrench: str = ""       # RDJ-DA: estimator -> controller
    reference: str = ""             # RDJ-DA: user -> controller
    end_effector_wrench: str = ""   # arm: estimator -> anyone
    equilibrium: str = ""           # arm: user -> controller


RDJA = Topics(
    actuator_states="rdja/actuator_states",
    actuator_commands="rdja/actuator_commands",
    joint_states="rdja/joint_states",
    sim_external_wrench="rdja/sim/external_wrench",
    sim_ground_truth="rdja/sim/ground_truth",
    external_wrench="rdja/external_wrench",
    reference="rdja/reference",
)

ARM = Topics(
    actuator_states="arm/actuator_states",
    actuator_commands="arm/actuator_commands",
    joint_states="arm/joint_states",
    sim_external_wrench="arm/sim/external_wrench",
    sim_ground_truth="arm/sim/ground_truth",
    end_effector_wrench="arm/end_effector_wrench",
    equilibrium="arm/equilibrium",
)


def topics_for(mechanism: str) -> Topics:
    """The default topics of ``rdja`` or ``arm``."""
    if mechanism == "rdja":
        return RDJA
    if mechanism == "arm":
        return ARM
    raise ValueError(f"unknown mechanism {mechanism!r}: expected 'rdja' or 'arm'")


def all_topics(mechanism: str) -> tuple[str, ...]:
    """Every topic of ``rdja`` or ``arm`` (relative names, in :class:`Topics` order)."""
    return tuple(t for t in astuple(topics_for(mechanism)) if t)


def qualified_node_name(namespace: str, node: str) -> str:
    """The fully qualified name of ``node`` (absolute, or relative to ``namespace``): ``/ns/name``."""
    if node.startswith("/"):
        return node
    ns = "/" + namespace.strip("/")
    return f"{ns.rstrip('/')}/{node}"
