"""Test support: a simulated arm whose drives run cyclic synchronous position without a master.

The ROS-free arm rigs (``tests/rdja_arm_loop.py``, ``src/rdja_drivers/test/test_arm_links.py``) step the
plant and drive emulators of a hardware file one SYNC at a time and write the drives' set-points
themselves, so the drives start operational and operation enabled in CSP instead of being brought up.
"""

from __future__ import annotations

from rdja_drivers.cia402 import DriveState
from rdja_drivers.hardware import MODES, HardwareSpec
from rdja_drivers.sim.drive import NmtState, SimDrive
from rdja_drivers.sim.plant import ArmPlant
from rdja_drivers.sim.simulated_hardware import SimulatedHardware

__all__ = ["arm_in_csp"]


def arm_in_csp(hw: HardwareSpec, name: str, period: float) -> tuple[SimulatedHardware, ArmPlant]:
    """The lockstep simulated hardware of arm ``hw`` (SYNC ``period`` s), its drives operational and operation
    enabled in CSP; with its arm plant."""
    sim = SimulatedHardware(hw, name, period, lockstep=True)
    for d in sim.drives:
        assert isinstance(d, SimDrive)
        d.nmt, d.state, d.mode = NmtState.OPERATIONAL, DriveState.OPERATION_ENABLED, MODES["csp"]
    plant = sim.plant
    assert isinstance(plant, ArmPlant)
    return sim, plant
