"""PDO mapping: the layout of one PDO, its mapping entries, and the COB-IDs of PDOs and SYNC.

COB-IDs (predefined connection set): SYNC 0x080, TPDOn 0x180 + 0x100 (n-1) + id, RPDOn 0x200 + 0x100 (n-1)
+ id. The other protocols are in :mod:`rdja_drivers.nmt`, :mod:`rdja_drivers.sdo` and
:mod:`rdja_drivers.emcy`, the objects in :mod:`rdja_drivers.object_dictionary`.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass, field

from rdja_drivers.frame import FrameError
from rdja_drivers.object_dictionary import OdObject

__all__ = ["PDO_MAX_BYTES", "SYNC_COB_ID", "PdoLayout", "mapping_entry", "rpdo_cob_id", "tpdo_cob_id",
           "unpack_mapping_entry"]

PDO_MAX_BYTES = 8
SYNC_COB_ID = 0x080


def mapping_entry(obj: OdObject) -> int:
    """A PDO mapping entry (0x1600/0x1A00 sub n): index << 16 | sub-index << 8 | bit length."""
    return (obj.index << 16) | (obj.subindex << 8) | obj.bits


def unpack_mapping_entry(entry: int) -> tuple[int, int, int]:
    """(index, sub-index, bit length) of a mapping entry."""
    return (entry >> 16) & 0xFFFF, (entry >> 8) & 0xFF, entry & 0xFF


@dataclass(frozen=True)
class PdoLayout:
    """The objects of one PDO in frame order, with their packed struct."""

    objects: tuple[OdObject, ...]
    #: The packed struct ("<" and the objects' formats). The per-SYNC paths call its ``unpack`` and
    #: ``pack_into`` themselves after checking the frame length (what :meth:`unpack` checks).
    codec: struct.Struct = field(init=False, repr=False, compare=False)
    #: Frame length (DLC), bytes.
    size: int = field(init=False, repr=False, compare=False)
    names: tuple[str, ...] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        size = sum(o.size for o in self.objects)
        if size > PDO_MAX_BYTES:
            raise ValueError(f"PDO of {[o.name for o in self.objects]} is {size} bytes, more than {PDO_MAX_BYTES}")
        object.__setattr__(self, "codec", struct.Struct("<" + "".join(o.fmt for o in self.objects)))
        object.__setattr__(self, "size", self.codec.size)
        object.__setattr__(self, "names", tuple(o.name for o in self.objects))

    def pack(self, *values: int) -> bytes:
        try:
            return self.codec.pack(*values)
        except struct.error as exc:
            raise ValueError(f"values {values} do not fit {self.names}: {exc}") from exc

    def pack_into(self, buffer: bytearray, *values: int) -> None:
        self.codec.pack_into(buffer, 0, *values)

    def unpack(self, data: bytes | bytearray) -> tuple[int, ...]:
        """The mapped values of a PDO frame; FrameError if its length is not the layout's."""
        if len(data) != self.size:
            raise FrameError(f"PDO of {list(self.names)} has {len(data)} bytes, expected {self.size}")
        return self.codec.unpack(data)


def rpdo_cob_id(n: int, node_id: int) -> int:
    """COB-ID of RPDOn (n = 1..4)."""
    return 0x200 + 0x100 * (n - 1) + node_id


def tpdo_cob_id(n: int, node_id: int) -> int:
    """COB-ID of TPDOn (n = 1..4)."""
    return 0x180 + 0x100 * (n - 1) + node_id
