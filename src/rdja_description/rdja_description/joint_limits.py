"""Joint limits of a URDF: the ``<limit lower upper velocity effort>`` of every revolute joint.

What ros2_control's joint_limits read from a robot description: position (rad), velocity (rad/s) and
effort (N m) limits per joint. A joint without a ``<limit>`` (fixed, continuous) is left out; a value that
is not a finite number, or a position range with lower > upper, is an error naming the joint.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

__all__ = ["JointLimit", "position_limits", "read_joint_limits"]


@dataclass(frozen=True)
class JointLimit:
    """The limits of one joint; None where the description gives none."""

    name: str
    lower: float | None      # rad
    upper: float | None      # rad
    velocity: float | None   # rad/s, |q'|
    effort: float | None     # N m, |tau|
    source: str = ""         # where the limits come from (a URDF path, a hardware file)


def _value(limit: ET.Element, key: str, where: str) -> float | None:
    text = limit.get(key)
    if text is None:
        return None
    try:
        value = float(text)
    except ValueError as exc:
        raise ValueError(f"{where}: {key}={text!r} is not a number") from exc
    if not math.isfinite(value):
        raise ValueError(f"{where}: {key} must be finite, got {value}")
    return value


def read_joint_limits(urdf: Path) -> dict[str, JointLimit]:
    """The limits of every revolute or prismatic joint of ``urdf`` that has a ``<limit>``, by joint name."""
    root = ET.parse(urdf).getroot()
    out: dict[str, JointLimit] = {}
    for joint in root.iter("joint"):
        name = joint.get("name", "")
        limit = joint.find("limit")
        if joint.get("type") not in ("revolute", "prismatic") or limit is None:
            continue
        where = f"{urdf.name}: joint {name!r}"
        lower, upper = _value(limit, "lower", where), _value(limit, "upper", where)
        velocity, effort = _value(limit, "velocity", where), _value(limit, "effort", where)
        if lower is not None and upper is not None and lower > upper:
            raise ValueError(f"{where}: lower {lower} > upper {upper}")
        for key, v in (("velocity", velocity), ("effort", effort)):
            if v is not None and v <= 0.0:
                raise ValueError(f"{where}: {key} must be > 0, got {v}")
        out[name] = JointLimit(name, lower, upper, velocity, effort, str(urdf))
    return out


def position_limits(urdf: Path, names: Sequence[str]) -> tuple[list[float], list[float]]:
    """(lower, upper) position limits (rad) of the joints ``names`` of ``urdf``, in that order; ValueError
    naming the first joint without both."""
    limits = read_joint_limits(urdf)
    lower, upper = [], []
    for name in names:
        lim = limits.get(name)
        if lim is None or lim.lower is None or lim.upper is None:
            raise ValueError(f"{urdf.name}: joint {name!r} has no lower and upper position limits")
        lower.append(lim.lower)
        upper.append(lim.upper)
    return lower, upper
