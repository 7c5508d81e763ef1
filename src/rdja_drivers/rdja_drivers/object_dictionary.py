"""The drives' object dictionary as this stack knows it: the objects the master reads, writes or maps.

Only what this stack uses (CiA 301 for the communication, CiA 402 for the drive objects); each object
packs and unpacks its value (little endian, as in an SDO or PDO frame).
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

from rdja_drivers.frame import FrameError

__all__ = ["OBJECTS", "OdObject", "object_at", "wrap_int32"]


@dataclass(frozen=True)
class OdObject:
    """One object of the drives' object dictionary (index, sub-index, size in bytes, signedness)."""

    name: str
    index: int
    subindex: int
    size: int
    signed: bool

    @property
    def fmt(self) -> str:
        """struct format letter (little endian in the frame)."""
        letter = {1: "b", 2: "h", 4: "i"}[self.size]
        return letter if self.signed else letter.upper()

    @property
    def bits(self) -> int:
        return 8 * self.size

    def pack(self, value: int) -> bytes:
        """The value's bytes, little endian (SDO data, PDO field)."""
        return struct.pack("<" + self.fmt, value)

    def unpack(self, data: bytes) -> int:
        if len(data) < self.size:
            raise FrameError(f"{self.name} (0x{self.index:04X}) needs {self.size} bytes, got {len(data)}")
        return int(struct.unpack_from("<" + self.fmt, data)[0])


def _obj(name: str, index: int, subindex: int, size: int, signed: bool) -> tuple[str, OdObject]:
    return name, OdObject(name, index, subindex, size, signed)


#: The objects the master reads or writes (and the homing objects of homing mode 6), by name.
OBJECTS: dict[str, OdObject] = dict([
    _obj("device_type", 0x1000, 0, 4, False),
    _obj("error_register", 0x1001, 0, 1, False),
    _obj("cycle_period", 0x1006, 0, 4, False),            # µs
    _obj("heartbeat_consumer", 0x1016, 1, 4, False),      # node id << 16 | consumer heartbeat time, ms
    _obj("heartbeat_producer", 0x1017, 0, 2, False),      # producer heartbeat time, ms (0: off)
    _obj("error_code", 0x603F, 0, 2, False),
    _obj("controlword", 0x6040, 0, 2, False),
    _obj("statusword", 0x6041, 0, 2, False),
    _obj("quick_stop_option", 0x605A, 0, 2, True),
    _obj("modes_of_operation", 0x6060, 0, 1, True),
    _obj("modes_of_operation_display", 0x6061, 0, 1, True),
    _obj("position_actual", 0x6064, 0, 4, True),          # counts
    _obj("velocity_actual", 0x606C, 0, 4, True),          # counts/s
    _obj("target_torque", 0x6071, 0, 2, True),            # thousandths of rated torque
    _obj("max_torque", 0x6072, 0, 2, False),              # thousandths of rated torque
    _obj("rated_torque", 0x6076, 0, 4, False),            # mN m
    _obj("torque_actual", 0x6077, 0, 2, True),            # thousandths of rated torque
    _obj("target_position", 0x607A, 0, 4, True),          # counts
    _obj("home_offset", 0x607C, 0, 4, True),              # counts: 0x6064 at the home position
    _obj("position_limit_min", 0x607D, 1, 4, True),       # counts: software position limits
    _obj("position_limit_max", 0x607D, 2, 4, True),       # counts (min = max: none)
    _obj("max_motor_speed", 0x6080, 0, 4, False),         # rpm
    _obj("homing_method", 0x6098, 0, 1, True),            # CiA 402 homing method (35/37 current position ...)
    _obj("homing_speed_switch", 0x6099, 1, 4, False),     # counts/s: speed during search for switch
    _obj("homing_speed_zero", 0x6099, 2, 4, False),       # counts/s: speed during search for zero (index)
    _obj("homing_acceleration", 0x609A, 0, 4, False),     # counts/s^2
    _obj("additional_position", 0x60E4, 1, 4, True),      # counts of the joint encoder
    _obj("supported_modes", 0x6502, 0, 4, False),
])

_BY_ADDRESS = {(o.index, o.subindex): o for o in OBJECTS.values()}


def object_at(index: int, subindex: int) -> OdObject | None:
    """The object at (index, sub-index), if this stack knows it."""
    return _BY_ADDRESS.get((index, subindex))


def wrap_int32(v: int) -> int:
    """``v`` wrapped to a signed 32-bit value, as an int32 object (0x6064, 0x607A, 0x20A0) rolls over; also
    the signed difference of two such readings across a roll-over."""
    return ((v + 2**31) % 2**32) - 2**31
