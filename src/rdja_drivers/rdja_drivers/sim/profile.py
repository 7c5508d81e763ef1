"""Vendor profiles of the emulated drives: what CiA 301/402 leave to the vendor, chosen per drive.

A hardware file's ``sim.drives.<drive>`` entry picks, for the emulated drive of that name, the choices
real drives differ in (the defaults are the project's own drive, the behaviour before profiles existed):

* ``implementation``: ``emulator`` (:class:`~rdja_drivers.sim.drive.SimDrive`, the project's CANopen
  layer) or ``canopen`` (:class:`~rdja_drivers.sim.canopen_drive.CanopenDrive`, the python ``canopen``
  library's ``LocalNode`` as an independent CANopen responder);
* ``dictionary``: ``full`` (every optional entry: :data:`~rdja_drivers.eds.GENERIC_EDS`) or ``minimal``
  (:data:`MINIMAL_EDS`: PDO communication records end at sub-index 2, no 0x607D, 0x605A fixed at 6;
  in CiA 301 a PDO communication record needs only its COB-ID and transmission type: the inhibit
  time, the event timer, the SYNC start value are optional, and an RPDO has no inhibit time);
* ``fault``: ``direct`` (Fault at once) or ``reaction`` (Operation enabled -> Fault reaction active for
  ``fault_reaction_time`` s, the motor braked, -> Fault; the CiA 402 state machine's transitions 13 and 14);
  ``emcy``: whether the drive sends an EMCY at all (CiA 402 does not oblige one: 0x603F still holds the
  error code);
* ``quick_stop``: ``hold`` (quick stop active holds the position with the drive's own loop) or
  ``zero_torque`` (after the stop ramp, quick stop active applies zero torque: option code 6 of 0x605A
  says only "slow down on the quick stop ramp and stay in quick stop active");
* ``refused_modes``: modes (``cst``, ``csp``, ``homing``) the drive acknowledges a 0x6060 write of but
  does not switch to: 0x6061 keeps the old mode (CiA 402: 0x6061 shows the mode in effect);
* ``encoder``: ``absolute`` (the counts' zero known at power-up: the hardware file's ``zero_offset``) or
  ``incremental`` (the counts at power-up off by a random amount in [-``encoder_offset``,
  ``encoder_offset``], drawn from ``encoder_seed`` when given); ``index_pulse``: the shaft angle (rad,
  within one revolution) of the encoder's index mark, which the index-pulse homing methods find.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

from rdja_description.config_reader import YamlReader

__all__ = ["MINIMAL_EDS", "MODE_NAMES", "DriveProfile", "read_profiles"]

#: The EDS of the minimal drive shipped in ``config/`` (the ``minimal`` dictionary).
MINIMAL_EDS = "cia402_minimal.eds"
_FULL_EDS = "cia402_generic.eds"           # (rdja_drivers.eds.GENERIC_EDS: this module imports no driver code)

#: The modes of operation an emulated drive runs (0x6060 codes), by the names a hardware file uses.
MODE_NAMES: dict[str, int] = {"csp": 8, "cst": 10, "homing": 6}

_CHOICES = {
    "implementation": ("emulator", "canopen"),
    "dictionary": ("full", "minimal"),
    "fault": ("direct", "reaction"),
    "quick_stop": ("hold", "zero_torque"),
    "encoder": ("absolute", "incremental"),
}


@dataclass(frozen=True)
class DriveProfile:
    """The vendor's choices of one emulated drive (see the module); the defaults are the project's drive."""

    implementation: Literal["emulator", "canopen"] = "emulator"
    dictionary: Literal["full", "minimal"] = "full"
    fault: Literal["direct", "reaction"] = "direct"
    fault_reaction_time: float = 0.02          # s in Fault reaction active
    emcy: bool = True
    quick_stop: Literal["hold", "zero_torque"] = "hold"
    refused_modes: tuple[int, ...] = ()        # 0x6060 codes acknowledged but not switched to
    encoder: Literal["absolute", "incremental"] = "absolute"
    encoder_offset: int = 100_000              # counts: bound of the incremental encoder's power-up offset
    encoder_seed: int | None = None            # of the power-up offset; None: a fresh one each start
    index_pulse: float = 0.0                   # rad at the motor shaft, in [0, 2 pi): the index mark

    @property
    def eds(self) -> str:
        """The EDS file (shipped in ``config/``) of the drive's object dictionary."""
        return MINIMAL_EDS if self.dictionary == "minimal" else _FULL_EDS


def _choice(r: YamlReader, key: str, name: str) -> str:
    return r.text(key, _CHOICES[name])


def _profile(r: YamlReader, k: str) -> DriveProfile:
    values: dict[str, object] = {}
    for name in _CHOICES:
        if r.has(f"{k}.{name}"):
            values[name] = _choice(r, f"{k}.{name}", name)
    if r.has(f"{k}.fault_reaction_time"):
        values["fault_reaction_time"] = r.number(f"{k}.fault_reaction_time", low=0.001, high=1.0)
    if r.has(f"{k}.emcy"):
        emcy = r.raw(f"{k}.emcy")
        if not isinstance(emcy, bool):
            raise r.fail(f"{k}.emcy", f"must be true or false, got {emcy!r}")
        values["emcy"] = emcy
    if r.has(f"{k}.refused_modes"):
        raw = r.raw(f"{k}.refused_modes")
        if not isinstance(raw, list) or not all(isinstance(m, str) and m in MODE_NAMES for m in raw):
            raise r.fail(f"{k}.refused_modes", f"must be a list of modes of {', '.join(MODE_NAMES)}, got {raw!r}")
        values["refused_modes"] = tuple(MODE_NAMES[m] for m in raw)
    if r.has(f"{k}.encoder_offset"):
        values["encoder_offset"] = r.integer(f"{k}.encoder_offset", low=0)
    if r.has(f"{k}.encoder_seed"):
        values["encoder_seed"] = r.integer(f"{k}.encoder_seed", low=0)
    if r.has(f"{k}.index_pulse"):
        angle = r.number(f"{k}.index_pulse", low=0.0)
        if angle >= 2.0 * math.pi:
            raise r.fail(f"{k}.index_pulse", f"must be a shaft angle in [0, 2 pi) rad, got {angle:g}")
        values["index_pulse"] = angle
    return DriveProfile(**values)  # type: ignore[arg-type]  # each value checked against its field above


def read_profiles(r: YamlReader, drives: Sequence[str]) -> tuple[DriveProfile, ...]:
    """The profile of each of ``drives`` from the optional ``sim.drives`` mapping (absent: the default)."""
    sim = r.data.get("sim")
    if not isinstance(sim, dict) or "drives" not in sim:      # (r.has would count the whole section as read)
        return tuple(DriveProfile() for _ in drives)
    raw = r.raw("sim.drives", whole=False)
    if not isinstance(raw, dict) or not all(name in drives for name in raw):
        got = list(raw) if isinstance(raw, dict) else raw
        raise r.fail("sim.drives", f"must map drive names ({', '.join(drives)}) to their profiles, got {got!r}")
    out = []
    for name in drives:
        k = f"sim.drives.{name}"
        if name not in raw:
            out.append(DriveProfile())
            continue
        if not isinstance(raw[name], dict):
            raise r.fail(k, f"must be a mapping of profile options, got {raw[name]!r}")
        r.raw(k, whole=False)
        out.append(_profile(r, k))
    return tuple(out)
