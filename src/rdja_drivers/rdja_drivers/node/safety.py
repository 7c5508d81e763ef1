"""The driver node's safety parameters, its ``safety`` diagnostic and the stamp check of commands (the ROS
side of :mod:`rdja_drivers.safety`).

Parameters of ``can_motor_driver`` (read-only: set at start with ``-p`` or ``--params-file``; a value out of
its range stops the start with a message naming it):

================================  =======  ==========================================================
``stop_reaction``                 hold     timing, limit and controller-loss stops: ``hold`` (category 2,
                                           the drives hold position; in torque mode also from the first
                                           enable until the first command) or ``limp`` (category 0, power
                                           off; zero torque before the first command)
``fault_reaction``                limp     drive faults (EMCY, Fault, a drive that stopped answering)
``watchdog_max_age``              10       a new command answering a sample up to this many SYNCs old is fresh
``watchdog_warn_cycles``          5        consecutive SYNCs without a fresh command: warning (a burst)
``watchdog_stop_cycles``          20       consecutive SYNCs without a fresh command: stop (libfranka: 20)
``watchdog_window``               1000     SYNCs of the sliding window of the fresh share
``watchdog_warn_fresh``           0.9      fresh share in the window below which: warning
``watchdog_min_fresh``            0.5      fresh share in the window below which: stop
``watchdog_take_over_cycles``     200      SYNCs after a recovery's hold ended that are a take-over (0: none)
``watchdog_take_over_max_age``    5        in a take-over, a command older than this holds the drives again
``soft_limit_margin``             0.05     soft limits this fraction of each URDF range inside the hard ones
``limit_brake_time``              0.01 s   a position that would pass its hard limit within this plus the
                                           measured latency (at most 0.03 s), at its speed, stops now
``enforce_limits``                true     check the URDF limits on every sample
================================  =======  ==========================================================
"""

from __future__ import annotations

import time
from typing import Any

from diagnostic_msgs.msg import DiagnosticStatus
from rcl_interfaces.msg import IntegerRange, ParameterDescriptor
from rclpy.node import Node

from rdja_drivers.safety.stop import REACTIONS, stamp_reason
from rdja_drivers.safety.supervisor import SafetyConfig, SafetySnapshot, hold_text
from rdja_drivers.safety.watchdog import WatchdogConfig
from rdja_msgs_py.conversions import diagnostic_status
from rdja_msgs_py.drive_status import hold_values, safety_status_name
from rdja_msgs_py.node_support import StartupError, descriptor

__all__ = ["STAMP_MAX_AGE", "STAMP_MAX_AHEAD", "command_stamp_reason", "declare_safety", "safety_status"]

#: Commands stamped more than this before the driver's clock (or command_timeout, if longer), or this far
#: ahead of it, are refused, s.
STAMP_MAX_AGE = 1.0
STAMP_MAX_AHEAD = 0.5


def command_stamp_reason(stamp_ns: int, now: float, command_timeout: float, lockstep: bool) -> str:
    """Why a command stamped ``stamp_ns`` is refused at the driver's time ``now`` (s); "" if it is not.

    In lockstep a stamp of the simulated time (a controller answering a sample) or of the wall clock (an
    open-loop publisher without ``use_sim_time``) is accepted; one that is neither is refused."""
    max_age = max(STAMP_MAX_AGE, command_timeout)
    why = stamp_reason(stamp_ns * 1e-9, now, max_age, STAMP_MAX_AHEAD, wall_clock=not lockstep)
    if why and lockstep and not stamp_reason(stamp_ns * 1e-9, time.time(), max_age, STAMP_MAX_AHEAD,
                                             wall_clock=True):
        return ""
    return why


def _int(node: Node, name: str, default: int, low: int, high: int, text: str) -> int:
    d = ParameterDescriptor(description=text, read_only=True,
                            integer_range=[IntegerRange(from_value=low, to_value=high, step=0)])
    return int(node.declare_parameter(name, default, d).value)


def _float(node: Node, name: str, default: float, low: float, high: float, text: str) -> float:
    return float(node.declare_parameter(name, default, descriptor(text, low=low, high=high, read_only=True)).value)


def _reaction(node: Node, name: str, default: str, text: str) -> str:
    value = str(node.declare_parameter(name, default, descriptor(
        text, read_only=True, constraints=f"one of {', '.join(REACTIONS)}")).value)
    if value not in REACTIONS:
        raise StartupError(f"{name} must be one of {', '.join(REACTIONS)}, got {value!r}")
    return value


def declare_safety(node: Node) -> SafetyConfig:
    """Declare the safety parameters on the driver node; the configuration they give (StartupError if
    they do not fit together)."""
    wd = WatchdogConfig(
        max_age=_int(node, "watchdog_max_age", 10, 0, 1000,
                     "Timing watchdog: a new command answering a sample up to this many SYNCs old is fresh "
                     "(late but steady); an older one, none new, or a SYNC the cycle never sent (a stall) "
                     "is missing."),
        warn_cycles=_int(node, "watchdog_warn_cycles", 5, 1, 10_000,
                         "Timing watchdog: consecutive SYNCs without a fresh command that warn (a burst)."),
        stop_cycles=_int(node, "watchdog_stop_cycles", 20, 2, 10_000,
                         "Timing watchdog: consecutive SYNCs without a fresh command that stop the drives."),
        window=_int(node, "watchdog_window", 1000, 10, 100_000,
                    "Timing watchdog: SYNCs of the sliding window over which the fresh share is taken."),
        warn_fresh=_float(node, "watchdog_warn_fresh", 0.9, 0.0, 1.0,
                          "Timing watchdog: fresh share of the window below which it warns."),
        min_fresh=_float(node, "watchdog_min_fresh", 0.5, 0.0, 1.0,
                         "Timing watchdog: fresh share of the window below which it stops the drives."),
        take_over_cycles=_int(node, "watchdog_take_over_cycles", 200, 0, 100_000,
                              "Timing watchdog: SYNCs after the hold of a recovery ended that are judged as a "
                              "take-over (0: none)."),
        take_over_max_age=_int(node, "watchdog_take_over_max_age", 5, 0, 1000,
                               "Timing watchdog: in a take-over, a command answering a sample older than this "
                               "many SYNCs holds the drives again until a fresh command; at most "
                               "watchdog_max_age."))
    config = SafetyConfig(
        watchdog=wd,
        stop_reaction=_reaction(node, "stop_reaction", "hold",
                                "Stop of timing, limit and controller-loss faults: hold (category 2, the drives "
                                "hold position with their own loop; in torque mode also from the first enable "
                                "until the first command) or limp (category 0, power off; zero torque before "
                                "the first command)."),
        fault_reaction=_reaction(node, "fault_reaction", "limp",
                                 "Stop of drive faults (EMCY, Fault, a drive that stopped answering): limp "
                                 "(category 0) or hold."),
        soft_limit_margin=_float(node, "soft_limit_margin", 0.05, 0.0, 0.5,
                                 "Soft limits lie this fraction of each URDF range inside the hard limits; torque "
                                 "pushing further out there is cut."),
        brake_time=_float(node, "limit_brake_time", 0.01, 0.0, 1.0,
                          "s: a position that would pass its URDF limit within this time plus the driver's measured "
                          "latency (at most 0.03 s) at its speed stops now."),
        limits=bool(node.declare_parameter("enforce_limits", True, descriptor(
            "Check the URDF position, velocity and effort limits on every sample.", read_only=True)).value))
    try:
        config.check()
    except ValueError as exc:
        raise StartupError(f"safety parameters: {exc}") from exc
    return config


def safety_status(driver: str, node: str, hw_id: str, fault: str, halted: bool, enabled: bool, lifecycle: str,
                  s: SafetySnapshot, config: SafetyConfig) -> DiagnosticStatus:
    """The ``<driver>: safety`` status: a stop (ERROR, cause and figures), a hold after recovery, a watchdog
    warning; the hold's values as :mod:`rdja_msgs_py.drive_status` defines them (``node``: the driver's fully
    qualified node name)."""
    if fault:
        level, msg = "error", f"fault stop: {fault}"
        if s.overload and s.overload != fault:
            msg += f"; {s.overload}"
    elif s.overload:
        level, msg = "error", s.overload
    elif halted:
        level, msg = "warn", "halted (quick stop)"
    elif s.holding and s.startup:
        level, msg = "ok", hold_text(startup=True)
    elif s.holding:
        level, msg = "warn", "holding: waiting for a fresh command (answering a sample after the recovery)"
    elif s.warning:
        level, msg = "warn", s.warning
    else:
        level, msg = "ok", "no fault"
    values: dict[str, Any] = {
        **hold_values(fault, halted, s.holding, config.stop_reaction, node), "enabled": enabled,
        "lifecycle": lifecycle, "fault_reaction": config.fault_reaction,
        "watchdog_observed": s.observed, "watchdog_on_time": s.on_time, "watchdog_late": s.late,
        "watchdog_missing": s.missing, "watchdog_consecutive": s.consecutive, "watchdog_longest": s.longest,
        "watchdog_bursts": s.bursts, "watchdog_fresh_percent": 100.0 * s.fresh_share,
        "watchdog_last_age": s.last_age, "watchdog_stop_cycles": config.watchdog.stop_cycles,
        "limit_cuts": s.limit_cuts, "limit_latency_ms": 1e3 * s.latency, "overload": s.overload or "none"}
    return diagnostic_status(safety_status_name(driver), hw_id, level, msg, values)
