"""The PDOs of an emulated drive (the CiA 301 PDO service): their parameters, mapping and transmission.

Records: RPDO1-4 communication 0x1400-0x1403 and mapping 0x1600-0x1603, TPDO1-4 0x1800-0x1803 and
0x1A00-0x1A03, with the CiA 301 rules (a mapping changes only while its PDO is invalid, sub 0 cleared
first, at most 8 bytes, mappable objects only; the COB-ID changes only while invalid; transmission types
241-251 reserved; the inhibit time only while invalid). The sub-indices a communication record has are
the drive's dictionary's: a ``minimal`` drive's end at sub 2 (no inhibit time, no event timer).

Transmission: synchronous RPDOs (type 0-240) latched on the next SYNC, asynchronous ones (254, 255)
applied on receipt; TPDOs sampled on SYNC (type 1-240: every n-th SYNC) or event-driven (254, 255: on a
change of the statusword and every event timer 0x18xx sub 5, no faster than the inhibit time sub 3).
RPDO deadline monitoring (0x14xx sub 5, ms): an RPDO that stops arriving is reported by
:meth:`PdoEngine.overdue`, once until it comes again.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Callable
from dataclasses import dataclass, field

from rdja_drivers.object_dictionary import OdObject, object_at
from rdja_drivers.pdo import PdoLayout, rpdo_cob_id, tpdo_cob_id, unpack_mapping_entry
from rdja_drivers.sdo import SDO_ABORT
from rdja_drivers.sim.dictionary import DriveDictionary
from rdja_drivers.sim.od_server import CanFrame, SdoAbortError, int_of

__all__ = ["PdoEngine", "PdoParameters"]

_INVALID = 0x80000000


@dataclass
class PdoParameters:
    """Communication and mapping parameters of one PDO, and its compiled layout when valid."""

    default_cob: int
    cob_id: int
    transmission: int = 255
    inhibit: int = 0          # 100 µs
    event_timer: int = 0      # ms
    entries: list[int] = field(default_factory=lambda: [0] * 8)
    count: int = 0
    layout: PdoLayout | None = None
    sync_counter: int = 0
    last_rx: float | None = None      # RPDO: time of the last frame
    timed_out: bool = False
    last_tx: float = -math.inf        # TPDO: time of the last frame
    last_status: int | None = None
    names: tuple[str, ...] = ()       # of the compiled layout
    getters: tuple[Callable[[], int], ...] = ()   # TPDO: the mapped values, in frame order

    @property
    def valid(self) -> bool:
        return not self.cob_id & _INVALID


#: Receives an RPDO's controlword at a time; the frames the drive answers with.
ControlwordHandler = Callable[[int, float], list[CanFrame]]


class PdoEngine:
    """One drive's PDO records and their traffic (see the module).

    ``values``: the getter of each object a TPDO may map; ``fast``: for a TPDO mapping (names) whose values
    one function gives at once, that function (the per-SYNC path calls it instead of the getters);
    ``on_controlword``: what an RPDO's controlword does; ``on_target``: an asynchronous RPDO's set-point.
    """

    def __init__(self, node_id: int, dictionary: DriveDictionary, has_encoder: bool,
                 values: dict[str, Callable[[], int]], fast: dict[tuple[str, ...], Callable[[], tuple[int, ...]]],
                 on_controlword: ControlwordHandler, on_target: Callable[[str, int], None]) -> None:
        self.id = node_id
        self._dictionary = dictionary
        self._has_encoder = has_encoder
        self._values = values
        self._fast = fast
        self.on_controlword = on_controlword
        self._on_target = on_target
        self.pending: dict[str, int] = {}      # synchronous set-points waiting for the SYNC
        self.reset()

    def reset(self) -> None:
        """The predefined connection set (RPDO1, TPDO1 valid) after a reset of communication."""
        nid = self.id
        self.rpdo = [PdoParameters(rpdo_cob_id(n, nid), rpdo_cob_id(n, nid) | (_INVALID if n > 1 else 0))
                     for n in range(1, 5)]
        self.tpdo = [PdoParameters(tpdo_cob_id(n, nid), tpdo_cob_id(n, nid) | (_INVALID if n > 1 else 0))
                     for n in range(1, 5)]
        self.changed()

    def changed(self) -> None:
        """Recompute what the frame paths use of the PDO parameters (after any change of them)."""
        self.by_cob: dict[int, PdoParameters] = {}
        for pdo in self.rpdo:
            if pdo.valid:
                self.by_cob.setdefault(pdo.cob_id & 0x7FF, pdo)    # the first with that COB-ID
        sync_tpdos = [p for p in self.tpdo if p.valid and p.layout is not None and 1 <= p.transmission <= 240]
        #: What :meth:`sync` sends of them: (PDO, COB-ID, the layout's struct pack, the mapped values' getters,
        #: or one function giving them all for a mapping it knows).
        self._sync_tx = [(p, p.cob_id & 0x7FF, p.layout.codec.pack, p.getters, self._fast.get(p.names))
                         for p in sync_tpdos if p.layout is not None]
        self.event_tpdos = [p for p in self.tpdo if p.valid and p.layout is not None and p.transmission >= 254]
        self._monitored = [p for p in self.rpdo if p.valid and p.event_timer]

    # ----------------------------------------------------------------------------- records

    def record(self, index: int) -> tuple[PdoParameters, str] | None:
        """The PDO whose communication (``comm``) or mapping (``map``) record is at ``index``, if one is."""
        if 0x1400 <= index <= 0x1403:
            return self.rpdo[index - 0x1400], "comm"
        if 0x1600 <= index <= 0x1603:
            return self.rpdo[index - 0x1600], "map"
        if 0x1800 <= index <= 0x1803:
            return self.tpdo[index - 0x1800], "comm"
        if 0x1A00 <= index <= 0x1A03:
            return self.tpdo[index - 0x1A00], "map"
        return None

    def read(self, index: int, sub: int) -> bytes:
        found = self.record(index)
        assert found is not None
        pdo, kind = found
        if not self._dictionary.has(index, sub):
            raise SdoAbortError(SDO_ABORT["no_subindex"])
        if kind == "comm":
            values = {0: (self._dictionary.highest.get(index, 5), "B"), 1: (pdo.cob_id, "I"),
                      2: (pdo.transmission, "B"), 3: (pdo.inhibit, "H"), 5: (pdo.event_timer, "H")}
            if sub not in values:
                raise SdoAbortError(SDO_ABORT["no_subindex"])
            v, f = values[sub]
            return struct.pack("<" + f, v)
        if sub == 0:
            return struct.pack("<B", pdo.count)
        if 1 <= sub <= 8:
            return struct.pack("<I", pdo.entries[sub - 1])
        raise SdoAbortError(SDO_ABORT["no_subindex"])

    def write(self, index: int, sub: int, data: bytes) -> None:
        found = self.record(index)
        assert found is not None
        if not self._dictionary.has(index, sub):
            raise SdoAbortError(SDO_ABORT["no_subindex"])
        pdo, kind = found
        if kind == "comm":
            self._write_comm(pdo, pdo in self.rpdo, sub, data)
        else:
            self._write_map(pdo, pdo in self.rpdo, sub, data)
        self.changed()

    def _write_comm(self, pdo: PdoParameters, is_rpdo: bool, sub: int, data: bytes) -> None:
        if sub == 1:
            cob = int_of(data, 4, False)
            if not cob & _INVALID:
                if pdo.valid and (cob & 0x7FF) != (pdo.cob_id & 0x7FF):
                    raise SdoAbortError(SDO_ABORT["incompatible"])   # change the COB-ID only while invalid
                pdo.layout = layout = self._compile(pdo, is_rpdo)
                pdo.names = layout.names
                pdo.getters = () if is_rpdo else tuple(self._values[n] for n in layout.names)
                pdo.sync_counter = 0
                pdo.last_rx = None
                pdo.timed_out = False
                pdo.last_status = None
            else:
                pdo.layout = None
            pdo.cob_id = cob
        elif sub == 2:
            transmission = int_of(data, 1, False)
            if 241 <= transmission <= 251:
                raise SdoAbortError(SDO_ABORT["range"])
            pdo.transmission = transmission
        elif sub == 3:
            if pdo.valid:
                raise SdoAbortError(SDO_ABORT["incompatible"])
            pdo.inhibit = int_of(data, 2, False)
        elif sub == 5:
            pdo.event_timer = int_of(data, 2, False)
        else:
            raise SdoAbortError(SDO_ABORT["no_subindex"])

    def _write_map(self, pdo: PdoParameters, is_rpdo: bool, sub: int, data: bytes) -> None:
        if pdo.valid:
            raise SdoAbortError(SDO_ABORT["incompatible"])              # map only while the PDO is invalid
        if sub == 0:
            count = int_of(data, 1, False)
            if count > 8:
                raise SdoAbortError(SDO_ABORT["range"])
            if count and count != pdo.count:
                if pdo.count != 0:
                    raise SdoAbortError(SDO_ABORT["incompatible"])      # sub 0 must be cleared before remapping
                objs = [self._mappable(e, is_rpdo) for e in pdo.entries[:count]]
                if sum(o.size for o in objs) > 8:
                    raise SdoAbortError(SDO_ABORT["pdo_length"])
            pdo.count = count
        elif 1 <= sub <= 8:
            if pdo.count != 0:
                raise SdoAbortError(SDO_ABORT["incompatible"])
            entry = int_of(data, 4, False)
            self._mappable(entry, is_rpdo)
            pdo.entries[sub - 1] = entry
        else:
            raise SdoAbortError(SDO_ABORT["no_subindex"])

    def _mappable(self, entry: int, is_rpdo: bool) -> OdObject:
        index, sub, bits = unpack_mapping_entry(entry)
        obj = object_at(index, sub)
        d = self._dictionary
        allowed = d.rpdo_mappable if is_rpdo else d.tpdo_mappable
        if obj is None or obj.name not in allowed or bits != obj.bits:
            raise SdoAbortError(SDO_ABORT["not_mappable"])
        if obj.name == "additional_position" and not self._has_encoder:
            raise SdoAbortError(SDO_ABORT["not_mappable"])
        return obj

    def _compile(self, pdo: PdoParameters, is_rpdo: bool) -> PdoLayout:
        return PdoLayout(tuple(self._mappable(e, is_rpdo) for e in pdo.entries[:pdo.count]))

    # ------------------------------------------------------------------------------ frames

    def latches(self, can_id: int, data: bytes) -> bool:
        """Whether this frame only queues set-points for the next SYNC (a well-formed synchronous RPDO
        without the controlword): nothing acts on its receipt."""
        pdo = self.by_cob.get(can_id)
        return (pdo is not None and pdo.layout is not None and pdo.transmission <= 240
                and "controlword" not in pdo.names and len(data) == pdo.layout.size)

    def receive(self, pdo: PdoParameters, data: bytes, t: float) -> list[CanFrame] | None:
        """An RPDO frame at ``t``; the frames the drive answers with, or None: not the layout's length."""
        layout = pdo.layout
        if layout is None:
            return []
        if len(data) != layout.size:                # what PdoLayout.unpack refuses
            return None
        values = layout.codec.unpack(data)
        pdo.last_rx = t
        pdo.timed_out = False
        synchronous = pdo.transmission <= 240
        names = pdo.names
        if synchronous and "controlword" not in names:   # set-points only: latched on the next SYNC
            if len(names) == 1:
                self.pending[names[0]] = values[0]
            else:
                pending = self.pending
                for name, value in zip(names, values, strict=True):
                    pending[name] = value
            return []
        out: list[CanFrame] = []
        for name, value in zip(pdo.names, values, strict=True):
            if name == "controlword":
                out += self.on_controlword(value, t)
            elif synchronous:
                self.pending[name] = value
            else:
                self._on_target(name, value)
        return out

    def sync(self, t: float) -> list[CanFrame]:
        """The synchronous TPDOs due at the SYNC at ``t``."""
        out: list[CanFrame] = []
        for pdo, cob, pack, getters, values in self._sync_tx:
            counter = pdo.sync_counter + 1
            if counter >= pdo.transmission:
                pdo.sync_counter = 0
                try:
                    data = pack(*(values() if values is not None else [get() for get in getters]))
                except struct.error:
                    data = self.data(pdo)         # the ValueError of PdoLayout.pack
                out.append((cob, data))
                pdo.last_tx = t
            else:
                pdo.sync_counter = counter
        return out

    def events(self, t: float, status: int) -> list[CanFrame]:
        """The event-driven TPDOs due at ``t`` with the statusword ``status``."""
        out: list[CanFrame] = []
        for pdo in self.event_tpdos:
            changed = status != pdo.last_status and "statusword" in pdo.names
            due = pdo.event_timer > 0 and t - pdo.last_tx >= pdo.event_timer * 1e-3
            if (changed or due) and t - pdo.last_tx >= pdo.inhibit * 1e-4:
                out.append((pdo.cob_id & 0x7FF, self.data(pdo)))
                pdo.last_tx = t
                pdo.last_status = status
        return out

    def data(self, pdo: PdoParameters) -> bytes:
        assert pdo.layout is not None
        return pdo.layout.pack(*[get() for get in pdo.getters])

    def overdue(self, t: float) -> int:
        """How many monitored RPDOs missed their deadline (event timer) by ``t``, each once until it comes."""
        missed = 0
        for pdo in self._monitored:
            if pdo.last_rx is not None and not pdo.timed_out and t - pdo.last_rx > pdo.event_timer * 1e-3:
                pdo.timed_out = True
                missed += 1
        return missed

    def restart_monitoring(self) -> None:
        """NMT operational entered: the deadlines count from the next RPDO on."""
        for pdo in self.rpdo:
            pdo.last_rx = None
            pdo.timed_out = False

    def shift(self, gap: float) -> None:
        """Move every timer on by ``gap`` s (the simulation skipped that much time)."""
        for pdo in self.rpdo:
            if pdo.last_rx is not None:
                pdo.last_rx += gap
        for pdo in self.tpdo:
            pdo.last_tx += gap
