"""Stepping the plant under the drives' torques: the substeps, and the shortcuts that give the same state.

:meth:`PlantStepper.advance` integrates n substeps of h s, each under the torques the drives give at the
state then (their position loops, limits and saturation, :meth:`~rdja_drivers.sim.drive_torque.DriveTorque.
motor_torque`). Two shortcuts give what the substeps would: while every drive is off and the plant is at rest,
time passes without steps; while both RDJ-DA drives hold a torque that does not depend on the state
(:meth:`~rdja_drivers.sim.drive_torque.DriveTorque.held_torque`) and no stop or dry friction is in play, the
stretch is one exact ZOH step (:meth:`~rdja_drivers.sim.rdja_plant.RdjaPlant.step_held`).
"""

from __future__ import annotations

from collections.abc import Sequence

from rdja_drivers.sim.emulated import EmulatedDrive
from rdja_drivers.sim.plant import ArmPlant, RdjaPlant

__all__ = ["PlantStepper"]


class PlantStepper:
    """The plant and the drives whose torques step it."""

    def __init__(self, plant: RdjaPlant | ArmPlant, drives: Sequence[EmulatedDrive]) -> None:
        self.plant = plant
        self.drives = list(drives)

    def advance(self, n: int, h: float) -> None:
        """``n`` substeps of ``h`` s (see the module)."""
        plant = self.plant
        # (first: held torques need both drives powered, so the branch below would not have been taken)
        if n > 1 and isinstance(plant, RdjaPlant) and self.advance_held(plant, n * h):
            return
        held = [not d.powered for d in self.drives]
        if all(held) and plant.at_rest():
            plant.t += n * h                    # nothing can move: no torque, nothing out of balance
            return
        step, shaft_state = plant.step, plant.shaft_state
        torque = [d.motor_torque for d in self.drives]
        if len(torque) == 2:                    # the RDJ-DA: 10 substeps a SYNC, unrolled
            torque1, torque2 = torque
            for _ in range(n):
                (theta1, theta2), (omega1, omega2) = shaft_state()
                step(h, (torque1(theta1, omega1, h), torque2(theta2, omega2, h)), held)
            return
        if len(torque) == 3:                    # the arm: alike, 5 substeps a SYNC
            torque1, torque2, torque3 = torque
            for _ in range(n):
                (theta1, theta2, theta3), (omega1, omega2, omega3) = shaft_state()
                step(h, (torque1(theta1, omega1, h), torque2(theta2, omega2, h), torque3(theta3, omega3, h)), held)
            return
        for _ in range(n):
            theta, omega = shaft_state()
            step(h, [f(theta[i], omega[i], h) for i, f in enumerate(torque)], held)

    def advance_held(self, plant: RdjaPlant, dt: float) -> bool:
        """The RDJ-DA over ``dt`` in one exact step, if both drives hold a torque that does not depend on the
        state at its start and at its end (``EmulatedDrive.held_torque``) and the plant allows it
        (:meth:`RdjaPlant.step_held`): what the substeps would give, for a tenth of the work. False (nothing
        changed) if not."""
        d1, d2 = self.drives
        (theta1, theta2), (omega1, omega2) = plant.shaft_state()
        u1 = d1.held_torque(theta1, omega1)
        if u1 is None:
            return False
        u2 = d2.held_torque(theta2, omega2)
        if u2 is None:
            return False
        before = plant.saved()
        if not plant.step_held(dt, (u1, u2)):
            return False
        (theta1, theta2), (omega1, omega2) = plant.shaft_state()
        if d1.held_torque(theta1, omega1) != u1 or d2.held_torque(theta2, omega2) != u2:
            plant.restore(before)
            return False
        d1.torque, d2.torque = u1, u2
        return True
