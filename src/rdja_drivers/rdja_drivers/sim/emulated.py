"""What a host (the simulated hardware, a test bus) uses of an emulated drive, whichever its CANopen layer.

:class:`EmulatedDrive` is the base of both kinds: :class:`~rdja_drivers.sim.drive.SimDrive` (the
project's CANopen layer) and :class:`~rdja_drivers.sim.canopen_drive.CanopenDrive` (``canopen``'s
LocalNode). It holds the drive's CiA 402 application (:class:`~rdja_drivers.sim.device.Cia402Device`)
and shows its state to the host; the subclass handles the frames: ``receive`` (one frame), ``sync`` (the
SYNC with the shaft's sample), ``poll`` (timers), ``inject_fault``.
"""

from __future__ import annotations

from abc import ABC, abstractmethod

from rdja_drivers.cia402 import DriveState
from rdja_drivers.hardware import ArmSimSpec, DriveSpec, JointEncoderSpec
from rdja_drivers.sim.device import ERR_REG_CURRENT, Cia402Device
from rdja_drivers.sim.motion import Gains
from rdja_drivers.sim.od_server import CanFrame
from rdja_drivers.sim.profile import DriveProfile

__all__ = ["EmulatedDrive"]


class EmulatedDrive(ABC):
    """One emulated CiA 402 drive (motor shaft side) on node ``spec.node_id``, with the vendor choices of
    ``profile`` (:mod:`rdja_drivers.sim.profile`; the default: the project's drive)."""

    def __init__(self, spec: DriveSpec, sync_period: float, encoder: JointEncoderSpec | None = None,
                 servo: ArmSimSpec | None = None, hold: Gains | None = None,
                 profile: DriveProfile | None = None) -> None:
        self.spec = spec
        self.id = spec.node_id
        self.profile = profile if profile is not None else DriveProfile()
        self.sync_period = sync_period
        self.device = device = Cia402Device(spec, self.profile, sync_period, encoder, servo, hold)
        #: The shaft torque for the next step (:meth:`DriveMotion.motor_torque`) and whether it is held.
        self.motor_torque = device.motion.motor_torque
        self.held_torque = device.motion.held_torque
        self.on_bus = True

    # ------------------------------------------------------------------------ frames (subclass)

    @abstractmethod
    def receive(self, can_id: int, data: bytes, t: float) -> list[CanFrame]:
        """Handle one frame addressed to this drive or to all at ``t``; the frames it answers with."""

    @abstractmethod
    def latches(self, can_id: int, data: bytes) -> bool:
        """Whether this frame only queues set-points for the next SYNC (a well-formed synchronous RPDO
        without the controlword): nothing acts on its receipt."""

    @abstractmethod
    def sync(self, t: float, theta: float, omega: float, joint_theta: float = 0.0) -> list[CanFrame]:
        """SYNC at time t with the shaft sampled at (theta, omega): latch set-points, sample, send TPDOs."""

    @abstractmethod
    def poll(self, t: float) -> list[CanFrame]:
        """The drive's timers at ``t`` (heartbeats, the fault reaction, RPDO deadlines, TPDO event timers)."""

    @abstractmethod
    def shift_timers(self, gap: float) -> None:
        """Move every timer on by ``gap`` s (the simulation skipped that much time)."""

    @abstractmethod
    def fault(self, code: int, register: int, t: float) -> list[CanFrame]:
        """A fault the drive detected at ``t``: into Fault (or the fault reaction first), with its EMCY."""

    def inject_fault(self, code: int, t: float) -> list[CanFrame]:
        """Raise a fault as the drive's own monitoring would (e.g. 0x2310 over-current)."""
        out = self.fault(code, ERR_REG_CURRENT if code & 0xF000 == 0x2000 else 0, t)
        return out if self.on_bus else []

    def pull_off_bus(self, off: bool = True) -> None:
        """Take the drive off the bus (``off``) or put it back: off it, it hears and sends nothing, while its
        own monitoring (RPDO deadline, heartbeat consumer) goes on and stops its motor."""
        self.on_bus = not off

    # ------------------------------------------------------------------------- the device's state

    @property
    def state(self) -> DriveState:
        return self.device.machine.state

    @state.setter
    def state(self, state: DriveState) -> None:        # (tests put a drive in a state directly)
        self.device.machine.state = state

    @property
    def mode(self) -> int:
        """0x6061, the mode of operation in effect."""
        return self.device.motion.mode

    @mode.setter
    def mode(self, mode: int) -> None:
        self.device.motion.mode = mode

    @property
    def target_torque(self) -> int:
        return self.device.motion.target_torque

    @target_torque.setter
    def target_torque(self, value: int) -> None:
        self.device.motion.target_torque = value

    @property
    def torque(self) -> float:
        """The applied shaft torque, N m."""
        return self.device.motion.torque

    @torque.setter
    def torque(self, value: float) -> None:            # (the plant's one-step path sets the held torque)
        self.device.motion.torque = value

    @property
    def theta(self) -> float:
        """The shaft angle sampled at the last SYNC, rad."""
        return self.device.encoder.theta

    @theta.setter
    def theta(self, value: float) -> None:
        self.device.encoder.theta = value

    @property
    def statusword(self) -> int:
        return self.device.statusword()

    @property
    def powered(self) -> bool:
        """Whether the motor produces torque (operation enabled, quick stop active, braking in a fault reaction)."""
        return self.device.machine.powered
