"""EDS/DCF files: the shipped generic CiA 402 EDS, the simulated drives that answer to it, and a vendor's
file that does not have what the hardware file maps (a clear error at configure, before the bus opens)."""

from __future__ import annotations

import configparser
import itertools
import struct
from pathlib import Path

import pytest
import yaml
from canopen.objectdictionary import ObjectDictionary, ODVariable

from rdja_drivers.eds import GENERIC_EDS, EdsError, check_hardware_eds, load_eds, resolve_eds
from rdja_drivers.hardware import ArmSimSpec, HardwareError, hardware_path, load_hardware
from rdja_drivers.master import BusConfig, Cia402Master, MasterError
from rdja_drivers.sdo import SDO_ABORT
from rdja_drivers.sim.drive import SimDrive

T = 1e-3
_channels = itertools.count()
_SIZES = {0x2: 1, 0x3: 2, 0x4: 4, 0x5: 1, 0x6: 2, 0x7: 4}


def _request(d: SimDrive, data: bytes) -> bytes:
    out = d.receive(0x600 + d.id, data, 0.0)
    return next(f for cob, f in out if cob == 0x580 + d.id)


def _upload(d: SimDrive, index: int, sub: int) -> bytes:
    return _request(d, bytes([0x40, index & 0xFF, index >> 8, sub, 0, 0, 0, 0]))


def _download(d: SimDrive, index: int, sub: int, data: bytes) -> bytes:
    n = len(data)
    return _request(d, bytes([0x23 | ((4 - n) << 2), index & 0xFF, index >> 8, sub]) + data.ljust(4, b"\x00"))


def _abort(resp: bytes) -> int | None:
    return struct.unpack_from("<I", resp, 4)[0] if resp[0] == 0x80 else None


def _entries(od: ObjectDictionary) -> list[tuple[int, int, ODVariable]]:
    out = []
    for index in od:
        item = od[index]
        subs = list(item.subindices.values()) if hasattr(item, "subindices") else [item]
        out += [(int(index), int(v.subindex), v) for v in subs]
    return out


def test_shipped_hardware_files_name_the_generic_eds_and_agree_with_it() -> None:
    for name in ("nagai2011", "salvucci2013"):
        hw = load_hardware(name)
        assert all(d.eds == resolve_eds(GENERIC_EDS) for d in hw.drives)
        check_hardware_eds(hw)                              # nothing to complain about


@pytest.mark.parametrize("hardware", ["nagai2011", "salvucci2013"])
def test_the_simulated_drives_answer_to_the_generic_eds(hardware: str) -> None:
    """Every entry of the EDS reads by SDO with its size; read-only ones refuse writes; nothing else exists."""
    hw = load_hardware(hardware)
    od = load_eds(resolve_eds(GENERIC_EDS))
    encoders = {e.drive: e for e in hw.joint_encoders}
    for spec in hw.drives:
        d = SimDrive(spec, T, encoder=encoders.get(spec.name), servo=hw.sim if isinstance(hw.sim, ArmSimSpec) else None)
        for index, sub, var in _entries(od):
            resp = _upload(d, index, sub)
            if index == 0x60E4 and spec.name not in encoders:   # the additional position input is not wired
                assert _abort(resp) == SDO_ABORT["no_object"], (spec.name, hex(index), sub)
                continue
            assert _abort(resp) is None, (spec.name, hex(index), sub, hex(_abort(resp) or 0))
            assert var.data_type is not None, (hex(index), sub)              # every EDS entry has a DataType
            assert resp[0] & 0x02 and 4 - ((resp[0] >> 2) & 0x3) == _SIZES[var.data_type], (hex(index), sub)
            access = var.access_type
            if access in ("ro", "const") and not (0x1400 <= index < 0x1C00):
                code = _abort(_download(d, index, sub, resp[4:4 + _SIZES[var.data_type]]))
                assert code == SDO_ABORT["read_only"], (hex(index), sub, code)
        assert _abort(_upload(d, 0x2000, 0)) == SDO_ABORT["no_object"]     # and nothing the EDS does not list


def _vendor_eds(tmp_path: Path, change: dict[str, dict[str, str] | None]) -> Path:
    """A copy of the generic EDS with sections changed (or removed, None), as a vendor's file might differ."""
    cp = configparser.ConfigParser(interpolation=None)
    cp.optionxform = str  # type: ignore[assignment,method-assign]  # the documented way to keep key case
    cp.read(resolve_eds(GENERIC_EDS))
    for section, values in change.items():
        if values is None:
            cp.remove_section(section)
        else:
            if not cp.has_section(section):
                cp.add_section(section)          # a DCF's commissioning section
            for k, v in values.items():
                cp[section][k] = v
    path = tmp_path / "vendor.eds"
    with path.open("w") as f:
        cp.write(f)
    return path


def _hardware_with(tmp_path: Path, eds: str, drive: str = "actuator2") -> Path:
    data = yaml.safe_load(hardware_path("nagai2011").read_text())
    data["drives"][drive]["eds"] = eds
    path = tmp_path / "with_vendor_eds.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


@pytest.mark.parametrize(("change", "message"), [
    ({"6071": {"PDOMapping": "0"}}, r"0x6071:0 \(target_torque\) is mapped into an RPDO but is not PDO-mappable"),
    ({"6064": {"DataType": "0x0007"}}, r"0x6064:0 \(position_actual\) is UNSIGNED32, the master uses it as INTEGER32"),
    ({"6040": {"AccessType": "ro"}}, r"0x6040:0 \(controlword\) has access 'ro' but is written by the master"),
    ({"6077": None}, r"0x6077:0 \(torque_actual\) is not in the object dictionary"),
    ({"6072": {"AccessType": "ro"}}, r"0x6072:0 \(max_torque\) has access .ro. but is written by the master \(by SDO"),
    ({"DeviceComissioning": {"NodeID": "5"}}, r"the DCF is for node 5, the hardware file says 2"),
])
def test_a_vendor_file_without_what_is_mapped_is_refused_at_configure(
        tmp_path: Path, change: dict[str, dict[str, str] | None], message: str) -> None:
    path = _vendor_eds(tmp_path, change)
    hw = load_hardware(str(_hardware_with(tmp_path, path.name)))   # relative to the hardware file
    assert hw.drives[1].eds == path.resolve() and hw.drives[0].eds == resolve_eds(GENERIC_EDS)
    with pytest.raises(EdsError, match=message):
        check_hardware_eds(hw)
    m = Cia402Master(hw, BusConfig("virtual", f"test-eds-{next(_channels)}"))
    with pytest.raises(MasterError, match=r"drive actuator2 \(node 2\), EDS .*vendor.eds: .*" + message):
        m.configure()
    assert m.bus_state == "down" and not m.cycle_running


def test_a_missing_or_unreadable_file_is_named(tmp_path: Path) -> None:
    with pytest.raises(HardwareError, match=r"drives.actuator2.eds: nosuch.eds: no such EDS/DCF file"):
        load_hardware(str(_hardware_with(tmp_path, "nosuch.eds")))
    bad = tmp_path / "broken.eds"
    bad.write_text("[1000]\nParameterName=Device type\nObjectType=0x7\nDataType=zzz\n")
    with pytest.raises(EdsError, match=r"broken.eds: not a readable EDS/DCF file"):
        check_hardware_eds(load_hardware(str(_hardware_with(tmp_path, str(bad)))))


def test_the_optional_entries_a_file_lacks_are_notes_and_one_it_lists_wrongly_is_refused(tmp_path: Path) -> None:
    """0x607D and the RPDO deadline (0x1400 sub 5) are optional: a file without them passes the check with a
    note naming each (the bring-up then does not write them); but one the file lists with another type or
    access is refused, and so is a file without 0x6061 (read back after every 0x6060) or, for a drive that
    homes, without its homing objects."""
    hw = load_hardware(str(_hardware_with(tmp_path, _vendor_eds(tmp_path, {"607D": None, "607Dsub0": None,
                                                                         "607Dsub1": None, "607Dsub2": None,
                                                                         "1400sub5": None}).name)))
    notes = check_hardware_eds(hw)
    assert any(n.startswith("drive actuator2 (node 2), EDS ") and n.endswith("has no 0x607D:1 (position_limit_min)")
               for n in notes), notes
    assert any(n.endswith("has no 0x1400:5 (RPDO1 event timer (deadline monitoring))") for n in notes), notes
    assert not [n for n in notes if "actuator1" in n]                    # the generic EDS has both
    cases: tuple[tuple[dict[str, dict[str, str] | None], str], ...] = (
            ({"607Dsub1": {"DataType": "0x0007"}}, r"0x607D:1 \(position_limit_min\) is UNSIGNED32, the master uses "
                                                    r"it as INTEGER32"),
            ({"1400sub5": {"AccessType": "ro"}}, r"PDO parameter 0x1400:5 \(RPDO1 event timer "
                                                 r"\(deadline monitoring\)\) is not a writable UNSIGNED16"),
            ({"6061": None}, r"0x6061:0 \(modes_of_operation_display\) is not in the object dictionary"))
    for change, message in cases:
        path = _vendor_eds(tmp_path, change)
        with pytest.raises(EdsError, match=message):
            check_hardware_eds(load_hardware(str(_hardware_with(tmp_path, path.name))))
    homing = yaml.safe_load(_hardware_with(tmp_path, _vendor_eds(tmp_path, {"6098": None}).name).read_text())
    homing["drives"]["actuator2"]["homing"] = {"method": 35}
    path = tmp_path / "homing.yaml"
    path.write_text(yaml.safe_dump(homing, sort_keys=False))
    with pytest.raises(EdsError, match=r"0x6098:0 \(homing_method\) is not in the object dictionary"):
        check_hardware_eds(load_hardware(str(path)))
