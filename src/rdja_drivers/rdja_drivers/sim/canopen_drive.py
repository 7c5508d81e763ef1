"""A second, independent kind of emulated drive: the python ``canopen`` library's ``LocalNode`` as its
CANopen layer, the CiA 402 application (:class:`~rdja_drivers.sim.device.Cia402Device`) on top.

What the project's own layer (:class:`~rdja_drivers.sim.drive.SimDrive`) does by its code, this drive
leaves to ``canopen`` as it is written, so the master meets a CANopen responder it was not written
against: the SDO server (expedited and segmented transfers, access and length checks, the abort codes
``canopen`` sends, answering in every NMT state), the object dictionary and its stored values (from the
profile's EDS: ``full`` or ``minimal``), the NMT slave and the heartbeat producer (0x1017), the PDO
maps (read by ``canopen`` from the mapping and communication records the master wrote; ``canopen``
enforces none of CiA 301's remapping rules). The project adds what ``canopen`` leaves to the
application: when a PDO acts (NMT operational only; synchronous RPDOs latched on the next SYNC, TPDOs
sampled on SYNC or sent on a change of the statusword and every event timer), RPDO deadline monitoring
(0x14xx sub 5, EMCY 0x8250), a frame of the wrong length (EMCY 0x8210), the heartbeat consumer (0x1016,
EMCY 0x8130) and a boot-up with the resets of NMT reset node / communication.

It runs wherever :class:`SimDrive` runs: beside the plant in
:class:`~rdja_drivers.sim.simulated_hardware.SimulatedHardware` (a hardware file's
``sim.drives.<drive>.implementation: canopen``) or alone on a test bus
(:class:`~rdja_drivers.sim.test_bus.TestBus`): frames in by :meth:`CanopenDrive.receive`, out as
(COB-ID, data) pairs; its ``canopen`` network has no bus of its own (what it sends is collected), and
the heartbeat's period runs on the simulation's clock.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import canopen
from canopen.pdo.base import PdoMap
from canopen.sdo import SdoAbortedError

from rdja_drivers.eds import resolve_eds
from rdja_drivers.emcy import emcy_cob_id, encode_emcy
from rdja_drivers.hardware import ArmSimSpec, DriveSpec, JointEncoderSpec
from rdja_drivers.object_dictionary import object_at
from rdja_drivers.sdo import SDO_ABORT
from rdja_drivers.sim.device import ERR_REG_COMMUNICATION
from rdja_drivers.sim.dictionary import drive_dictionary, is_communication
from rdja_drivers.sim.drive import EMCY_PDO_LENGTH, EMCY_RPDO_TIMEOUT, NmtState
from rdja_drivers.sim.emulated import EmulatedDrive
from rdja_drivers.sim.heartbeat import HEARTBEAT_EVENT, Heartbeat
from rdja_drivers.sim.motion import Gains
from rdja_drivers.sim.od_server import CanFrame, SdoAbortError
from rdja_drivers.sim.profile import DriveProfile
from rdja_drivers.sim.state_machine import ERR_REG_GENERIC

__all__ = ["CanopenDrive"]

_NMT_RESET = (0x81, 0x82)                   # reset node, reset communication
_NMT_COMMANDS = (0x01, 0x02, 0x80, *_NMT_RESET)   # the ones CiA 301 defines (canopen knows more)
_NMT_STATES = {"INITIALISING": NmtState.INITIALISING, "STOPPED": NmtState.STOPPED,
               "OPERATIONAL": NmtState.OPERATIONAL, "PRE-OPERATIONAL": NmtState.PRE_OPERATIONAL}


class _Periodic:
    """What ``canopen`` gets for a periodic message (the heartbeat): sent by :meth:`due` on the sim's clock."""

    def __init__(self, can_id: int, data: Any, period: float) -> None:
        self.can_id = can_id
        self.data = bytes(data)
        self.period = period
        self.stopped = False
        self.last = -math.inf

    def stop(self) -> None:
        self.stopped = True

    def update(self, data: Any) -> None:
        self.data = bytes(data)

    def due(self, t: float) -> CanFrame | None:
        if self.stopped or t - self.last < self.period:
            return None
        self.last = t
        return self.can_id, self.data


class _FrameNetwork(canopen.Network):
    """A ``canopen`` network without a bus: what its node sends is collected for the host to send."""

    def __init__(self) -> None:
        super().__init__(bus=None)
        self.outbox: list[CanFrame] = []
        self.periodic: list[_Periodic] = []

    def send_message(self, can_id: int, data: Any, remote: bool = False) -> None:
        self.outbox.append((can_id, bytes(data)))

    def send_periodic(self, can_id: int, data: Any, period: float,  # type: ignore[override]  # (its own task)
                      remote: bool = False) -> _Periodic:
        task = _Periodic(can_id, data, period)
        self.periodic = [p for p in self.periodic if not p.stopped] + [task]
        return task

    def take(self) -> list[CanFrame]:
        out, self.outbox = self.outbox, []
        return out


class _Tpdo:
    """A TPDO map as the drive sends it: its variables' getters, SYNC counter, event timing."""

    def __init__(self, pdo: PdoMap, getters: list[tuple[Any, Callable[[], int]]]) -> None:
        self.pdo = pdo
        self.getters = getters
        self.statusword = any(v.index == 0x6041 for v, _ in getters)
        self.counter = 0
        self.last_tx = -math.inf
        self.last_status: int | None = None

    def send(self, t: float) -> None:
        for var, get in self.getters:
            var.raw = get()
        self.pdo.transmit()
        self.last_tx = t


def _type(pdo: PdoMap) -> int:
    """A PDO's transmission type (255 until canopen read it)."""
    return 255 if pdo.trans_type is None else pdo.trans_type


def _raw(var: Any) -> int:
    """A mapped variable's integer value."""
    return int(var.raw)


class CanopenDrive(EmulatedDrive):
    """One emulated CiA 402 drive on ``canopen``'s LocalNode (see the module)."""

    def __init__(self, spec: DriveSpec, sync_period: float, encoder: JointEncoderSpec | None = None,
                 servo: ArmSimSpec | None = None, hold: Gains | None = None,
                 profile: DriveProfile | None = None) -> None:
        super().__init__(spec, sync_period, encoder, servo, hold, profile)
        self.network = _FrameNetwork()
        self.node = node = canopen.LocalNode(self.id, str(resolve_eds(self.profile.eds)))
        self.network.add_node(node)
        assert node.rpdo.map is not None and node.tpdo.map is not None
        self._rpdo_maps, self._tpdo_maps = node.rpdo.map, node.tpdo.map
        node.add_read_callback(self._on_read)
        node.add_write_callback(self._on_write)
        self.network.subscribe(0, self._on_nmt)               # after canopen's own NMT slave
        self.heartbeat = Heartbeat(self.id, drive_dictionary(self.profile.eds).consumers())
        self.pending: dict[str, int] = {}
        self._tpdos: list[_Tpdo] = []
        self._rpdos: dict[int, tuple[PdoMap, int]] = {}        # COB-ID -> (map, deadline ms)
        self._rx: dict[int, tuple[float | None, bool]] = {}    # COB-ID -> (last frame, timed out)
        self._after: list[CanFrame] = []                      # frames a write set off, sent after its answer
        self._remap = False
        self._now = 0.0
        self._nmt_before = NmtState.PRE_OPERATIONAL
        for pdo in self._rpdo_maps.values():
            pdo.add_callback(self._on_rpdo)
        node.nmt.send_command(0x80)                           # power-up: pre-operational (no boot-up frame yet)
        self._load_pdos()
        self.network.take()

    @property
    def nmt(self) -> NmtState:
        return _NMT_STATES[self.node.nmt.state]

    def receive(self, can_id: int, data: bytes, t: float) -> list[CanFrame]:
        """One frame from the bus at ``t`` through ``canopen``; the frames the drive answers with."""
        if not self.on_bus or can_id == 0x080:
            return []
        if 0x700 < can_id < 0x780:
            self.heartbeat.receive(can_id, t)
            return []
        if can_id == 0x000:
            if len(data) != 2 or data[0] not in _NMT_COMMANDS:
                return []
            self._nmt_before = self.nmt
        self._now = t
        self.network.notify(can_id, bytearray(data), t)
        if self._remap:
            self._load_pdos()
        out = self.network.take() + self._after
        self._after = []
        return out

    def latches(self, can_id: int, data: bytes) -> bool:
        """Whether this frame only queues set-points for the next SYNC (see :meth:`SimDrive.latches`)."""
        found = self._rpdos.get(can_id)
        if found is None or not self.on_bus or self.nmt is not NmtState.OPERATIONAL:
            return False
        pdo = found[0]
        return (_type(pdo) <= 240 and len(data) * 8 == pdo.length
                and not any(v.index == 0x6040 for v in pdo.map))

    def sync(self, t: float, theta: float, omega: float, joint_theta: float = 0.0) -> list[CanFrame]:
        """SYNC at ``t`` with the shaft sampled at (theta, omega): latch set-points, send TPDOs."""
        self.device.sample(theta, omega, joint_theta)
        if self.nmt is not NmtState.OPERATIONAL or not self.on_bus:
            return []
        self.device.latch(self.pending)
        for tpdo in self._tpdos:
            transmission = _type(tpdo.pdo)
            if 1 <= transmission <= 240:
                tpdo.counter += 1
                if tpdo.counter >= transmission:
                    tpdo.counter = 0
                    tpdo.send(t)
        self._events(t)
        return self.network.take()

    def poll(self, t: float) -> list[CanFrame]:
        """Timers: the heartbeat, the fault reaction, RPDO deadlines, TPDO event timers."""
        out = [f for f in (p.due(t) for p in self.network.periodic) if f is not None]
        for _node in self.heartbeat.expired(t):
            out += self.fault(HEARTBEAT_EVENT, ERR_REG_COMMUNICATION, t)
        if self.device.machine.advance(t):
            self._events(t)
        if self.nmt is NmtState.OPERATIONAL:
            for cob, (_pdo, deadline) in self._rpdos.items():
                last, timed_out = self._rx.get(cob, (None, False))
                if deadline and last is not None and not timed_out and t - last > deadline * 1e-3:
                    self._rx[cob] = (last, True)
                    out += self.fault(EMCY_RPDO_TIMEOUT, ERR_REG_COMMUNICATION, t)
            self._events(t)
        out += self.network.take()
        return out if self.on_bus else []

    def shift_timers(self, gap: float) -> None:
        """Move every timer on by ``gap`` s (the simulation skipped that much time)."""
        for p in self.network.periodic:
            p.last += gap
        for tpdo in self._tpdos:
            tpdo.last_tx += gap
        self._rx = {cob: (None if last is None else last + gap, out) for cob, (last, out) in self._rx.items()}
        self.heartbeat.shift(gap)
        self.device.machine.shift(gap)


    # ------------------------------------------------------------------------- canopen's side

    def _on_read(self, index: int, subindex: int, od: Any) -> int | None:
        if is_communication(index):
            return None                                   # canopen's stored value
        obj = object_at(index, subindex)
        if obj is None:
            return None
        if obj.name == "additional_position" and self.device.joint_encoder is None:
            raise SdoAbortedError(SDO_ABORT["no_object"])
        getter = self.device.values.get(obj.name)
        return None if getter is None else getter()

    def _on_write(self, index: int, subindex: int, od: Any, data: bytes) -> None:
        if is_communication(index):
            if index == 0x1016 and subindex >= 1:
                try:
                    self.heartbeat.set_consumer(subindex, int.from_bytes(data, "little"))
                except SdoAbortError as exc:
                    raise SdoAbortedError(exc.code) from None
            self._remap = self._remap or index not in (0x1016, 0x1017)
            return
        obj = object_at(index, subindex)
        if obj is None:
            return
        value = int.from_bytes(data, "little", signed=obj.signed)
        if obj.name == "controlword":                     # what it sets off goes after the SDO answer
            held, self.network.outbox = self.network.outbox, []
            self._controlword(value)
            self._after += self.network.take()
            self.network.outbox = held
            return
        try:
            self.device.write(obj.name, value)
        except SdoAbortError as exc:
            raise SdoAbortedError(exc.code) from None

    def _on_nmt(self, can_id: int, data: bytearray, timestamp: float) -> None:
        """After canopen's NMT slave took the command: what it leaves to the application."""
        if len(data) != 2 or data[1] not in (0, self.id):
            return
        state, before = self.nmt, self._nmt_before
        if data[0] in _NMT_RESET:
            keep = [i for i in self.node.data_store if not (0x1000 <= i <= 0x1FFF)] if data[0] == 0x82 else []
            self.node.data_store = {i: self.node.data_store[i] for i in keep}
            if data[0] == 0x81:
                self.device.reset_application()
                self.pending.clear()
            self.device.cycle_period_us = round(self.sync_period * 1e6)     # 0x1006, a communication object
            self.heartbeat.reset()
            self.node.nmt.stop_heartbeat()
            self.node.nmt.send_command(0x81)              # boot-up frame
            self.node.nmt.send_command(0x80)              # -> pre-operational
            self._remap = True
        elif before is NmtState.OPERATIONAL and state is not NmtState.OPERATIONAL:
            self.device.power_off()                       # no more set-points can come
        elif state is NmtState.OPERATIONAL and before is not NmtState.OPERATIONAL:
            self._rx = {}                                 # the deadlines count from the next RPDO on

    def _on_rpdo(self, pdo: PdoMap) -> None:
        found = self._rpdos.get(pdo.cob_id or 0)
        if found is None or found[0] is not pdo or self.nmt is not NmtState.OPERATIONAL:
            return
        if len(pdo.data) * 8 != pdo.length:
            self._emcy(EMCY_PDO_LENGTH, ERR_REG_COMMUNICATION)
            return
        self._rx[pdo.cob_id or 0] = (self._now, False)
        synchronous = _type(pdo) <= 240
        for var in pdo.map:
            obj = object_at(var.index, var.subindex)
            name = "" if obj is None else obj.name
            if name == "controlword":
                self._controlword(_raw(var))
            elif synchronous:                             # latched on the next SYNC
                self.pending[name] = _raw(var)
            else:
                self.device.motion.apply_target(name, _raw(var))

    def _load_pdos(self) -> None:
        """The PDO maps as the master configured them (``canopen`` reads its records)."""
        self._remap = False
        rpdos, tpdos = self._rpdo_maps, self._tpdo_maps
        self._unsubscribe([*rpdos.values(), *tpdos.values()])
        values = self.device.values
        self._rpdos = {}
        for n, pdo in rpdos.items():
            pdo.read(from_od=False)                       # (and subscribes it, if valid)
            if pdo.enabled and pdo.cob_id is not None:
                self._rpdos.setdefault(pdo.cob_id, (pdo, self._stored(0x1400 + n - 1, 5)))
        self._tpdos = []
        for pdo in tpdos.values():
            pdo.read(from_od=False)
            if pdo.enabled:
                getters = [(v, values[o.name]) for v in pdo.map
                           if (o := object_at(v.index, v.subindex)) is not None and o.name in values]
                self._tpdos.append(_Tpdo(pdo, getters))
        self._unsubscribe(list(tpdos.values()))         # (canopen subscribes TPDOs too: not ours to hear)
        self._rx = {}

    def _unsubscribe(self, pdos: list[PdoMap]) -> None:
        for cob, callbacks in list(self.network.subscribers.items()):
            for pdo in pdos:
                if pdo.on_message in callbacks:
                    self.network.unsubscribe(cob, pdo.on_message)

    def _stored(self, index: int, sub: int) -> int:
        """A communication entry's value (0 if the dictionary lacks it)."""
        try:
            return int.from_bytes(self.node.get_data(index, sub), "little")
        except (SdoAbortedError, KeyError):
            return 0

    # ---------------------------------------------------------------------------- CiA 402

    def _controlword(self, cw: int) -> None:
        if self.device.controlword(cw) and self.profile.emcy:     # a fault reset: the EMCY "error reset"
            self.network.send_message(emcy_cob_id(self.id), encode_emcy(0x0000, 0))
        self._events(self._now)

    def _events(self, t: float) -> None:
        if self.nmt is not NmtState.OPERATIONAL:
            return
        status = self.device.statusword()
        for tpdo in self._tpdos:
            pdo = tpdo.pdo
            if _type(pdo) < 254:
                continue
            timer = pdo.event_timer or 0
            changed = tpdo.statusword and status != tpdo.last_status
            due = timer > 0 and t - tpdo.last_tx >= timer * 1e-3
            if (changed or due) and t - tpdo.last_tx >= (pdo.inhibit_time or 0) * 1e-4:
                tpdo.send(t)
                tpdo.last_status = status

    def _emcy(self, code: int, register: int) -> None:
        if self.profile.emcy and self.nmt is not NmtState.STOPPED:
            self.network.send_message(emcy_cob_id(self.id), encode_emcy(code, register | ERR_REG_GENERIC))

    def fault(self, code: int, register: int, t: float) -> list[CanFrame]:
        """A fault the drive detected at ``t``: into Fault (or the fault reaction first), with its EMCY."""
        self.device.fault(code, register, t)
        self._emcy(code, register)
        self._events(t)
        return self.network.take()
