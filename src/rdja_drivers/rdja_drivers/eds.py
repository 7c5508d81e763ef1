"""EDS/DCF files of the drives: the object dictionary a drive declares, checked against what the master uses.

A drive entry of a hardware file may name an ``eds:`` file (CiA 306 EDS or DCF, e.g. the one a drive's
vendor ships): a path (absolute, or relative to the hardware file) or the name of a file shipped in this
package's ``config/`` (``cia402_generic.eds``: the generic CiA 402 servo drive that the simulated drives
answer to; ``cia402_minimal.eds``: one with only what CiA 301/402 oblige). At configure the master loads
it with ``canopen`` (:func:`check_hardware_eds`) and checks, before it opens the bus, every object it will
use on that drive:

* each object mapped into a PDO (RPDO1, the controlword's RPDO2, TPDO1, TPDO2) exists, is PDO-mappable,
  has the data type the stack packs (size and sign) and the access the direction needs (written by the
  master: ``rw``/``wo``/``rww``; read: ``ro``/``rw``/``rwr``/``const``);
* every object read or written by SDO at bring-up (:func:`drive_uses`): the required ones exist with that
  type and access; the optional ones (0x605A quick stop option code, which may be a constant, 0x607D
  software position limits, 0x1006 cycle period, 0x1016/0x1017 heartbeats, 0x603F error code, and the
  optional sub-indices of the PDO communication records: 0x1400 sub 5 RPDO1's deadline, 0x1801 sub 3
  and 5 TPDO2's inhibit time and event timer) may be absent, but where the file lists one it must have
  the type and access the master uses; the objects of the CSP hold (0x607A) and of homing (0x6098,
  0x607C, 0x6099, 0x609A) are required on the drives that use them;
* the PDO communication and mapping parameters the master writes (0x1400/0x1600, 0x1401/0x1601,
  0x1800/0x1A00 and, with a TPDO2, 0x1801/0x1A01: sub-indices 1 and 2 of the records) exist;
* a DCF's node id (``[DeviceComissioning] NodeID``), when it gives one, is the hardware file's.

A mismatch is an error that names the drive, the file and the object (index, sub-index and name); the
optional entries a file lacks come back as notes (:func:`check_drive`), which the master reports. The
bring-up then writes only what the drive has (:func:`drive_entries`).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING, Any

from rdja_drivers.object_dictionary import OBJECTS, OdObject

if TYPE_CHECKING:
    from rdja_drivers.hardware import DriveSpec, HardwareSpec

__all__ = ["GENERIC_EDS", "OPTIONAL_PDO_ENTRIES", "DriveEntries", "EdsError", "EdsUse", "check_drive",
           "check_hardware_eds", "drive_entries", "drive_uses", "load_eds", "resolve_eds"]

#: The EDS of the generic CiA 402 servo drive shipped in ``config/`` (the simulated drives answer to it;
#: :mod:`rdja_drivers.sim.dictionary` reads it, and the minimal drive's, for them).
GENERIC_EDS = "cia402_generic.eds"

#: CiA 301 data type codes of the (size, signed) the stack packs.
_DATA_TYPES = {(1, True): 0x2, (2, True): 0x3, (4, True): 0x4, (1, False): 0x5, (2, False): 0x6, (4, False): 0x7}
_TYPE_NAMES = {0x1: "BOOLEAN", 0x2: "INTEGER8", 0x3: "INTEGER16", 0x4: "INTEGER32", 0x5: "UNSIGNED8",
               0x6: "UNSIGNED16", 0x7: "UNSIGNED32", 0x8: "REAL32", 0x9: "VISIBLE_STRING", 0xF: "DOMAIN"}
_READABLE = frozenset({"ro", "rw", "rwr", "rww", "const"})
_WRITABLE = frozenset({"rw", "wo", "rww", "rwr"})

#: Read (r) or written (w) by SDO at bring-up on every drive (:mod:`rdja_drivers.master.bringup`): required.
_SDO_REQUIRED = (("device_type", "r"), ("supported_modes", "r"), ("rated_torque", "r"), ("modes_of_operation", "w"),
                 ("modes_of_operation_display", "r"), ("max_torque", "w"), ("max_motor_speed", "w"))
#: ... optional: written (read) where the drive has them; "s": a setting the master writes, or reads where the
#: drive fixes it (0x605A may be a constant).
_SDO_OPTIONAL = (("quick_stop_option", "s"), ("position_limit_min", "w"), ("position_limit_max", "w"),
                 ("cycle_period", "w"), ("heartbeat_producer", "w"), ("heartbeat_consumer", "w"), ("error_code", "r"))
#: The CSP hold writes 0x607A by SDO (a drive with ``hold: csp``); homing writes its objects (one with ``homing``).
_SDO_HOLD = (("target_position", "w"),)
_SDO_HOMING = (("homing_method", "w"), ("home_offset", "w"), ("homing_speed_switch", "w"),
               ("homing_speed_zero", "w"), ("homing_acceleration", "w"))
#: The optional sub-indices of the PDO communication records the master writes: (index, sub, what). CiA 301
#: defines only sub 1 (COB-ID) and sub 2 (transmission type) as mandatory; an RPDO has no inhibit time.
OPTIONAL_PDO_ENTRIES = ((0x1400, 5, "RPDO1 event timer (deadline monitoring)"),
                        (0x1801, 3, "TPDO2 inhibit time"), (0x1801, 5, "TPDO2 event timer"))


class EdsError(ValueError):
    """An EDS/DCF file that cannot be read, or that does not have what the master maps or writes."""


@dataclass(frozen=True)
class EdsUse:
    """How the master uses one object of a drive: ``rpdo``/``tpdo`` (mapped) or ``read``/``write`` (SDO)."""

    obj: OdObject
    use: str
    required: bool = True


def resolve_eds(name: str, base: Path | None = None) -> Path:
    """The EDS/DCF file ``name``: a path (relative to ``base``, the hardware file's folder) or a shipped one."""
    p = Path(name).expanduser()
    candidates = [p] if p.is_absolute() else [*([base / p] if base is not None else []), p]
    for c in candidates:
        if c.is_file():
            return c.resolve()
    shipped = Path(str(resources.files("rdja_drivers") / "config" / p.name))
    if p.name == name and shipped.is_file():
        return shipped.resolve()
    raise EdsError(f"{name}: no such EDS/DCF file (a path, relative to the hardware file, or one shipped with "
                   f"rdja_drivers: {GENERIC_EDS})")


@lru_cache(maxsize=16)
def _load(path: str, mtime_ns: int) -> Any:
    import canopen

    try:
        return canopen.import_od(path)
    except Exception as exc:  # canopen raises configparser, KeyError, ValueError ... on a bad file
        raise EdsError(f"{path}: not a readable EDS/DCF file: {type(exc).__name__}: {exc}") from None


def load_eds(path: str | Path) -> Any:
    """The canopen ObjectDictionary of an EDS/DCF file (cached while the file is unchanged)."""
    p = Path(path)
    try:
        mtime = p.stat().st_mtime_ns
    except OSError as exc:
        raise EdsError(f"{p}: cannot read the EDS/DCF file: {exc.strerror}") from None
    return _load(str(p), mtime)


def drive_uses(drive: DriveSpec) -> list[EdsUse]:
    """Every object the master maps into a PDO of ``drive`` or reads or writes by SDO (bring-up, the CSP hold,
    homing), with whether the drive must have it."""
    uses = [EdsUse(o, "rpdo") for o in (*drive.rpdo1, OBJECTS["controlword"])]
    uses += [EdsUse(o, "tpdo") for o in (*drive.tpdo1, *drive.tpdo2)]
    sdo = {"r": "read", "w": "write", "s": "setting"}
    required = list(_SDO_REQUIRED) + (list(_SDO_HOLD) if drive.hold == "csp" else []) + (
        list(_SDO_HOMING) if drive.homing is not None else [])
    uses += [EdsUse(OBJECTS[name], sdo[how]) for name, how in required]
    uses += [EdsUse(OBJECTS[name], sdo[how], required=False) for name, how in _SDO_OPTIONAL]
    return uses


def _entry(od: Any, index: int, sub: int) -> Any:
    """The canopen Variable at (index, sub), or None."""
    try:
        item = od[index]
    except KeyError:
        return None
    if sub == 0 and not hasattr(item, "subindices"):
        return item
    try:
        return item[sub]
    except (KeyError, TypeError):
        return None


def check_drive(od: Any, drive: DriveSpec, source: str) -> list[str]:
    """EdsError unless the object dictionary ``od`` has what the master uses on ``drive`` (module docstring);
    the optional entries it lacks, as notes naming them."""
    where = f"drive {drive.name} (node {drive.node_id}), {source}"
    node_id = getattr(od, "node_id", None)
    if node_id is not None and node_id != drive.node_id:
        raise EdsError(f"{where}: the DCF is for node {node_id}, the hardware file says {drive.node_id}")
    notes: list[str] = []
    for u in drive_uses(drive):
        o = u.obj
        name = f"0x{o.index:04X}:{o.subindex} ({o.name})"
        var = _entry(od, o.index, o.subindex)
        if var is None:
            if u.required:
                raise EdsError(f"{where}: object {name} is not in the object dictionary")
            notes.append(f"{where}: has no {name}")
            continue
        want = _DATA_TYPES[(o.size, o.signed)]
        if var.data_type != want:
            raise EdsError(f"{where}: object {name} is {_TYPE_NAMES.get(var.data_type, hex(var.data_type))}, the "
                           f"master uses it as {_TYPE_NAMES[want]}")
        access = str(var.access_type).lower()
        needs = _READABLE if u.use in ("tpdo", "read", "setting") else _WRITABLE
        if access not in needs:
            verb = "written" if needs is _WRITABLE else "read"
            raise EdsError(f"{where}: object {name} has access '{access}' but is {verb} by the master "
                           f"({'mapped into an ' + u.use.upper() if u.use in ('rpdo', 'tpdo') else 'by SDO'})")
        if u.use in ("rpdo", "tpdo") and not var.pdo_mappable:
            raise EdsError(f"{where}: object {name} is mapped into an {u.use.upper()} but is not PDO-mappable")
    pdos = [0x1400, 0x1600, 0x1401, 0x1601, 0x1800, 0x1A00] + ([0x1801, 0x1A01] if drive.tpdo2 else [])
    for index in pdos:
        for sub in (1, 2) if index < 0x1600 or 0x1800 <= index < 0x1A00 else (1,):
            if _entry(od, index, sub) is None:
                raise EdsError(f"{where}: PDO parameter 0x{index:04X} (sub-index {sub}) is not in the object "
                               "dictionary")
    for index, sub, what in OPTIONAL_PDO_ENTRIES:
        if index == 0x1801 and not drive.tpdo2:
            continue
        var = _entry(od, index, sub)
        if var is None:
            notes.append(f"{where}: has no 0x{index:04X}:{sub} ({what})")
        elif var.data_type != 0x6 or str(var.access_type).lower() not in _WRITABLE:
            raise EdsError(f"{where}: PDO parameter 0x{index:04X}:{sub} ({what}) is not a writable UNSIGNED16")
    return notes


def check_hardware_eds(hw: HardwareSpec, error: type[Exception] = EdsError) -> list[str]:
    """Check every drive of ``hw`` that names an EDS/DCF file against it; ``error`` is raised on a mismatch.
    The optional entries the files lack, as notes naming the drive, the file and the entry."""
    notes: list[str] = []
    for drive in hw.drives:
        if drive.eds is None:
            continue
        try:
            notes += check_drive(load_eds(drive.eds), drive, f"EDS {drive.eds}")
        except EdsError as exc:
            raise error(f"{hw.source}: {exc}") from exc
    return notes


@dataclass(frozen=True)
class DriveEntries:
    """The entries (index, sub-index) an EDS/DCF file lists, and which of them a master may write: what the
    bring-up writes (an entry the file lacks is not written)."""

    source: str
    entries: frozenset[tuple[int, int]]
    writable: frozenset[tuple[int, int]]

    def has(self, index: int, sub: int) -> bool:
        return (index, sub) in self.entries

    def can_write(self, index: int, sub: int) -> bool:
        return (index, sub) in self.writable


def drive_entries(path: str | Path) -> DriveEntries:
    """The entries of the EDS/DCF file at ``path``."""
    od = load_eds(path)
    entries: set[tuple[int, int]] = set()
    writable: set[tuple[int, int]] = set()
    for index in od:
        item = od[index]
        for var in (list(item.subindices.values()) if hasattr(item, "subindices") else [item]):
            address = (int(index), int(var.subindex))
            entries.add(address)
            if str(var.access_type).lower() in _WRITABLE:
                writable.add(address)
    return DriveEntries(str(path), frozenset(entries), frozenset(writable))
