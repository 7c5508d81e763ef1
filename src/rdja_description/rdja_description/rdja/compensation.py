"""The ``compensation`` section of a parameter set: which of the joint's identified non-ideal effects the
estimator and the controller take into account.

A calibrated parameter set (``rdja-calibrate fit --write``) carries the identified friction and torque gains in
its ``nonideal`` section (the plant file's format, :mod:`rdja_description.rdja.plant_file`) and turns their use
on here::

    compensation:
      torque_gain: true            # applied = g x reported motor torque: the estimator scales the efforts, the
                                   # controller divides its command by g
      friction: true               # the estimator subtracts the friction torque, the controller adds it
      smoothing: [0.5, 0.5, 0.005] # rad/s at the motor shafts and the output (optional, these defaults)

Each key is optional and off when absent; a set without the section (``nagai2011``, a plant file such as
``realistic``) compensates nothing. ``smoothing`` is the speed of each friction coordinate below which the dry
friction (Coulomb, Stribeck) is compensated in proportion, F(v) min(1, |v| / v_eps): at rest a dry contact
holds any torque up to its breakaway in either direction, and a full-size compensation there would push the
joint the way the velocity estimate's noise points. ROS-free.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from rdja_description.config_reader import ParameterError, YamlReader, read_yaml
from rdja_description.params import RdjaParams, config_path, load_rdja
from rdja_description.rdja.plant_file import Friction, NonIdeal, read_nonideal

__all__ = ["DEFAULT_SMOOTHING", "Compensation", "load_compensation", "read_compensation"]

#: Default speeds below which dry friction is compensated in proportion: rad/s at the motor shafts (0.5 rad/s
#: is about one step a 1 ms SYNC period of a 16384-count encoder) and at the output (its speed of one step of
#: actuator 2's encoder through J2, the coarser of the two).
DEFAULT_SMOOTHING = (0.5, 0.5, 0.005)


@dataclass(frozen=True)
class Compensation:
    """What to compensate: the torque gains (applied / reported, 1 when off), the friction of motor 1, motor 2
    (at their shafts) and the output (none when off), and the smoothing speeds (rad/s, same coordinates)."""

    torque_gain: tuple[float, float] = (1.0, 1.0)
    friction: tuple[Friction, Friction, Friction] = (Friction(), Friction(), Friction())
    smoothing: tuple[float, float, float] = DEFAULT_SMOOTHING
    source: str = ""

    @property
    def active(self) -> bool:
        """Whether anything is compensated."""
        return self.torque_gain != (1.0, 1.0) or any(f != Friction() for f in self.friction)

    def describe(self) -> str:
        """One line for a log: what is compensated."""
        if not self.active:
            return "none"
        parts = []
        if self.torque_gain != (1.0, 1.0):
            parts.append(f"torque gains {self.torque_gain[0]:.5g}, {self.torque_gain[1]:.5g}")
        for name, f in zip(("motor1", "motor2", "output"), self.friction, strict=True):
            if f != Friction():
                parts.append(f"{name} friction F_C {f.coulomb:.4g}, F_S {f.static:.4g} N m, "
                             f"b {f.viscous:.3g} N m s/rad")
        return "; ".join(parts)


def read_compensation(data: Mapping[str, Any], source: str, params: RdjaParams) -> Compensation:
    """The compensation a parameter set's YAML ``data`` asks for (see the module); ParameterError naming the file
    and the field for a value that does not fit, or for a compensation without the ``nonideal`` values."""
    section = data.get("compensation")
    if section is None:
        return Compensation(source=source)
    if not isinstance(section, Mapping):
        raise ParameterError(f"{source}: compensation: must be a mapping of torque_gain, friction, smoothing, "
                             f"got {section!r}")
    r = YamlReader(section, f"{source}: compensation")
    flags = {}
    for key in ("torque_gain", "friction"):
        raw = section.get(key, False)
        if not isinstance(raw, bool):
            raise r.fail(key, f"must be true or false, got {raw!r}")
        flags[key] = raw
        if key in section:
            r.raw(key)
    smoothing = DEFAULT_SMOOTHING
    if "smoothing" in section:
        raw = r.raw("smoothing")
        if not (isinstance(raw, list) and len(raw) == 3
                and all(isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x) and x > 0.0
                        for x in raw)):
            raise r.fail("smoothing", f"must be three speeds > 0 (rad/s: motor 1, motor 2, output), got {raw!r}")
        smoothing = (float(raw[0]), float(raw[1]), float(raw[2]))
    r.reject_unknown_keys()
    nonideal: NonIdeal = read_nonideal(data.get("nonideal"), source, params)
    if (flags["torque_gain"] or flags["friction"]) and "nonideal" not in data:
        raise ParameterError(f"{source}: compensation: asks for the identified effects, but the file has no nonideal "
                             "section with them (rdja-calibrate fit --write writes both)")
    return Compensation(torque_gain=nonideal.torque_gain if flags["torque_gain"] else (1.0, 1.0),
                        friction=(*nonideal.motor_friction, nonideal.output_friction) if flags["friction"]
                        else (Friction(), Friction(), Friction()),
                        smoothing=smoothing, source=source)


def load_compensation(name: str) -> Compensation:
    """The compensation of a parameter set (preset name or YAML path); ParameterError as :func:`read_compensation`."""
    path = config_path(name)
    return read_compensation(read_yaml(path), str(path), load_rdja(str(path)))
