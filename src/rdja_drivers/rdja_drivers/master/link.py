"""The master's link to the bus: opening and closing it, sending, and the receive path.

While the cycle runs its thread receives the frames itself (:meth:`BusLink._receive_until`, no hand-off
from another thread); otherwise a python-can Notifier does (SDO, NMT, EMCY, the log). The cyclic frames go
to their handlers by COB-ID, the rest to canopen. With ``can_log`` every frame on the bus (both directions)
goes to python-can's ``Logger`` (format by extension: .asc, .blf, .log, .csv ...).
"""

from __future__ import annotations

import contextlib
import time
from typing import TYPE_CHECKING

import can
import canopen

from rdja_drivers.busload import FRAME_BITS_11, frame_bits
from rdja_drivers.emcy import emcy_cob_id
from rdja_drivers.master.bus import CAN_ERR_BUSOFF, LogForward, MasterError, open_bus
from rdja_drivers.master.decoding import Decoding
from rdja_drivers.master.runtime import drive_runtime
from rdja_drivers.pdo import tpdo_cob_id

if TYPE_CHECKING:
    from rdja_drivers.master.state import MasterState

__all__ = ["BusLink"]

_BITS_11 = FRAME_BITS_11


class _Dispatch(can.Listener):
    """The master's receive path: the cyclic frames by COB-ID, the rest to canopen (SDO, NMT)."""

    def __init__(self, master: BusLink) -> None:
        self.master = master

    def on_message_received(self, msg: can.Message) -> None:
        m = self.master
        if not msg.is_rx:          # our own frame reflected for the log
            return
        if msg.is_error_frame:
            m._on_error_frame(msg)
            return
        c = m.counters
        c.rx_frames += 1
        dlc = msg.dlc                       # frame_bits(min(dlc, 8), ...), its table looked up here
        c.rx_bits += (_BITS_11[dlc if dlc < 8 else 8] if type(dlc) is int and dlc >= 0 and not msg.is_extended_id
                      else frame_bits(min(dlc, 8), msg.is_extended_id))
        if msg.is_remote_frame:
            return
        cob = msg.arbitration_id
        handler = m._fast.get(cob)
        if handler is not None:
            handler(msg.data, msg.timestamp)
            return
        network = m._network
        if network is not None:
            network.notify(cob, msg.data, msg.timestamp)

    def on_error(self, exc: Exception) -> None:
        self.master.counters.receive_errors += 1
        self.master._bus_error(f"receive failed: {exc}")
        time.sleep(0.05)           # the notifier retries at once; do not spin while recovery closes it

    def stop(self) -> None:
        pass


class _CountingNetwork(canopen.Network):
    """canopen's Network whose own sends (NMT, SDO) are counted with the master's frames."""

    def __init__(self, master: MasterState, bus: can.BusABC) -> None:
        super().__init__(bus)
        self._master = master

    def send_message(self, can_id: int, data: bytes, remote: bool = False) -> None:
        super().send_message(can_id, data, remote)
        c = self._master.counters
        c.tx_frames += 1
        c.tx_bits += frame_bits(len(data), can_id > 0x7FF)


class BusLink(Decoding):
    """Open, close, send and receive."""

    def _connect(self) -> None:
        """Open the bus, make the drives' canopen nodes and run-time state, route their frames, receive."""
        cfg = self.bus_config
        bus = self.bus_factory(bool(cfg.can_log)) if self.bus_factory is not None else open_bus(cfg)
        self._bus = bus
        network = _CountingNetwork(self, bus)
        self._network = network
        self._drives = []
        self._fast = {}
        for spec in self.hw.drives:
            node = canopen.RemoteNode(spec.node_id, canopen.ObjectDictionary())
            node.sdo.RESPONSE_TIMEOUT = self.SDO_TIMEOUT
            node.sdo.MAX_RETRIES = 1
            network.add_node(node)
            self._drives.append(drive_runtime(self.hw, spec, node))
        for d in self._drives:
            self._fast[tpdo_cob_id(1, d.spec.node_id)] = self._tpdo1_handler(d)
            if d.tpdo2 is not None:
                self._fast[tpdo_cob_id(2, d.spec.node_id)] = self._tpdo2_handler(d)
            self._fast[emcy_cob_id(d.spec.node_id)] = self._emcy_handler(d)
        if cfg.can_log and self._logger is None:
            try:
                self._logger = can.Logger(cfg.can_log)
            except (OSError, ValueError) as exc:
                bus.shutdown()
                self._bus = None
                raise MasterError(f"can_log: cannot write {cfg.can_log!r}: {exc}") from exc
        self._listeners = [_Dispatch(self)]
        if self._logger is not None:
            self._listeners.append(LogForward(self._logger))
        self._start_notifier()

    def _start_notifier(self) -> None:
        """Receive on a python-can Notifier thread (SDO, NMT, EMCY, the log) while no cycle runs."""
        with self._notifier_lock:
            if self._bus is not None and self._notifier is None:
                self._notifier = can.Notifier(self._bus, self._listeners, timeout=0.05)

    def _stop_notifier(self) -> None:
        """Stop the Notifier thread (the cycle receives itself while it runs)."""
        with self._notifier_lock:
            notifier, self._notifier = self._notifier, None
        if notifier is not None:
            with contextlib.suppress(Exception):
                notifier.stop(timeout=1.0)

    def _disconnect(self) -> None:
        self._stop_notifier()
        if self._network is not None:
            for node_id in list(self._network.nodes):
                with contextlib.suppress(Exception):
                    del self._network[node_id]
            self._network = None
        if self._bus is not None:
            with contextlib.suppress(Exception):
                self._bus.shutdown()
            self._bus = None
        if self.bus_state not in ("killed", "recovering"):   # a recovery stays one until it succeeds
            self.bus_state = "down"

    def _on_error_frame(self, msg: can.Message) -> None:
        if msg.arbitration_id & CAN_ERR_BUSOFF:
            self.counters.bus_off += 1
            self._bus_error("bus-off")

    def _receive_until(self, deadline: float, complete: bool = False) -> bool:
        """Receive and dispatch frames until ``deadline`` (perf_counter s) or, with ``complete``, until every
        drive's TPDO1 of the latest SYNC has come; whether they had."""
        bus = self._bus
        listeners = self._listeners
        while not (complete and self._tpdo_complete):
            remaining = deadline - time.perf_counter()
            if remaining <= 0.0 or bus is None:
                return complete and self._tpdo_complete
            try:
                msg = bus.recv(remaining)
            except (can.CanError, OSError, ValueError) as exc:
                self.counters.receive_errors += 1
                self._bus_error(f"receive failed: {exc}")
                return False
            if msg is not None:
                try:
                    for listener in listeners:
                        listener.on_message_received(msg)
                except Exception as exc:   # as the Notifier's on_error: a receive path that fails is a lost bus
                    self.counters.receive_errors += 1
                    self._bus_error(f"handling a received frame failed: {type(exc).__name__}: {exc}")
                    return False
        return True

    def _send(self, msg: can.Message) -> bool:
        """Send ``msg`` (counted); whether it went out (a failure is counted and marks the cycle's sends)."""
        bus = self._bus
        if bus is None:
            return False
        try:
            with self._send_lock:
                bus.send(msg)
        except (can.CanError, OSError, ValueError) as exc:
            self.counters.send_failures += 1
            if not self._cycle_failed:
                self.last_error = f"send failed: {exc}"
            self._send_failed = True
            return False
        c = self.counters
        c.tx_frames += 1
        dlc = msg.dlc
        c.tx_bits += (_BITS_11[dlc] if type(dlc) is int and 0 <= dlc <= 8 and not msg.is_extended_id
                      else frame_bits(dlc, msg.is_extended_id))
        return True
