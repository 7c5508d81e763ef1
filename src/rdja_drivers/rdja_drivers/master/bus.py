"""The python-can side of the master: which bus to open, its errors, the CAN log, the cycle thread's priority."""

from __future__ import annotations

import contextlib
import ctypes
import os
import threading
from dataclasses import dataclass

import can

__all__ = ["CAN_ERR_BUSOFF", "BusConfig", "LogForward", "MasterError", "open_bus", "raise_priority",
           "set_timer_slack"]

CAN_ERR_BUSOFF = 0x00000040       # SocketCAN error class in the error frame's id


class MasterError(RuntimeError):
    """The bus or a drive could not be brought to the requested state; the message says which and why."""


@dataclass(frozen=True)
class BusConfig:
    """Which python-can bus to open."""

    interface: str = "virtual"
    channel: str = "can0"
    bitrate: int = 1_000_000
    can_log: str = ""


def open_bus(cfg: BusConfig) -> can.BusABC:
    """Open the bus of ``cfg`` (receiving its own frames for the CAN log); MasterError if it cannot."""
    log = bool(cfg.can_log)
    try:
        if cfg.interface == "virtual":
            return can.Bus(interface=cfg.interface, channel=cfg.channel, receive_own_messages=log)
        return can.Bus(interface=cfg.interface, channel=cfg.channel, receive_own_messages=log,
                       bitrate=cfg.bitrate)
    except (can.CanError, OSError, ValueError, ImportError) as exc:
        raise MasterError(f"cannot open CAN interface {cfg.interface!r} channel {cfg.channel!r}: {exc}") from exc


class LogForward(can.Listener):
    """Hands frames to the CAN log; it outlives the notifiers of re-initialisations (stop is a no-op)."""

    def __init__(self, writer: can.Listener) -> None:
        self.writer = writer

    def on_message_received(self, msg: can.Message) -> None:
        self.writer.on_message_received(msg)

    def stop(self) -> None:
        pass


def set_timer_slack(ns: int) -> None:
    """Linux: wake sleeping threads within ``ns`` of their deadline (the default slack is 50 µs)."""
    with contextlib.suppress(Exception):
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(29, ctypes.c_ulong(ns), 0, 0, 0)   # PR_SET_TIMERSLACK


def raise_priority(nice: int) -> int:
    """Give the calling thread the scheduling weight of ``nice`` (Linux, where permitted); the nice it has."""
    tid = threading.get_native_id()
    with contextlib.suppress(OSError, AttributeError):
        os.setpriority(os.PRIO_PROCESS, tid, nice)
    try:
        return os.getpriority(os.PRIO_PROCESS, tid)
    except (OSError, AttributeError):
        return 0
