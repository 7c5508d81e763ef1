"""The simulated drives on the bus: the frames addressed to them, their answers, the SYNC that samples the plant.

Each frame goes to the emulated drive it is addressed to (:func:`~rdja_drivers.sim.emulators.make_drive`; NMT
0x000 and heartbeats to all); a SYNC
makes every drive latch its set-points and sample the plant's shaft angles and speeds (through the encoders'
noise, if the plant has any: :mod:`rdja_drivers.sim.encoder_noise`), and the joint encoders a drive reads on
0x60E4. What the drives answer goes to ``send``.
"""

from __future__ import annotations

import math
from collections.abc import Callable

from rdja_drivers.hardware import ArmSimSpec, HardwareSpec
from rdja_drivers.sim.drive import HoldGains
from rdja_drivers.sim.emulators import make_drive
from rdja_drivers.sim.encoder_noise import EncoderNoise
from rdja_drivers.sim.plant import ArmPlant, RdjaPlant

__all__ = ["HOLD_BANDWIDTH", "HOLD_DAMPING", "DriveFrames", "rdja_hold_gains", "to_all"]

Frames = list[tuple[int, bytes]]

#: Bandwidth (Hz) and damping ratio of the simulated RDJ-DA drives' quick-stop position hold (assumption:
#: a servo drive's position loop; 40 Hz holds a few N m at the output within a few mrad).
HOLD_BANDWIDTH = 40.0
HOLD_DAMPING = 0.7


def to_all(can_id: int) -> bool:
    """A frame every drive hears: NMT, or a node's heartbeat (the drives' heartbeat consumers)."""
    return can_id == 0x000 or 0x700 < can_id < 0x780


def rdja_hold_gains(plant: RdjaPlant) -> list[HoldGains]:
    """Motor-shaft PID gains of each torque-mode drive's quick-stop hold, placed on the actuator inertia
    reflected to its motor (M_A,ii / N_i^2): kp = J w^2, kd = 2 zeta J w, ki = kp w / 10."""
    w = 2.0 * math.pi * HOLD_BANDWIDTH
    out = []
    for i, N in enumerate(plant.N):
        J = float(plant.model.M_A[i, i]) / float(N) ** 2
        kp = J * w * w
        out.append(HoldGains(kp=kp, ki=kp * w / 10.0, kd=2.0 * HOLD_DAMPING * J * w))
    return out


class DriveFrames:
    """The drives of one simulated hardware and what they do with the frames (see the module)."""

    def __init__(self, hw: HardwareSpec, sync_period: float, plant: RdjaPlant | ArmPlant,
                 send: Callable[[Frames], None], noise: EncoderNoise | None = None) -> None:
        encoders = {e.drive: e for e in hw.joint_encoders}
        servo = hw.sim if isinstance(hw.sim, ArmSimSpec) else None
        # (the hold is placed on the plant itself: a drive's loop is tuned on the joint it drives)
        holds = (rdja_hold_gains(plant) if isinstance(plant, RdjaPlant) else [None] * len(hw.drives))
        self.drives = [make_drive(hw, d, sync_period, encoders.get(d.name), servo, hold)
                       for d, hold in zip(hw.drives, holds, strict=True)]
        self.by_id = {d.id: d for d in self.drives}
        joints = list(hw.joint_names)
        self._joint_of = [joints.index(encoders[d.name].name) if d.name in encoders else -1 for d in hw.drives]
        self._joints_read = any(j >= 0 for j in self._joint_of)     # a drive reads a joint encoder
        self.plant = plant
        self.noise = noise
        self.send = send
        self.last_poll = -math.inf

    def receive(self, can_id: int, data: bytes, t: float) -> None:
        """A frame (not SYNC) at ``t`` s: the drive it is addressed to (NMT and heartbeats: every drive) answers."""
        if to_all(can_id):
            for d in self.drives:
                self.send(d.receive(can_id, data, t))
            return
        drive = self.by_id.get(can_id & 0x7F)
        if drive is not None:
            frames = drive.receive(can_id, data, t)
            if frames:                      # (a set-point has no answer)
                self.send(frames)

    def sync(self, t: float) -> Frames:
        """SYNC at ``t`` s: every drive latches its set-points and samples the plant; their TPDOs."""
        theta, omega = self.plant.shaft_state()
        if self.noise is not None:
            theta = self.noise.read(theta)
        out: Frames = []
        if self._joints_read:
            joints = self.plant.joint_angles()
            for d, j, th, om in zip(self.drives, self._joint_of, theta, omega, strict=True):
                out += d.sync(t, th, om, float(joints[j]) if j >= 0 else 0.0)
        else:
            for d, th, om in zip(self.drives, theta, omega, strict=True):
                out += d.sync(t, th, om, 0.0)
        return out

    def poll(self, t: float) -> None:
        """The drives' timers at ``t`` s (RPDO deadlines, event timers, heartbeats)."""
        self.last_poll = t
        for d in self.drives:
            frames = d.poll(t)
            if frames:
                self.send(frames)
