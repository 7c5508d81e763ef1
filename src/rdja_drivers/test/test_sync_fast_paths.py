"""The second round of per-SYNC fast paths against their plain forms: received frames made field by field,
the synchronous bus's wake-up, commands without numpy, samples without arrays or a generated ``__init__``,
the drives' TPDO values in one call, the master's tables of frame lengths and statuswords."""

from __future__ import annotations

import math
import struct
import threading
import time

import can
import numpy as np
import pytest

from rdja_drivers.busload import FRAME_BITS_11, frame_bits
from rdja_drivers.cia402 import STATE_OF_LOW_BITS, DriveState, decode_statusword
from rdja_drivers.frame import Frame, rx_frame
from rdja_drivers.hardware import load_hardware
from rdja_drivers.master import BusConfig, Cia402Master
from rdja_drivers.master.sample import Floats, Sample, make_sample
from rdja_drivers.sim.drive import SimDrive
from rdja_drivers.sim.simulated_hardware import SimulatedHardware
from rdja_drivers.sim.sync_bus import SyncBus, SyncSimulation

RDJA_HW = load_hardware("nagai2011")

_FIELDS = ("timestamp", "arbitration_id", "is_extended_id", "is_remote_frame", "is_error_frame", "channel", "dlc",
           "data", "is_fd", "is_rx", "bitrate_switch", "error_state_indicator")


@pytest.mark.parametrize("data", [b"", b"\x01\x02", bytearray(b"\x01\x02\x03\x04\x05\x06\x07\x08")])
def test_a_received_frame_made_field_by_field_is_the_one_the_constructor_makes(data: bytes) -> None:
    fast = rx_frame(12.5, 0x181, data, "ch")
    ref = Frame(timestamp=12.5, arbitration_id=0x181, data=data, is_extended_id=False, is_rx=True, channel="ch")
    assert type(fast) is Frame and fast.equals(ref, timestamp_delta=None)
    assert {f: getattr(fast, f) for f in _FIELDS} == {f: getattr(ref, f) for f in _FIELDS}
    assert type(fast.data) is bytearray


def test_the_tables_the_master_looks_up_are_frame_bits_and_decode_statusword() -> None:
    assert tuple(frame_bits(n) for n in range(9)) == FRAME_BITS_11
    assert all(STATE_OF_LOW_BITS[sw & 0x6F] is decode_statusword(sw) for sw in range(0x10000))


def _sim_bus() -> tuple[SyncSimulation, SyncBus]:
    sync = SyncSimulation(SimulatedHardware(RDJA_HW, "test-sync-fast", 0.001, lockstep=True))
    return sync, sync.open_bus()


def test_a_frame_from_another_thread_wakes_a_waiting_receiver_and_a_stale_signal_does_not_end_the_wait() -> None:
    sync, bus = _sim_bus()
    try:
        bus.deliver([(0x181, b"\x01")])                 # a frame taken at once leaves its signal behind
        assert bus.recv(0.0) is not None
        t0 = time.monotonic()
        assert bus.recv(0.05) is None                  # the stale signal does not end the wait early
        assert time.monotonic() - t0 >= 0.045
        timer = threading.Timer(0.05, bus.deliver, args=([(0x182, b"\x02")],))
        timer.start()
        t0 = time.monotonic()
        msg = bus.recv(5.0)
        assert msg is not None and msg.arbitration_id == 0x182 and bytes(msg.data) == b"\x02"
        assert time.monotonic() - t0 < 2.0
        timer.join()
        got: list[can.Message | None] = []
        waiter = threading.Thread(target=lambda: got.append(bus.recv(None)))
        waiter.start()
        time.sleep(0.05)
        bus.shutdown()                                  # closing the bus ends a wait without a timeout
        waiter.join(2.0)
        assert not waiter.is_alive() and got == [None]
    finally:
        sync.stop()


@pytest.mark.parametrize("values", [[0.25, -1.5], (0.25, -1.5), np.array([0.25, -1.5]), [0.25, -1.5e0], [1, -2],
                                    [np.float64(0.25), -1.5]])
def test_a_command_of_plain_floats_is_what_numpy_makes_of_any_form(values: object) -> None:
    m = Cia402Master(RDJA_HW, BusConfig("virtual", "test-sync-fast-unused"))
    m.set_command(values)  # type: ignore[arg-type]  # every form a controller may hand
    latest = m.commands.latest
    assert latest is not None
    ref = tuple(np.array(values, dtype=float).reshape(-1).tolist())
    assert latest[0] == ref and all(type(x) is float for x in latest[0])
    with pytest.raises(ValueError, match="2 values, got 3"):
        m.set_command([0.0, 1.0, 2.0])
    with pytest.raises(ValueError, match=r"finite, got \[nan, 0.0\]"):
        m.set_command((math.nan, 0.0))


def test_a_sample_made_without_its_init_is_the_frozen_sample_with_arrays_lists() -> None:
    args = (1.5, Floats((0.1, 0.2)), Floats((0.3, 0.4)), Floats((0.5, 0.6)), Floats(), Floats(), (True, True))
    fast, ref = make_sample(*args), Sample(*args)
    assert fast == ref and repr(fast) == repr(ref)
    with pytest.raises(AttributeError):
        fast.stamp = 2.0  # type: ignore[misc]  # frozen: the point
    assert fast.position.tolist() == [0.1, 0.2] and type(fast.position.tolist()) is list
    assert np.array(fast.velocity).tolist() == [0.3, 0.4]


def test_a_tpdo_filled_in_one_call_is_what_the_getters_give() -> None:
    spec = RDJA_HW.drives[0]
    d = SimDrive(spec, 0.001)
    device = d.device
    layout_names = ("statusword", "position_actual", "torque_actual")
    getters = [device.values[n] for n in layout_names]
    for theta, torque in [(0.0, 0.0), (1.234, 0.3), (-7.5, -0.7), (2.0e6, 50.0), (-1e-9, -1e-9)]:
        d.theta, d.torque = theta, torque
        assert device.status_position_torque() == tuple(get() for get in getters)
        c = spec.zero_offset + math.floor(theta / (2.0 * math.pi) * spec.counts_per_rev)
        assert device.position_actual() == ((c + 2**31) % 2**32) - 2**31
        assert device.torque_actual() == device.permille(torque)
    struct.pack("<Hih", *device.status_position_torque())       # fits the RDJ-DA drives' TPDO1
    assert d.state is DriveState.SWITCH_ON_DISABLED
