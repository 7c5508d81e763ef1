"""The parameters of ``can_motor_driver``: their descriptors (ranges, read-only) and their validation."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from rcl_interfaces.msg import IntegerRange, ParameterDescriptor
from rclpy.node import Node

from rdja_description.params import ParameterError
from rdja_drivers.hardware import DEFAULT_SYNC_PERIOD, hardware_sync_period
from rdja_drivers.master.timing import MasterTiming
from rdja_msgs_py.node_support import DISCOVERY_WAIT, StartupError, descriptor, float_reason

__all__ = ["LOG_SUFFIXES", "NODE_NAME", "DriverParameters", "declare_parameters", "timeout_reason"]

#: The node's name.
NODE_NAME = "can_motor_driver"

#: command_timeout is at least this many SYNC periods (a shorter one stops on ordinary jitter).
MIN_TIMEOUT_SYNCS = 10

#: Log formats python-can's Logger writes, by file extension.
LOG_SUFFIXES = (".asc", ".blf", ".csv", ".db", ".log", ".mf4", ".trc", ".txt")


@dataclass(frozen=True)
class DriverParameters:
    """The read-only parameters, as declared at start (``command_timeout`` is the start value)."""

    hardware_name: str
    interface: str
    channel: str
    bitrate: int                  # bit/s
    simulate: bool
    sim_plant: str                # the simulated plant's own mechanism file; "": the hardware's parameter set
    sync_period: float            # s
    command_timeout: float        # s
    can_log: str
    autostart: bool
    lockstep: bool
    lockstep_wait: float          # s, wall clock
    lockstep_rate: float          # maximum real-time factor in lockstep (0: none)
    diagnostic_period: float      # s
    discovery_wait: float         # s from rclpy's init spent looking for another driver of this name
    timing: MasterTiming          # the master's timeouts and heartbeats


def declare_parameters(node: Node) -> DriverParameters:
    """Declare the node's parameters; StartupError if their combination cannot run."""
    d = node.declare_parameter
    hardware_name = str(d("hardware", "nagai2011", descriptor(
        "Hardware file: a preset of rdja_drivers (nagai2011: RDJ-DA, 2 drives, CST; salvucci2013: 1m2b arm, "
        "3 drives, CSP; salvucci2013_4m: 4m arm, 4 drives, CSP) or a YAML path.", read_only=True)).value)
    try:
        sync_default = hardware_sync_period(hardware_name)
    except ParameterError:           # (the driver names the file's error when it loads it)
        sync_default = DEFAULT_SYNC_PERIOD
    p = DriverParameters(
        hardware_name=hardware_name,
        interface=str(d("can_interface", "virtual", descriptor(
            "python-can interface: socketcan on hardware, virtual in simulation.", read_only=True)).value),
        channel=str(d("can_channel", "can0", descriptor(
            "python-can channel (e.g. can0).", read_only=True)).value),
        bitrate=int(d("bitrate", 1_000_000, ParameterDescriptor(
            description="CAN bitrate, bit/s (the bus load is reported against it).", read_only=True,
            integer_range=[IntegerRange(from_value=10_000, to_value=1_000_000, step=0)])).value),
        simulate=bool(d("simulate", False, descriptor(
            "Host the simulated CiA 402 drives and plant in this process (on the virtual bus).",
            read_only=True)).value),
        sim_plant=str(d("sim_plant", "", descriptor(
            "Simulation only: the simulated plant's own mechanism file, a preset of rdja_description (realistic) "
            "or a YAML path in the parameter sets' format plus an optional nonideal section (friction, torque "
            "gains, encoder noise); empty: the plant is the model, the hardware's parameter set.",
            read_only=True)).value),
        sync_period=float(d("sync_period", sync_default, descriptor(
            "SYNC period, s (default: the hardware file's, 1 ms unless it says).", low=0.0005, high=0.1,
            read_only=True)).value),
        command_timeout=float(d("command_timeout", 0.1, descriptor(
            "Seconds without a fresh command before the drives are stopped (stop_reaction: hold position, or "
            f"limp); at least {MIN_TIMEOUT_SYNCS} SYNC periods.", low=0.01, high=10.0)).value),
        can_log=str(d("can_log", "", descriptor(
            "File to log every CAN frame to (python-can Logger, format by extension: .asc, .blf, .log, ...); "
            "empty: none.", read_only=True)).value),
        autostart=bool(d("autostart", True, descriptor(
            "Configure and activate at start.", read_only=True)).value),
        lockstep=bool(d("lockstep", False, descriptor(
            "Simulation only: advance the plant one SYNC period per cycle as fast as the graph answers, and "
            "publish /clock.", read_only=True)).value),
        lockstep_wait=float(d("lockstep_wait", 0.1, descriptor(
            "Lockstep: wall-clock seconds to wait after each state for the command answering it (while commands "
            "come; an answer to an earlier state waits 0.02 s more for it).",
            low=0.001, high=10.0,
            read_only=True)).value),
        lockstep_rate=float(d("lockstep_rate", 0.0, descriptor(
            "Lockstep: the largest real-time factor (simulated s per wall-clock s) the cycle may run at, so that "
            "observers in other processes (a bag recorder) keep up; 0: as fast as the graph answers.",
            low=0.0, high=100.0, read_only=True)).value),
        diagnostic_period=float(d("diagnostic_period", 0.5, descriptor(
            "Seconds between /diagnostics messages.", low=0.05, high=60.0, read_only=True)).value),
        discovery_wait=float(d("discovery_wait", DISCOVERY_WAIT, descriptor(
            "Seconds from the start in which the driver looks for another node of its name on the domain and "
            "refuses to start beside it (a second stack); the default covers one Fast DDS announcement period "
            "(3 s) and a loaded host's delays; 0: one look only.", low=0.0, high=60.0, read_only=True)).value),
        timing=_declare_timing(node))
    _check_startup(p)
    return p


def _declare_timing(node: Node) -> MasterTiming:
    """The master's timeouts and heartbeats (StartupError if they do not fit together)."""
    d = node.declare_parameter
    t = MasterTiming()

    def integer(name: str, default: int, low: int, high: int, text: str) -> int:
        return int(d(name, default, ParameterDescriptor(
            description=text, read_only=True,
            integer_range=[IntegerRange(from_value=low, to_value=high, step=0)])).value)

    timing = MasterTiming(
        sdo_timeout=float(d("sdo_timeout", t.sdo_timeout, descriptor(
            "Seconds each SDO request (bring-up, holds, homing) waits for the drive's answer.", low=0.001,
            high=60.0, read_only=True)).value),
        sdo_retries=integer("sdo_retries", t.sdo_retries, 1, 100,
                            "Tries of each SDO request before the step fails, naming the drive, the object and the "
                            "time it waited."),
        state_timeout=float(d("state_timeout", t.state_timeout, descriptor(
            "Seconds every drive is given to reach a CiA 402 state (enable, halt, disable, ~/recover) or a mode "
            "of operation (0x6061 read back) before the step fails, naming the drives and their statuswords.",
            low=0.01, high=600.0, read_only=True)).value),
        bringup_retries=integer("bringup_retries", t.bringup_retries, 0, 100,
                                "Bring-ups tried again (0.5 s apart) after a failed one at configure (drives still "
                                "booting)."),
        heartbeat_period=float(d("heartbeat_period", t.heartbeat_period, descriptor(
            "Drives' heartbeat producer time, s (0x1017), monitored by the master, and the master's own heartbeat "
            "the drives watch (0x1016: heartbeat_factor x this), so that they stop by themselves when the master "
            "dies; 0: off.", low=0.0, high=65.535, read_only=True)).value),
        heartbeat_factor=float(d("heartbeat_factor", t.heartbeat_factor, descriptor(
            "A heartbeat overdue by this many heartbeat periods is lost: the drive's, a fault stop naming it; the "
            "master's, each drive's own heartbeat event.", low=1.5, high=100.0, read_only=True)).value))
    try:
        timing.check()
    except ValueError as exc:
        raise StartupError(str(exc)) from exc
    return timing


def _check_startup(p: DriverParameters) -> None:
    if p.simulate and p.interface != "virtual":
        raise StartupError(f"simulate:=true hosts the drives on python-can's virtual bus; can_interface must "
                           f"be 'virtual', got {p.interface!r}")
    if p.lockstep and not p.simulate:
        raise StartupError("lockstep:=true advances the simulated plant: it needs simulate:=true")
    if p.sim_plant and not p.simulate:
        raise StartupError(f"sim_plant:={p.sim_plant} is the simulated plant's mechanism: it needs simulate:=true")
    if p.can_log and not p.can_log.lower().endswith(LOG_SUFFIXES):
        raise StartupError(f"can_log: {p.can_log!r} has no log format python-can writes "
                           f"({', '.join(LOG_SUFFIXES)})")
    why = timeout_reason(p.command_timeout, p.sync_period)
    if why:
        raise StartupError(why)


def timeout_reason(value: Any, sync_period: float) -> str | None:
    """Why ``value`` cannot be the command_timeout with SYNC every ``sync_period`` s (None: it can)."""
    why = float_reason("command_timeout", value, low=0.01, high=10.0, unit="s")
    if why:
        return why
    low = MIN_TIMEOUT_SYNCS * sync_period
    if float(value) < low:
        return (f"command_timeout = {float(value):g} s must be at least {MIN_TIMEOUT_SYNCS} SYNC periods "
                f"({low:g} s)")
    return None
