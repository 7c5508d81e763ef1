"""Plant files: the simulated RDJ-DA's own truth, a parameter set plus a section of non-ideal effects.

A plant file has the format of a parameter set (``config/nagai2011.yaml``: design, motor, springs, a bench
URDF of its own) and an optional ``nonideal`` section, every entry off when absent::

    nonideal:
      friction:              # Stribeck friction (below); each entry and each key optional, zero when absent
        motor1: {coulomb: 0.005, static: 0.007, stribeck_velocity: 5.0, viscous: 1.5e-6}   # at the motor shaft
        motor2: {coulomb: 0.005}                                                           # N m, N m s/rad
        output: {coulomb: 0.1, viscous: 0.005}                                             # at the output
      torque_gain: [1.03, 0.97]    # applied / commanded motor torque (the torque constants' error)
      encoder_noise: [0.5, 0.5]    # counts RMS of each motor encoder, Gaussian, beyond the quantisation
      seed: 2011                   # of the encoder noise (the same seed, the same noise)

Friction opposes the motion of its coordinate (a motor shaft, or the output q = J q_A, eq. 3) with

    F(v) = F_C + (F_S - F_C) exp(-(v / v_S)^2) + b |v|        (Stribeck curve, viscous b)

while it slips; at rest it holds any torque up to the breakaway F_S (``static``, at least ``coulomb``;
absent: F_C, plain Coulomb). ``stribeck_velocity`` v_S (rad/s of the same coordinate) is needed where
F_S > F_C. Each effect is a parameter a calibration can identify: F_C and b from the torque a constant
speed needs, F_S from the breakaway, the gains from the acceleration a known torque gives (eq. 40-41), the
noise from the encoder's spread at rest. Values the file gives beyond what a real joint shows (a gain off
by more than half, friction above the motor's torque) are refused. ROS-free.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from rdja_description.config_reader import ParameterError, YamlReader, find_config, read_yaml
from rdja_description.params import RdjaParams, load_rdja

__all__ = ["FRICTION_POINTS", "Friction", "NonIdeal", "PlantFile", "load_plant", "plant_path", "read_nonideal"]

#: Where friction acts: the two motor shafts and the output joint.
FRICTION_POINTS = ("motor1", "motor2", "output")
#: The torque constants' error a plant file may give: applied / commanded torque within this of 1.
TORQUE_GAIN_RANGE = (0.5, 1.5)
#: The most encoder noise a plant file may give, counts RMS (beyond it the encoder is broken, not noisy).
ENCODER_NOISE_MAX = 100.0


@dataclass(frozen=True)
class Friction:
    """Friction at one coordinate: Coulomb F_C and breakaway F_S (N m), Stribeck velocity v_S (rad/s),
    viscous b (N m s/rad); all zero: none."""

    coulomb: float = 0.0
    static: float = 0.0
    stribeck_velocity: float = 0.0
    viscous: float = 0.0

    @property
    def dry(self) -> bool:
        """Whether it has dry (Coulomb or breakaway) friction, which makes the torque depend on the state."""
        return self.static > 0.0

    def dry_torque(self, v: float) -> float:
        """|F_C + (F_S - F_C) exp(-(v / v_S)^2)|, N m: the most the dry part opposes at speed ``v`` rad/s (F_S at
        rest: the breakaway)."""
        if self.static <= self.coulomb or self.stribeck_velocity <= 0.0:
            return self.coulomb
        x = v / self.stribeck_velocity
        return self.coulomb + (self.static - self.coulomb) * math.exp(-x * x)

    def scaled(self, ratio: float) -> Friction:
        """The same friction seen through a gear of ``ratio`` (torques x ratio, speeds / ratio, b x ratio²)."""
        return Friction(self.coulomb * ratio, self.static * ratio, self.stribeck_velocity / ratio,
                        self.viscous * ratio * ratio)


@dataclass(frozen=True)
class NonIdeal:
    """The non-ideal effects of a simulated plant (each off by default)."""

    motor_friction: tuple[Friction, Friction] = (Friction(), Friction())   # at the motor shafts
    output_friction: Friction = field(default_factory=Friction)            # at the output joint
    torque_gain: tuple[float, float] = (1.0, 1.0)        # applied / commanded motor torque
    encoder_noise: tuple[float, float] = (0.0, 0.0)      # counts RMS of each motor encoder
    seed: int = 0

    @property
    def ideal(self) -> bool:
        """Whether every effect is off (the plant is its parameter set's eq. 40-41)."""
        return self == NonIdeal()

    @property
    def dry_friction(self) -> bool:
        """Whether any coordinate has dry friction."""
        return any(f.dry for f in (*self.motor_friction, self.output_friction))

    def describe(self) -> str:
        """One line for a report: the effects that are on."""
        parts = []
        for name, f in zip(FRICTION_POINTS, (*self.motor_friction, self.output_friction), strict=True):
            if f != Friction():
                parts.append(f"{name} friction F_C {f.coulomb:g} N m, F_S {f.static:g} N m, b {f.viscous:g} N m s/rad")
        if self.torque_gain != (1.0, 1.0):
            parts.append(f"torque gains {self.torque_gain[0]:g}, {self.torque_gain[1]:g}")
        if any(self.encoder_noise):
            parts.append(f"encoder noise {self.encoder_noise[0]:g}, {self.encoder_noise[1]:g} counts RMS "
                         f"(seed {self.seed})")
        return "; ".join(parts) if parts else "none"


@dataclass(frozen=True)
class PlantFile:
    """A simulated plant's own mechanism (a parameter set) and its non-ideal effects."""

    params: RdjaParams
    nonideal: NonIdeal
    source: str

    @property
    def name(self) -> str:
        return self.params.name


def _given(r: YamlReader, key: str) -> bool:
    """Whether the file has ``key`` (dotted), without counting it as read (YamlReader.has would, and then the
    keys below a mapping it was asked about would not be checked)."""
    node: Any = r.data
    for part in key.split("."):
        if not isinstance(node, Mapping) or part not in node:
            return False
        node = node[part]
    return True


def _friction(r: YamlReader, key: str, limit: float) -> Friction:
    """One ``friction.<point>`` entry; ``limit`` N m: the most its torques may be."""
    if not _given(r, key):
        return Friction()
    raw = r.raw(key, whole=False)
    if not isinstance(raw, Mapping):
        raise r.fail(key, f"must map coulomb, static, stribeck_velocity, viscous to numbers, got {raw!r}")
    coulomb = r.number(f"{key}.coulomb", low=0.0, high=limit) if _given(r, f"{key}.coulomb") else 0.0
    static = r.number(f"{key}.static", low=0.0, high=limit) if _given(r, f"{key}.static") else coulomb
    if static < coulomb:
        raise r.fail(f"{key}.static", f"the breakaway {static:g} N m must be at least the Coulomb friction "
                     f"{coulomb:g} N m")
    given_v = _given(r, f"{key}.stribeck_velocity")
    v_s = r.number(f"{key}.stribeck_velocity", low=0.0, strict=True) if given_v else 0.0
    if static > coulomb and v_s <= 0.0:
        raise r.fail(f"{key}.stribeck_velocity", "missing: a breakaway above the Coulomb friction needs the "
                     "Stribeck velocity (rad/s) over which it falls to it")
    viscous = r.number(f"{key}.viscous", low=0.0) if _given(r, f"{key}.viscous") else 0.0
    return Friction(coulomb, static, v_s, viscous)


def _pair(r: YamlReader, key: str, default: float, low: float, high: float, unit: str) -> tuple[float, float]:
    if not r.has(key):
        return (default, default)
    raw = r.raw(key)
    ok = (isinstance(raw, list) and len(raw) == 2
          and all(isinstance(x, int | float) and not isinstance(x, bool) for x in raw))
    if not ok:
        raise r.fail(key, f"must be two numbers (motor 1, motor 2){unit}, got {raw!r}")
    a, b = (float(x) for x in raw)
    for x in (a, b):
        if not (math.isfinite(x) and low <= x <= high):
            raise r.fail(key, f"each must be in [{low:g}, {high:g}]{unit}, got {raw!r}")
    return (a, b)


def read_nonideal(data: Mapping[str, Any] | None, source: str, params: RdjaParams) -> NonIdeal:
    """The ``nonideal`` section of a plant file (None: absent, every effect off); ParameterError naming the file
    and the field for a value that does not fit (friction beyond the motor's torque, an unknown key, ...)."""
    if data is None:
        return NonIdeal()
    if not isinstance(data, Mapping):
        raise ParameterError(f"{source}: nonideal: must be a mapping, got {data!r}")
    r = YamlReader(data, f"{source}: nonideal")
    if _given(r, "friction"):
        raw = r.raw("friction", whole=False)
        if not isinstance(raw, Mapping):
            raise r.fail("friction", f"must map {', '.join(FRICTION_POINTS)} to their friction, got {raw!r}")
    # Friction beyond what the motor (or actuator 1, at the output: N1 tau_max / J1) can move is a blocked joint.
    friction = [_friction(r, f"friction.{name}", m.tau_max)
                for name, m in zip(FRICTION_POINTS[:2], (params.motor1, params.motor2), strict=True)]
    output = _friction(r, "friction.output", params.N1 * params.motor1.tau_max / (params.beta * (1.0 - params.alpha)))
    gain = _pair(r, "torque_gain", 1.0, *TORQUE_GAIN_RANGE, "")
    noise = _pair(r, "encoder_noise", 0.0, 0.0, ENCODER_NOISE_MAX, " counts RMS")
    seed = r.integer("seed", low=0) if _given(r, "seed") else 0
    r.reject_unknown_keys()
    return NonIdeal(motor_friction=(friction[0], friction[1]), output_friction=output, torque_gain=gain,
                    encoder_noise=noise, seed=seed)


def plant_path(name: str) -> Path:
    """Path of a plant file: a preset name of rdja_description (``realistic``, ``nagai2011``) or a YAML path."""
    return find_config("rdja_description", name, "plant")


def load_plant(name: str) -> PlantFile:
    """Load a plant file (preset name or YAML path): its parameter set and its ``nonideal`` section.

    Raises :class:`ParameterError` naming the file and the field of the first value that does not fit."""
    path = plant_path(name)
    params = load_rdja(str(path))
    data = read_yaml(path)
    return PlantFile(params=params, nonideal=read_nonideal(data.get("nonideal"), str(path), params), source=str(path))
