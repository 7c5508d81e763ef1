"""CANopen frame codecs, worst-case bus load, and reading CAN logs back."""

from __future__ import annotations

import struct
from pathlib import Path

import can
import pytest

from rdja_drivers.busload import bus_load, frame_bits
from rdja_drivers.canlog import log_bus_load, read_frames
from rdja_drivers.emcy import decode_emcy, encode_emcy
from rdja_drivers.frame import FrameError
from rdja_drivers.hardware import load_hardware
from rdja_drivers.nmt import decode_nmt
from rdja_drivers.object_dictionary import OBJECTS
from rdja_drivers.pdo import PdoLayout, mapping_entry, rpdo_cob_id, tpdo_cob_id, unpack_mapping_entry
from rdja_drivers.sdo import decode_sdo_request, sdo_abort, sdo_upload_response


def test_worst_case_frame_lengths() -> None:
    # 44 + 8n + floor((34 + 8n - 1) / 4) + 3 interframe bits (11-bit identifier).
    assert [frame_bits(n) for n in (0, 2, 4, 8)] == [55, 75, 95, 135]
    assert frame_bits(0, extended=True) == 64 + 13 + 3
    for bad in (-1, 9, 2.0, True):
        with pytest.raises(ValueError, match=r"0\.\.8"):
            frame_bits(bad)  # type: ignore[arg-type]  # the wrong types are the point


def test_nominal_bus_load_of_both_hardware_files() -> None:
    """One cycle of each preset, from its PDO mapping: 47.5 % (RDJ-DA) and 76.4 % (arm) of 1 Mbit/s."""
    for name, expected, target in (("nagai2011", 0.475, 0.60), ("salvucci2013", 0.764, 0.80)):
        hw = load_hardware(name)
        frames: list[tuple[float, int, bool]] = []
        for k in range(1000):                                  # one second at 1 kHz
            t = k * 1e-3
            frames.append((t, 0, False))                       # SYNC
            for d in hw.drives:
                frames.append((t, sum(o.size for o in d.rpdo1), False))
                frames.append((t, sum(o.size for o in d.tpdo1), False))
                if d.tpdo2 and k % round(d.tpdo2_event_timer / 1e-3) == 0:
                    frames.append((t, sum(o.size for o in d.tpdo2), False))
        load = bus_load(frames, 1_000_000, duration=1.0)
        assert load.load == pytest.approx(expected, abs=1e-3), name
        assert load.load <= target


def test_pdo_layout_packs_in_frame_order() -> None:
    layout = PdoLayout((OBJECTS["statusword"], OBJECTS["position_actual"], OBJECTS["torque_actual"]))
    data = layout.pack(0x1237, -123456, -700)
    assert data == struct.pack("<Hih", 0x1237, -123456, -700) and layout.size == 8
    assert layout.unpack(data) == (0x1237, -123456, -700)
    with pytest.raises(FrameError, match="7 bytes"):
        layout.unpack(data[:7])
    with pytest.raises(ValueError, match="more than 8"):
        PdoLayout((OBJECTS["position_actual"], OBJECTS["additional_position"], OBJECTS["statusword"]))
    with pytest.raises(ValueError, match="do not fit"):
        layout.pack(0x1_0000, 0, 0)


def test_mapping_entries_and_cob_ids() -> None:
    assert mapping_entry(OBJECTS["target_torque"]) == 0x60710010
    assert mapping_entry(OBJECTS["additional_position"]) == 0x60E40120
    assert unpack_mapping_entry(0x60640020) == (0x6064, 0, 32)
    assert (rpdo_cob_id(1, 2), rpdo_cob_id(2, 2), tpdo_cob_id(1, 3), tpdo_cob_id(2, 3)) == (0x202, 0x302, 0x183, 0x283)


def test_sdo_requests_decode_and_responses_encode() -> None:
    # Expedited download of 0x6060:00 = 10 (1 byte: n = 3), and of a 4-byte value; an upload; an abort.
    assert decode_sdo_request(bytes([0x2F, 0x60, 0x60, 0, 10, 0, 0, 0])).data == b"\x0a"
    req = decode_sdo_request(bytes([0x23, 0x00, 0x16, 1, 0x10, 0x00, 0x71, 0x60]))
    assert (req.kind, req.index, req.subindex, req.data) == ("download", 0x1600, 1, struct.pack("<I", 0x60710010))
    assert decode_sdo_request(bytes([0x40, 0x41, 0x60, 0, 0, 0, 0, 0])).kind == "upload"
    assert decode_sdo_request(bytes([0x21, 0x08, 0x10, 0, 9, 0, 0, 0])).kind == "segmented"
    with pytest.raises(FrameError, match="8"):
        decode_sdo_request(b"\x40\x41")
    with pytest.raises(FrameError, match="command specifier"):
        decode_sdo_request(bytes([0xE0, 0, 0, 0, 0, 0, 0, 0]))
    assert sdo_upload_response(0x6041, 0, b"\x37\x12") == bytes([0x4B, 0x41, 0x60, 0, 0x37, 0x12, 0, 0])
    assert sdo_abort(0x6076, 0, 0x06010002)[4:] == struct.pack("<I", 0x06010002)


def test_emcy_and_nmt_frames() -> None:
    rec = decode_emcy(encode_emcy(0x8250, 0x11))
    assert (rec.code, rec.register) == (0x8250, 0x11) and rec.description == "rpdo timeout"
    assert decode_emcy(encode_emcy(0x3130, 0x05)).description == "voltage"      # by its class
    with pytest.raises(FrameError, match="8"):
        decode_emcy(b"\x50\x82")
    assert decode_nmt(b"\x01\x02") == (0x01, 2)
    for bad in (b"\x01", b"\x07\x01", b"\x01\xff"):
        with pytest.raises(FrameError):
            decode_nmt(bad)


@pytest.mark.parametrize("suffix", [".log", ".asc", ".blf"])
def test_logged_frames_read_back_with_their_load(tmp_path: Path, suffix: str) -> None:
    path = tmp_path / f"bus{suffix}"
    writer = can.Logger(str(path))
    for k in range(100):
        t = 1000.0 + k * 1e-3
        writer(can.Message(timestamp=t, arbitration_id=0x080, data=b"", is_extended_id=False))
        writer(can.Message(timestamp=t + 1e-4, arbitration_id=0x201, data=b"\x05\x00", is_extended_id=False))
    writer.stop()
    frames = read_frames(path)
    assert len(frames) == 200 and frames[1].can_id == 0x201 and frames[1].data == b"\x05\x00"
    load = log_bus_load(frames, 1_000_000)
    assert load.bits == 100 * (55 + 75)
    assert load.bits_per_second == pytest.approx(130_000, rel=0.02)


def test_a_file_that_is_no_can_log_is_refused(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="no such CAN log"):
        read_frames(tmp_path / "missing.log")
    bad = tmp_path / "bad.blf"
    bad.write_bytes(b"not a blf file at all")
    with pytest.raises(ValueError, match="not a CAN log"):
        read_frames(bad)
