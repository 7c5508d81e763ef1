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
    "ARM4M",
    "ARM4M_ACTUATORS",
    "ARM_ACTUATORS",
    "ARM_JOINTS",
    "BASE_FRAME",
    "CLOCK",
    "DIAGNOSTICS",
    "MECHANISMS",
    "OUTPUT_FRAME",
    "RDJA",
    "RDJA_ACTUATORS",
    "RDJA_JOINTS",
    "Mechanism",
    "Topics",
    "actuators_of",
    "all_topics",
    "qualified_node_name",
    "topics_for",
]

#: The mechanisms: the RDJ-DA joint, the 1m2b arm, the 4m arm (two antagonistic pairs, for comparison).
Mechanism = Literal["rdja", "arm", "arm4m"]
MECHANISMS: tuple[Mechanism, ...] = ("rdja", "arm", "arm4m")

#: RDJ-DA actuator names on ``actuator_states`` / ``actuator_commands``.
RDJA_ACTUATORS: tuple[str, str] = ("actuator1", "actuator2")
#: RDJ-DA names on ``joint_states``: output q, q1 = J1 qA1, q2 = J2 qA2 and the spring (effort tau_A2k).
RDJA_JOINTS: tuple[str, str, str, str] = ("output", "q1", "q2", "spring")
#: 1m2b arm motor names (motor angles alpha1, phi12, epsilon12 as position).
ARM_ACTUATORS: tuple[str, str, str] = ("mono", "flexor", "extensor")
#: 4m arm motor names (motor angles phi1, epsilon1, phi2, epsilon2 as position): a flexor and an extensor
#: on each joint.
ARM4M_ACTUATORS: tuple[str, str, str, str] = ("flexor1", "extensor1", "flexor2", "extensor2")
#: Arm joint names (measured theta), both structures.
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
    equilibrium_load: str = ""      # arm: user -> controller (the end-effector force the equilibrium holds)


RDJA = Topics(
    actuator_states="rdja/actuator_states",
    actuator_commands="rdja/actuator_commands",
    joint_states="rdja/joint_states",
    sim_external_wrench="rdja/sim/external_wrench",
    sim_ground_truth="rdja/sim/ground_truth",
    external_wrench="rdja/external_wrench",
    reference="rdja/reference",
)

def _arm_topics(ns: str) -> Topics:
    return Topics(
        actuator_states=f"{ns}/actuator_states",
        actuator_commands=f"{ns}/actuator_commands",
        joint_states=f"{ns}/joint_states",
        sim_external_wrench=f"{ns}/sim/external_wrench",
        sim_ground_truth=f"{ns}/sim/ground_truth",
        end_effector_wrench=f"{ns}/end_effector_wrench",
        equilibrium=f"{ns}/equilibrium",
        equilibrium_load=f"{ns}/equilibrium_load",
    )


#: The 1m2b arm's topics (namespace ``arm``).
ARM = _arm_topics("arm")
#: The 4m arm's topics (namespace ``arm4m``): the same topics as the 1m2b arm's.
ARM4M = _arm_topics("arm4m")
_TOPICS: dict[str, Topics] = {"rdja": RDJA, "arm": ARM, "arm4m": ARM4M}
_ACTUATORS: dict[str, tuple[str, ...]] = {"rdja": RDJA_ACTUATORS, "arm": ARM_ACTUATORS, "arm4m": ARM4M_ACTUATORS}


def topics_for(mechanism: str) -> Topics:
    """The default topics of ``rdja``, ``arm`` or ``arm4m``."""
    try:
        return _TOPICS[mechanism]
    except KeyError:
        raise ValueError(f"unknown mechanism {mechanism!r}: expected one of {', '.join(MECHANISMS)}") from None


def actuators_of(mechanism: str) -> tuple[str, ...]:
    """The actuator names of ``rdja``, ``arm`` or ``arm4m`` on actuator_states / actuator_commands."""
    topics_for(mechanism)
    return _ACTUATORS[mechanism]


def all_topics(mechanism: str) -> tuple[str, ...]:
    """Every topic of ``rdja``, ``arm`` or ``arm4m`` (relative names, in :class:`Topics` order)."""
    return tuple(t for t in astuple(topics_for(mechanism)) if t)


def qualified_node_name(namespace: str, node: str) -> str:
    """The fully qualified name of ``node`` (absolute, or relative to ``namespace``): ``/ns/name``."""
    if node.startswith("/"):
        return node
    ns = "/" + namespace.strip("/")
    return f"{ns.rstrip('/')}/{node}"
