"""An emulated CiA 402 drive that answers real CAN frames (the simulated hardware's drives).

:class:`SimDrive` is the drive's CANopen layer (CiA 301) over its CiA 402 application
(:class:`~rdja_drivers.sim.device.Cia402Device`: state machine, motion, homing, encoder). It implements
what the master uses and refuses the rest the way a drive does (SDO aborts, EMCY):

* NMT (start, stop, enter pre-operational, reset node / communication with a boot-up frame);
* an expedited SDO server over exactly the entries of its EDS
  (:class:`~rdja_drivers.sim.od_server.ObjectDictionaryServer`; the profile's ``full`` or ``minimal``
  dictionary);
* the PDOs (:class:`~rdja_drivers.sim.pdo_engine.PdoEngine`: mapping by the CiA 301 rules, synchronous
  and event-driven transmission, RPDO deadline monitoring 0x14xx sub 5: when RPDOs stop arriving the
  drive faults, EMCY 0x8250, and removes torque by itself; a dead master does not leave a motor driving);
* heartbeats (:class:`~rdja_drivers.sim.heartbeat.Heartbeat`): its own at the producer time 0x1017, and
  the consumers of 0x1016, a missing heartbeat of which is a fault (EMCY 0x8130);
* EMCY on a fault (an injected one, an RPDO of the wrong length 0x8210, the RPDO deadline 0x8250, a
  heartbeat event 0x8130), unless its profile sends none (``emcy: false``), and the EMCY "error reset"
  when a fault reset clears it.

:meth:`SimDrive.pull_off_bus` takes the drive off the bus for a test of the master: it hears nothing and
sends nothing, while its own monitoring (RPDO deadline, heartbeat consumer) goes on and stops its motor.

The drive works at its motor shaft: angles in rad, torques in N m, times in s on the simulation's clock.
Frames come in through :meth:`SimDrive.receive` and go out as (COB-ID, data) pairs.
"""

from __future__ import annotations

from enum import Enum

from rdja_drivers.emcy import emcy_cob_id, encode_emcy
from rdja_drivers.frame import FrameError
from rdja_drivers.hardware import ArmSimSpec, DriveSpec, JointEncoderSpec
from rdja_drivers.nmt import (
    NMT_ENTER_PREOPERATIONAL,
    NMT_RESET_COMMUNICATION,
    NMT_RESET_NODE,
    NMT_START,
    NMT_STOP,
    decode_nmt,
)
from rdja_drivers.object_dictionary import OdObject
from rdja_drivers.pdo import SYNC_COB_ID
from rdja_drivers.sdo import sdo_rx_cob_id
from rdja_drivers.sim.device import DEVICE_TYPE, ERR_REG_COMMUNICATION
from rdja_drivers.sim.dictionary import drive_dictionary
from rdja_drivers.sim.emulated import EmulatedDrive
from rdja_drivers.sim.heartbeat import HEARTBEAT_EVENT, Heartbeat
from rdja_drivers.sim.motion import Gains, HoldGains
from rdja_drivers.sim.od_server import CanFrame, ObjectDictionaryServer
from rdja_drivers.sim.pdo_engine import PdoEngine, PdoParameters
from rdja_drivers.sim.profile import DriveProfile
from rdja_drivers.sim.state_machine import ERR_REG_GENERIC

__all__ = ["DEVICE_TYPE", "Gains", "HoldGains", "NmtState", "SimDrive"]

#: A TPDO mapping whose values one call gives (:meth:`Cia402Device.status_position_torque`).
_STATUS_POSITION_TORQUE = ("statusword", "position_actual", "torque_actual")
#: EMCY error codes: RPDO of the wrong length, RPDO deadline (CiA 301 emergency error codes).
EMCY_PDO_LENGTH = 0x8210
EMCY_RPDO_TIMEOUT = 0x8250


class NmtState(Enum):
    INITIALISING = 0x00
    STOPPED = 0x04
    OPERATIONAL = 0x05
    PRE_OPERATIONAL = 0x7F


class SimDrive(EmulatedDrive):
    """One emulated CiA 402 drive on the project's CANopen layer (see the module)."""

    def __init__(self, spec: DriveSpec, sync_period: float, encoder: JointEncoderSpec | None = None,
                 servo: ArmSimSpec | None = None, hold: Gains | None = None,
                 profile: DriveProfile | None = None) -> None:
        super().__init__(spec, sync_period, encoder, servo, hold, profile)
        device = self.device
        dictionary = drive_dictionary(self.profile.eds)
        self.heartbeat = Heartbeat(self.id, dictionary.consumers())
        self.pdo = PdoEngine(self.id, dictionary, encoder is not None, device.values,
                             {_STATUS_POSITION_TORQUE: device.status_position_torque},
                             self._controlword, device.motion.apply_target)
        self.od = ObjectDictionaryServer(self.id, dictionary, encoder is not None, device.values,
                                         self._write_object, self.pdo, self.heartbeat)
        self._sdo_rx = sdo_rx_cob_id(self.id)
        self._reset_communication()
        self.nmt = NmtState.PRE_OPERATIONAL

    def _reset_communication(self) -> None:
        self.pdo.reset()
        self.heartbeat.reset()
        self.device.cycle_period_us = round(self.sync_period * 1e6)

    # --------------------------------------------------------------------------------- frames in

    def receive(self, can_id: int, data: bytes, t: float) -> list[CanFrame]:
        if not self.on_bus:
            return []
        if can_id == 0x000:
            return self._nmt(data, t)
        if can_id == SYNC_COB_ID:
            return []  # SYNC is handled by :meth:`sync` with the plant's sample
        if can_id == self._sdo_rx:
            if self.nmt in (NmtState.PRE_OPERATIONAL, NmtState.OPERATIONAL):
                return self.od.request(data, t)
            return []
        if 0x700 < can_id < 0x780:                 # another node's heartbeat (or boot-up)
            self.heartbeat.receive(can_id, t)
            return []
        if self.nmt is NmtState.OPERATIONAL:
            pdo = self.pdo.by_cob.get(can_id)
            if pdo is not None:
                return self._rpdo(pdo, data, t)
        return []

    def latches(self, can_id: int, data: bytes) -> bool:
        return self.nmt is NmtState.OPERATIONAL and self.on_bus and self.pdo.latches(can_id, data)

    def _nmt(self, data: bytes, t: float) -> list[CanFrame]:
        try:
            cmd, node = decode_nmt(data)
        except FrameError:
            return []
        if node not in (0, self.id):
            return []
        before = self.nmt
        if cmd == NMT_START:
            self.nmt = NmtState.OPERATIONAL
        elif cmd == NMT_STOP:
            self.nmt = NmtState.STOPPED
        elif cmd == NMT_ENTER_PREOPERATIONAL:
            self.nmt = NmtState.PRE_OPERATIONAL
        elif cmd in (NMT_RESET_NODE, NMT_RESET_COMMUNICATION):
            self._reset_communication()
            if cmd == NMT_RESET_NODE:
                self.device.reset_application()
            self.nmt = NmtState.PRE_OPERATIONAL
            return [(0x700 + self.id, b"\x00")]
        if before is NmtState.OPERATIONAL and self.nmt is not NmtState.OPERATIONAL:
            # Leaving operational: no more set-points can come, so the power stage goes off.
            self.device.power_off()
        if self.nmt is NmtState.OPERATIONAL and before is not NmtState.OPERATIONAL:
            self.pdo.restart_monitoring()
        return []

    def _rpdo(self, pdo: PdoParameters, data: bytes, t: float) -> list[CanFrame]:
        out = self.pdo.receive(pdo, data, t)
        if out is None:
            return self._emcy(EMCY_PDO_LENGTH, ERR_REG_COMMUNICATION)
        return out

    def _controlword(self, cw: int, t: float) -> list[CanFrame]:
        cleared = self.device.controlword(cw)
        out = [(emcy_cob_id(self.id), encode_emcy(0x0000, 0))] if cleared and self.profile.emcy else []
        return out + self._events(t)

    def _write_object(self, obj: OdObject, value: int, t: float) -> list[CanFrame]:
        """A write of a writable object by SDO: checks its range, applies it; the frames it sends."""
        if obj.name == "controlword":
            return self._controlword(value, t)
        self.device.write(obj.name, value)
        return []

    # ------------------------------------------------------------------------------- SYNC, time

    def sync(self, t: float, theta: float, omega: float, joint_theta: float = 0.0) -> list[CanFrame]:
        device = self.device
        device.sample(theta, omega, joint_theta)
        if self.nmt is not NmtState.OPERATIONAL or not self.on_bus:
            return []
        device.latch(self.pdo.pending)
        out = self.pdo.sync(t)
        if self.pdo.event_tpdos:
            out += self._events(t)
        return out

    def poll(self, t: float) -> list[CanFrame]:
        out = self.heartbeat.produce(t, self.nmt.value)
        for _node in self.heartbeat.expired(t):
            out += self.fault(HEARTBEAT_EVENT, ERR_REG_COMMUNICATION, t)
        if self.device.machine.advance(t):
            out += self._events(t)
        if self.nmt is NmtState.OPERATIONAL:
            for _ in range(self.pdo.overdue(t)):
                out += self.fault(EMCY_RPDO_TIMEOUT, ERR_REG_COMMUNICATION, t)
            if self.pdo.event_tpdos:
                out += self._events(t)
        return out if self.on_bus else []

    def shift_timers(self, gap: float) -> None:
        self.pdo.shift(gap)
        self.heartbeat.shift(gap)
        self.device.machine.shift(gap)

    def _events(self, t: float) -> list[CanFrame]:
        if self.nmt is not NmtState.OPERATIONAL:
            return []
        return self.pdo.events(t, self.device.statusword())

    # ------------------------------------------------------------------------------------ faults

    def _emcy(self, code: int, register: int) -> list[CanFrame]:
        if self.nmt is NmtState.STOPPED or not self.profile.emcy:
            return []
        return [(emcy_cob_id(self.id), encode_emcy(code, register | ERR_REG_GENERIC))]

    def fault(self, code: int, register: int, t: float) -> list[CanFrame]:
        """A fault the drive detected at ``t``: into Fault (or the fault reaction first), with its EMCY."""
        self.device.fault(code, register, t)
        return self._emcy(code, register) + self._events(t)
