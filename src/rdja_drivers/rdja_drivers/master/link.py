"""The master's link to the bus: opening and closing it, sending, and the receive path.

While the cycle runs its thread receives the frames itself (:meth:`BusLink.receive_until`, no hand-off
from another thread); otherwise a python-can Notifier does (SDO, NMT, EMCY, the log). The cyclic frames go
to the handlers of the COB-ID dispatch table the link is opened with, the rest to canopen. With
``can_log`` every frame on the bus (both directions) goes to python-can's ``Logger`` (format by
extension: .asc, .blf, .log, .csv ...).

A lost bus (a failed receive, a bus-off error frame, a receive path that raises, or what the cycle
reports through :meth:`BusLink.lost`) goes to the ``on_lost`` callback the link is given at
construction: the only call from the link to the parts above it.
"""

from __future__ import annotations

import contextlib
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

import can
import canopen

from rdja_drivers.busload import FRAME_BITS_11, frame_bits
from rdja_drivers.master.bus import CAN_ERR_BUSOFF, BusConfig, LogForward, MasterError, open_bus
from rdja_drivers.master.report import Reporter

__all__ = ["BusLink", "Handler", "LinkCounters"]

_BITS_11 = FRAME_BITS_11

#: A receive handler of the dispatch table: (data, timestamp) -> whether the frames awaited have all come
#: (the TPDO1s of the latest SYNC; False for every other frame).
Handler = Callable[[bytearray, float], bool]


@dataclass
class LinkCounters:
    """What the link counts (never reset)."""

    tx_frames: int = 0
    rx_frames: int = 0
    tx_bits: int = 0
    rx_bits: int = 0
    send_failures: int = 0
    receive_errors: int = 0
    bus_off: int = 0


class _Dispatch(can.Listener):
    """The link's receive path for the Notifier (while no cycle runs)."""

    def __init__(self, link: BusLink) -> None:
        self.link = link

    def on_message_received(self, msg: can.Message) -> None:
        self.link.dispatch(msg)

    def on_error(self, exc: Exception) -> None:
        self.link.counters.receive_errors += 1
        self.link.lost(f"receive failed: {exc}")
        time.sleep(0.05)           # the notifier retries at once; do not spin while recovery closes it

    def stop(self) -> None:
        pass


class _CountingNetwork(canopen.Network):
    """canopen's Network whose own sends (NMT, SDO) are counted with the link's frames."""

    def __init__(self, counters: LinkCounters, bus: can.BusABC) -> None:
        super().__init__(bus)
        self._counters = counters

    def send_message(self, can_id: int, data: bytes, remote: bool = False) -> None:
        super().send_message(can_id, data, remote)
        c = self._counters
        c.tx_frames += 1
        c.tx_bits += frame_bits(len(data), can_id > 0x7FF)


class BusLink:
    """Open, close, send and receive (see the module)."""

    def __init__(self, config: BusConfig, reporter: Reporter, on_lost: Callable[[str], None],
                 bus_factory: Callable[[bool], can.BusABC] | None = None) -> None:
        """``bus_factory(receive_own_messages)``: opens the bus instead of ``can.Bus`` of ``config`` (the
        simulation's synchronous bus, :mod:`rdja_drivers.sim.sync_bus`)."""
        self.config = config
        self._reporter = reporter
        self._on_lost = on_lost
        self._factory = bus_factory
        self.bus: can.BusABC | None = None
        self.network: canopen.Network | None = None
        self._notifier: can.Notifier | None = None
        self._notifier_lock = threading.Lock()
        self._send_lock = threading.Lock()
        self._logger: can.Listener | None = None
        self._routes: dict[int, Handler] = {}
        self._listeners: list[can.Listener] = []     # besides the dispatch: the CAN log
        self._lost = False
        self.counters = LinkCounters()

    # ----------------------------------------------------------------------------- open, close

    def open(self, routes: dict[int, Handler]) -> None:
        """Open the bus and a canopen network on it, route the cyclic frames by COB-ID to ``routes``, and
        receive on a Notifier."""
        cfg = self.config
        bus = self._factory(bool(cfg.can_log)) if self._factory is not None else open_bus(cfg)
        self.bus = bus
        self.network = _CountingNetwork(self.counters, bus)
        self._routes = routes
        self._lost = False
        if cfg.can_log and self._logger is None:
            try:
                self._logger = can.Logger(cfg.can_log)
            except (OSError, ValueError) as exc:
                bus.shutdown()
                self.bus = None
                raise MasterError(f"can_log: cannot write {cfg.can_log!r}: {exc}") from exc
        self._listeners = [LogForward(self._logger)] if self._logger is not None else []
        self.start_notifier()

    def node(self, node_id: int, sdo_timeout: float) -> canopen.RemoteNode:
        """A canopen node on the open bus (SDO, NMT), one try per SDO request of ``sdo_timeout`` s."""
        assert self.network is not None
        node = canopen.RemoteNode(node_id, canopen.ObjectDictionary())
        node.sdo.RESPONSE_TIMEOUT = sdo_timeout
        node.sdo.MAX_RETRIES = 1
        self.network.add_node(node)
        return node

    def add_listener(self, listener: can.Listener) -> None:
        """Another receiver of every frame the link receives until it is opened again (after the dispatch)."""
        self._listeners.append(listener)

    def close(self) -> None:
        """Stop receiving and close the bus (the CAN log stays open: :meth:`close_log`)."""
        self.stop_notifier()
        if self.network is not None:
            for node_id in list(self.network.nodes):
                with contextlib.suppress(Exception):
                    del self.network[node_id]
            self.network = None
        if self.bus is not None:
            with contextlib.suppress(Exception):
                self.bus.shutdown()
            self.bus = None

    def close_log(self) -> None:
        if self._logger is not None:
            with contextlib.suppress(Exception):
                self._logger.stop()
            self._logger = None

    def start_notifier(self) -> None:
        """Receive on a python-can Notifier thread (SDO, NMT, EMCY, the log) while no cycle runs."""
        with self._notifier_lock:
            if self.bus is not None and self._notifier is None:
                self._notifier = can.Notifier(self.bus, [_Dispatch(self), *self._listeners], timeout=0.05)

    def stop_notifier(self) -> None:
        """Stop the Notifier thread (the cycle receives itself while it runs)."""
        with self._notifier_lock:
            notifier, self._notifier = self._notifier, None
        if notifier is not None:
            with contextlib.suppress(Exception):
                notifier.stop(timeout=1.0)

    def lost(self, why: str) -> None:
        """The bus is lost (``on_lost``); sends failing from now on are not the last error any more."""
        self._lost = True
        self._on_lost(why)

    # ---------------------------------------------------------------------------------- receive

    def dispatch(self, msg: can.Message) -> bool:
        """One received frame to its handler by COB-ID, or to canopen (SDO, NMT); the handler's verdict."""
        if not msg.is_rx:          # our own frame reflected for the log
            return False
        if msg.is_error_frame:
            if msg.arbitration_id & CAN_ERR_BUSOFF:
                self.counters.bus_off += 1
                self.lost("bus-off")
            return False
        c = self.counters
        c.rx_frames += 1
        dlc = msg.dlc                       # frame_bits(min(dlc, 8), ...), its table looked up here
        c.rx_bits += (_BITS_11[dlc if dlc < 8 else 8] if type(dlc) is int and dlc >= 0 and not msg.is_extended_id
                      else frame_bits(min(dlc, 8), msg.is_extended_id))
        if msg.is_remote_frame:
            return False
        cob = msg.arbitration_id
        handler = self._routes.get(cob)
        if handler is not None:
            return handler(msg.data, msg.timestamp)
        network = self.network
        if network is not None:
            network.notify(cob, msg.data, msg.timestamp)
        return False

    def receive_until(self, deadline: float, complete: bool = False) -> bool:
        """Receive and dispatch frames until ``deadline`` (perf_counter s) or, with ``complete``, until a
        handler says the frames awaited have all come; whether they had."""
        bus = self.bus
        dispatch = self.dispatch
        listeners = self._listeners
        while True:
            remaining = deadline - time.perf_counter()
            if remaining <= 0.0 or bus is None:
                return False
            try:
                msg = bus.recv(remaining)
            except (can.CanError, OSError, ValueError) as exc:
                self.counters.receive_errors += 1
                self.lost(f"receive failed: {exc}")
                return False
            if msg is not None:
                try:
                    done = dispatch(msg)
                    for listener in listeners:
                        listener.on_message_received(msg)
                except Exception as exc:   # as the Notifier's on_error: a receive path that fails is a lost bus
                    self.counters.receive_errors += 1
                    self.lost(f"handling a received frame failed: {type(exc).__name__}: {exc}")
                    return False
                if done and complete:
                    return True

    # ------------------------------------------------------------------------------------- send

    def send(self, msg: can.Message) -> bool:
        """Send ``msg`` (counted); whether it went out (a failure is counted and noted)."""
        bus = self.bus
        if bus is None:
            return False
        try:
            with self._send_lock:
                bus.send(msg)
        except (can.CanError, OSError, ValueError) as exc:
            self.counters.send_failures += 1
            if not self._lost:
                self._reporter.note(f"send failed: {exc}")
            return False
        c = self.counters
        c.tx_frames += 1
        dlc = msg.dlc
        c.tx_bits += (_BITS_11[dlc] if type(dlc) is int and 0 <= dlc <= 8 and not msg.is_extended_id
                      else frame_bits(dlc, msg.is_extended_id))
        return True
