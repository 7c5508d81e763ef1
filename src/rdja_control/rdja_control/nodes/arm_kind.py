"""Which arm a node serves: the 1m2b arm or the 4m arm, with their names, topics and structure.

The arm nodes (the estimator's arm part, the arm controllers) are written once; an :class:`ArmKind` is what
differs between the two arms of [1m2b] Fig. 1: the mechanism name (``arm``, ``arm4m``), the actuation
structure (:mod:`rdja_description.arm.structure`), the default parameter set, the topics (namespace ``arm``
or ``arm4m``, the same topics), the actuator names and the controller's node name (CONTRACT.md).
"""

from __future__ import annotations

from dataclasses import dataclass

from rdja_description.arm.structure import STRUCTURE_1M2B, STRUCTURE_4M, ArmStructure
from rdja_description.params import Structure
from rdja_msgs_py.names import ARM, ARM4M, ARM4M_ACTUATORS, ARM_ACTUATORS, Topics

__all__ = ["ARM_1M2B", "ARM_4M", "ArmKind", "arm_kind"]


@dataclass(frozen=True)
class ArmKind:
    """One arm of the paper as its nodes see it (see the module)."""

    mechanism: str
    structure: ArmStructure
    parameter_set: str
    topics: Topics
    actuators: tuple[str, ...]
    controller: str

    @property
    def label(self) -> Structure:
        """The structure's name, "1m2b" or "4m"."""
        return self.structure.name


ARM_1M2B = ArmKind("arm", STRUCTURE_1M2B, "salvucci2013", ARM, ARM_ACTUATORS, "arm_1m2b_controller")
ARM_4M = ArmKind("arm4m", STRUCTURE_4M, "salvucci2013_4m", ARM4M, ARM4M_ACTUATORS, "arm_4m_controller")


def arm_kind(mechanism: str) -> ArmKind:
    """The arm of mechanism ``arm`` or ``arm4m`` (ValueError otherwise)."""
    for kind in (ARM_1M2B, ARM_4M):
        if kind.mechanism == mechanism:
            return kind
    raise ValueError(f"mechanism: expected 'arm' or 'arm4m', got {mechanism!r}")
