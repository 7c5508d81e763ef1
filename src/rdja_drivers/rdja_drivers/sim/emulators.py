"""The emulated drive to build for a drive of a hardware file.

Both kinds are :class:`~rdja_drivers.sim.emulated.EmulatedDrive`: :class:`~rdja_drivers.sim.drive.SimDrive`
(the project's CANopen layer) and :class:`~rdja_drivers.sim.canopen_drive.CanopenDrive` (``canopen``'s
LocalNode); the drive's profile (``sim.drives.<drive>.implementation``) chooses.
"""

from __future__ import annotations

from rdja_drivers.hardware import ArmSimSpec, DriveSpec, HardwareSpec, JointEncoderSpec
from rdja_drivers.sim.canopen_drive import CanopenDrive
from rdja_drivers.sim.drive import SimDrive
from rdja_drivers.sim.emulated import EmulatedDrive
from rdja_drivers.sim.motion import Gains

__all__ = ["EmulatedDrive", "make_drive"]


def make_drive(hw: HardwareSpec, spec: DriveSpec, sync_period: float, encoder: JointEncoderSpec | None,
               servo: ArmSimSpec | None, hold: Gains | None) -> EmulatedDrive:
    """The emulated drive of ``spec`` with the profile the hardware file gives it."""
    profile = hw.profile(spec.name)
    kind = CanopenDrive if profile.implementation == "canopen" else SimDrive
    return kind(spec, sync_period, encoder, servo, hold, profile)
