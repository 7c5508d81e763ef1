"""/diagnostics of ``can_motor_driver``: bus, cycle, commands, safety, one status per drive, the simulation.

Published from a thread of its own: every ``diagnostic_period``, and at once on an event (a fault, a
timeout, a service call: :meth:`DriverDiagnostics.wake`), without holding up the CAN cycle or the receive
path that reported it. Each time the commands status looks at the graph for the command topic's
publishers: one that is not the driver's controller (:func:`rdja_drivers.node.command_source.foreign_publishers`)
makes it a WARN that names them (values ``publishers``, ``foreign_publishers``), and a log line when they
change; a second node of the driver's name in the graph (another stack on this domain that neither driver
saw at its start) makes it an ERROR (value ``nodes_of_this_name``), logged once.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticStatus

from rdja_drivers.hardware import HardwareSpec
from rdja_drivers.master import Cia402Master, MasterStatus
from rdja_drivers.node.graph_watch import GraphWatch
from rdja_drivers.node.parameters import NODE_NAME, DriverParameters
from rdja_drivers.node.safety import safety_status
from rdja_drivers.node.shared import Publishing, Refusals
from rdja_drivers.safety.supervisor import SafetyConfig
from rdja_msgs_py.conversions import diagnostic_array, diagnostic_status

if TYPE_CHECKING:
    from rdja_drivers.node.simulation import SimulationHost

__all__ = ["DriverDiagnostics"]


class DriverDiagnostics:
    """The diagnostics of one driver node and the thread that publishes them."""

    #: Below this fraction of commands applied on time the loop delay is one SYNC longer than a controller
    #: assumes by default (impedance_controller lead_cycles 1.5): warn.
    ON_TIME_WARN = 0.9

    def __init__(self, publisher: Any, *, p: DriverParameters, hw: HardwareSpec, safety: SafetyConfig,
                 master: Callable[[], Cia402Master | None], lifecycle: Callable[[], str],
                 command_timeout: Callable[[], float], refusals: Refusals, publishing: Publishing,
                 simulation: SimulationHost | None, graph: GraphWatch, qualified_name: str) -> None:
        """``publisher``: of /diagnostics; ``master``, ``lifecycle`` and ``command_timeout``: the driver's
        master (None while unconfigured), its lifecycle state and its command timeout (s), now; ``graph``:
        what the graph shows around the driver; ``qualified_name``: the driver's fully qualified node name."""
        self.name = NODE_NAME
        self._pub = publisher
        self._p = p
        self._hw = hw
        self._safety = safety
        self._master = master
        self._lifecycle = lifecycle
        self._command_timeout = command_timeout
        self._refusals = refusals
        self._publishing = publishing
        self._simulation = simulation
        self._lock = threading.Lock()
        self._last = (time.monotonic(), time.process_time(), 0, 0)
        self._load = 0.0
        self._cpu = 0.0
        self._on_time_seen = (0, 0)     # (on time, late) at the last diagnostics
        self._on_time = math.nan        # fraction of the commands applied on time since then
        self._graph = graph
        self._qualified_name = qualified_name
        self._wake = threading.Event()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, name="diagnostics", daemon=True)
        self._thread.start()

    def wake(self) -> None:
        """Publish now (an event worth showing at once)."""
        self._wake.set()

    def stop(self) -> None:
        """End the publishing thread."""
        self._stop.set()
        self._wake.set()
        if self._thread is not threading.current_thread():
            self._thread.join(timeout=2.0)

    def _loop(self) -> None:
        while not self._stop.is_set():
            self._wake.wait(self._p.diagnostic_period)
            self._wake.clear()
            if self._stop.is_set():
                return
            self.publish()

    def publish(self) -> None:
        publishing = self._publishing
        if not publishing.on:
            return
        with self._lock:
            try:
                statuses = self.statuses()
                master = self._master()
                stamp = master.now if (master is not None and self._p.lockstep) else time.time()
                ns = round(stamp * 1e9)
                self._pub.publish(diagnostic_array(Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000),
                                                   statuses))
            except Exception:
                publishing.stop()

    def statuses(self) -> list[DiagnosticStatus]:
        hw_id = self._hw.name
        master = self._master()
        name = f"{self.name}: "
        if master is None:
            lifecycle = self._lifecycle()
            return [diagnostic_status(name + "bus", hw_id, "warn" if lifecycle != "finalized" else "stale",
                                      f"bus down ({lifecycle})",
                                      {"interface": self._p.interface, "channel": self._p.channel,
                                       "lifecycle": lifecycle})]
        st = master.status()
        now, cpu = time.monotonic(), time.process_time()
        t0, c0, bits0, _ = self._last
        bits = st.tx_bits + st.rx_bits
        if now - t0 > 0.05:
            self._load = (bits - bits0) / (now - t0) / self._p.bitrate
            self._cpu = (cpu - c0) / (now - t0)
            self._last = (now, cpu, bits, 0)
        out = [self._bus_status(st, hw_id), self._cycle_status(st, hw_id), self._command_status(st, hw_id),
               self._safety_status(st, hw_id)]
        for d in st.drives:
            level = "error" if d.state in ("fault", "fault reaction active") else (
                "ok" if d.at_target or not st.enabled else "warn")
            out.append(diagnostic_status(
                name + f"drive {d.name}", hw_id, level, d.state,
                {"node_id": d.node_id, "state": d.state, "statusword": f"0x{d.statusword:04X}", "target": d.target,
                 "last_emcy": d.emcy or "none", "emcy_count": d.emcy_count, "missing_tpdo": d.missing_tpdo,
                 "error_code": d.error_code or "none", "hold": d.hold or "quick stop", "homing": d.homing,
                 "heartbeat_age": d.heartbeat_age,
                 "position": d.position, "velocity": d.velocity, "effort": d.effort}))
        simulation = self._simulation
        sim = simulation.sim if simulation is not None else None
        if simulation is not None and sim is not None:
            out.append(diagnostic_status(
                name + "simulation", hw_id, "error" if sim.error else "ok",
                sim.error or ("lockstep" if self._p.lockstep else "wall clock"),
                {"running": simulation.running, "plant": sim.plant_name, "time": sim.now(),
                 "syncs": sim.syncs, "frames_in": sim.frames_in,
                 "frames_out": sim.frames_out, "stalls_skipped": sim.stalls, "time_skipped": sim.skipped,
                 "late_frames": sim.late_frames, "syncs_unanswered_late": sim.unanswered}))
        return out

    def _bus_status(self, st: MasterStatus, hw_id: str) -> DiagnosticStatus:
        p = self._p
        level = "ok" if st.bus_state == "up" and st.cycle_running else (
            "warn" if st.bus_state == "configuring" else "error")       # (a bring-up under way is no error)
        msg = {"up": "bus up", "recovering": "bus lost: re-initialising", "killed": "master cycle killed (debug)",
               "down": "bus down", "configuring": "configuring: bringing the bus up"}.get(st.bus_state, st.bus_state)
        if level == "ok" and st.send_failures:
            msg += f" ({st.send_failures} send failures)"
        return diagnostic_status(f"{self.name}: bus", hw_id, level, msg, {
            "interface": p.interface, "channel": p.channel, "bitrate": p.bitrate, "bus_state": st.bus_state,
            "tx_frames": st.tx_frames, "rx_frames": st.rx_frames, "bus_load": self._load,
            "bus_load_percent": 100.0 * self._load, "send_failures": st.send_failures,
            "receive_errors": st.receive_errors, "bus_off": st.bus_off,
            "reinitialisations": st.reinitialisations, "malformed_frames": st.malformed_frames,
            "last_error": st.last_error or "none", "can_log": p.can_log or "none"})

    def _cycle_status(self, st: MasterStatus, hw_id: str) -> DiagnosticStatus:
        T = self._p.sync_period
        level = "ok" if st.cycle_running else ("warn" if st.bus_state == "configuring" else "error")
        if level == "ok" and st.cycles and st.period_p99 > T + 0.2e-3:
            level = "warn"
        stopped = " (not started yet: configuring)" if st.bus_state == "configuring" else " (stopped)"
        return diagnostic_status(f"{self.name}: cycle", hw_id, level,
                                 f"SYNC every {T * 1e3:g} ms" + ("" if st.cycle_running else stopped), {
            "sync_period": T, "lockstep": self._p.lockstep, "cycles": st.cycles,
            "missed_cycles": st.missed_cycles,
            "late_tpdo": st.late_tpdo, "period_p50_ms": 1e3 * st.period_p50, "period_p99_ms": 1e3 * st.period_p99,
            "period_max_ms": 1e3 * st.period_max, "cpu_percent": 100.0 * self._cpu, "cycle_nice": st.cycle_nice})

    def _command_status(self, st: MasterStatus, hw_id: str) -> DiagnosticStatus:
        stop = {"hold": "drives holding position", "limp": "drives powered off"}[self._safety.stop_reaction]
        on0, late0 = self._on_time_seen
        on, late = st.commands_on_time - on0, st.commands_late - late0
        if on < 0 or late < 0:              # a new master (configured again) counts from zero
            on, late = st.commands_on_time, st.commands_late
        self._on_time_seen = (st.commands_on_time, st.commands_late)
        self._on_time = on / (on + late) if on + late else math.nan
        if not st.enabled:
            level, msg = "ok", "drives not enabled"
        elif st.command_state == "fresh" and self._on_time < self.ON_TIME_WARN:
            level, msg = "warn", (f"commands fresh but {self._on_time:.0%} on time: the others answer older "
                                  "samples, so the loop delay is longer than one SYNC (a host too slow for this "
                                  "period; or make the controller's lead_cycles one SYNC longer)")
        elif st.command_state == "fresh":
            level, msg = "ok", "commands fresh"
        elif st.command_state == "stale":
            level, msg = "warn", f"command timeout: {stop}"
        else:   # before the first command: what the drives do then (the stop reaction acts on a lost one)
            level, msg = "ok", ("no command yet: drives holding position" if self._hw.mode == "csp"
                                or st.safety.startup else "no command yet: zero torque until the first command")
        graph = self._graph
        publishers, foreign = graph.command_publishers()
        if foreign and level == "ok":
            level, msg = "warn", graph.foreign_text(foreign)
        namesakes = graph.namesakes()
        if namesakes > 1:
            level, msg = "error", graph.namesake_text(namesakes)
        return diagnostic_status(f"{self.name}: commands", hw_id, level, msg, {
            "state": st.command_state, "commands": st.commands, "on_time": st.commands_on_time,
            "late": st.commands_late,
            "on_time_percent": 100.0 * self._on_time, "refused": self._refusals.count,
            "last_refused": self._refusals.last or "none", "timeouts": st.command_timeouts,
            "take_overs_lost": st.take_overs_lost, "command_timeout": self._command_timeout(), "limited": st.limited,
            "publishers": publishers, "foreign_publishers": ", ".join(foreign) or "none",
            "nodes_of_this_name": namesakes})

    def _safety_status(self, st: MasterStatus, hw_id: str) -> DiagnosticStatus:
        fault = st.fault
        if fault:                     # the faulted drives' statuswords and error codes beside the cause
            faulted = [f"{d.name}: {d.state}, statusword 0x{d.statusword:04X}, "
                       + (f"error code {d.error_code}" if d.error_code else f"last {d.emcy}" if d.emcy else "no EMCY")
                       for d in st.drives if d.state in ("fault", "fault reaction active")]
            if faulted:
                fault += f" ({'; '.join(faulted)})"
        return safety_status(self.name, self._qualified_name, hw_id, fault, st.halted, st.enabled,
                             self._lifecycle(), st.safety, self._safety)
