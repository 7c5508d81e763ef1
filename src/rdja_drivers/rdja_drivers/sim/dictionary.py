"""The object dictionary of an emulated drive, as its EDS says it: which entries exist, their access, the
PDO-mappable objects and the constant entries.

An emulated drive answers to exactly the EDS of its profile's dictionary (the generic CiA 402 EDS for
``full``, :data:`~rdja_drivers.sim.profile.MINIMAL_EDS` for ``minimal``): an entry the EDS does not list
does not exist (SDO abort 0x06020000 "object does not exist" or 0x06090011 "sub-index does not exist",
the CiA 301 SDO abort codes), a ``ro``/``const`` entry refuses writes (0x06010002), the PDO communication records
have the sub-indices the EDS lists (CiA 301: beyond the COB-ID and the transmission type they are optional).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

from rdja_drivers.eds import _DATA_TYPES, _WRITABLE, EdsError, _entry, load_eds, resolve_eds
from rdja_drivers.object_dictionary import OBJECTS

__all__ = ["DriveDictionary", "drive_dictionary", "is_communication"]


def is_communication(index: int) -> bool:
    """The PDO parameters and the heartbeat objects, which an emulated drive keeps as state of its own."""
    return 0x1400 <= index <= 0x1403 or 0x1600 <= index <= 0x1603 or 0x1800 <= index <= 0x1803 \
        or 0x1A00 <= index <= 0x1A03 or index in (0x1016, 0x1017)


@dataclass(frozen=True)
class DriveDictionary:
    """What an EDS says of a drive's object dictionary, as an emulated drive answers to it."""

    source: str                              # the EDS file
    entries: frozenset[tuple[int, int]]      # every (index, sub-index) it lists
    indices: frozenset[int]                  # every index it lists
    present: frozenset[str]                  # the objects of OBJECTS it has
    read_only: frozenset[str]                # objects of OBJECTS no SDO may write
    rpdo_mappable: frozenset[str]            # objects of OBJECTS an RPDO may carry
    tpdo_mappable: frozenset[str]            # objects of OBJECTS a TPDO may carry
    constants: dict[tuple[int, int], bytes]  # every other entry (identity, sub-index counts): its bytes
    highest: dict[int, int]                  # sub-index 0 (highest sub-index) of the communication records

    def has(self, index: int, sub: int) -> bool:
        return (index, sub) in self.entries

    def consumers(self) -> int:
        """The consumer heartbeat time entries (0x1016 sub 1..n) the drive has."""
        return self.highest.get(0x1016, 0)


@lru_cache(maxsize=8)
def drive_dictionary(eds: str) -> DriveDictionary:
    """The dictionary of the EDS ``eds`` (a file shipped in ``config/`` or a path)."""
    od = load_eds(resolve_eds(eds))
    present: set[str] = set()
    read_only: set[str] = set()
    rpdo: set[str] = set()
    tpdo: set[str] = set()
    for name, o in OBJECTS.items():
        var = _entry(od, o.index, o.subindex)
        if var is None:
            continue
        if _DATA_TYPES[(o.size, o.signed)] != var.data_type:
            raise EdsError(f"{eds}: object 0x{o.index:04X}:{o.subindex} ({name}) is not of the type the drive uses")
        present.add(name)
        access = str(var.access_type).lower()
        if access not in _WRITABLE:
            read_only.add(name)
        if var.pdo_mappable:
            (rpdo if access in _WRITABLE else tpdo).add(name)
    known = {(o.index, o.subindex) for o in OBJECTS.values()}
    entries: set[tuple[int, int]] = set()
    constants: dict[tuple[int, int], bytes] = {}
    highest: dict[int, int] = {}
    for index in od:
        item = od[index]
        variables = list(item.subindices.values()) if hasattr(item, "subindices") else [item]
        for var in variables:
            address = (int(index), int(var.subindex))
            entries.add(address)
            if is_communication(address[0]):
                if address[1] == 0 and hasattr(item, "subindices"):
                    highest[address[0]] = int(var.default or 0)
                continue
            if address in known:
                continue
            size_signed = next(k for k, v in _DATA_TYPES.items() if v == var.data_type)
            constants[address] = int(var.default or 0).to_bytes(size_signed[0], "little", signed=size_signed[1])
    return DriveDictionary(source=eds, entries=frozenset(entries), indices=frozenset(int(i) for i in od),
                           present=frozenset(present), read_only=frozenset(read_only), rpdo_mappable=frozenset(rpdo),
                           tpdo_mappable=frozenset(tpdo), constants=constants, highest=highest)
