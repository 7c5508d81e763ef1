"""The services of ``can_motor_driver`` (std_srvs/Trigger, as ros2_canopen names them).

``~/init`` brings the chain up from whatever state (configure, home the drives that need it, activate,
restart a stopped simulation, re-initialise a lost or killed bus or one with a drive that rebooted, reset
faults), ``~/halt`` quick-stops every drive (hold position) until
``~/recover``, ``~/recover`` restarts a stopped simulation, re-initialises a lost bus, or resets faults and
re-enables every drive. Both answer with every drive's state, and fail unless all run (operation enabled,
or holding until a fresh command after the recovery) with no fault stop latched and the simulation alive.

Neither enables the drives while a joint is beyond its hard URDF position limits (after an overload the
RDJ-DA's output rests on its end stop, actuator 1 far past its range): the answer says which and where, and
the drives are powered off instead (limp, :meth:`~rdja_drivers.master.Cia402Master.disable`), so that the
joint can be moved back inside by hand, without a motor driving it from where no limit check can guard
the motion; a ``~/recover`` once every joint is inside enables them as usual (holding where they are).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Any

from std_srvs.srv import Trigger

from rdja_drivers.master import Cia402Master, MasterError
from rdja_drivers.safety.supervisor import hold_text

if TYPE_CHECKING:
    from rdja_drivers.node.simulation import SimulationHost

__all__ = ["DriverServices"]



class DriverServices:
    """``~/init``, ``~/halt`` and ``~/recover`` of one driver node."""

    def __init__(self, create_service: Callable[..., Any], *, master: Callable[[], Cia402Master | None],
                 lifecycle: Callable[[], str], start: Callable[[bool], bool], wake: Callable[[], None], logger: Any,
                 simulation: SimulationHost | None) -> None:
        """``create_service``: the node's (the services are its); ``master``, ``lifecycle``: the driver's
        master (None while unconfigured) and lifecycle state, now; ``start(home)``: configure (home the drives
        that need it) and activate, whether the drives are enabled; ``wake``: publish the diagnostics now."""
        self._master = master
        self._lifecycle = lifecycle
        self._start = start
        self._wake = wake
        self._logger = logger
        self._simulation = simulation
        create_service(Trigger, "~/init", self._srv_init)
        create_service(Trigger, "~/halt", self._srv_halt)
        create_service(Trigger, "~/recover", self._srv_recover)

    def _srv_init(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        master = self._master()
        lifecycle = self._lifecycle()
        try:
            if lifecycle in ("unconfigured", "inactive"):
                response.success = self._start(True)
                started = self._master()
                response.message = (started.enabled_text() if response.success and started is not None
                                    else "bring-up failed: see the log and /diagnostics")
            elif lifecycle == "active" and master is not None:
                done = self._bring_back(master, init=True)
                response.success, states = self._chain_state(master)
                response.message = f"{done or 'already running'}: {states}"
            else:
                response.success = False
                response.message = f"the node is {lifecycle}"
        except MasterError as exc:
            response.success = False
            response.message = str(exc)
        self._wake()
        return response

    def _srv_halt(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        master = self._master()
        lifecycle = self._lifecycle()
        if master is None or lifecycle != "active":
            response.success = False
            response.message = f"the node is {lifecycle}: nothing to halt"
            return response
        try:
            master.halt()
            response.success = True
            response.message = "drives quick-stopped; ~/recover re-enables them"
        except MasterError as exc:
            response.success = False
            response.message = str(exc)
        self._wake()
        return response

    def _srv_recover(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        master = self._master()
        lifecycle = self._lifecycle()
        if master is None or lifecycle != "active":
            response.success = False
            response.message = f"the node is {lifecycle}: use ~/init"
            return response
        try:
            done = self._bring_back(master, init=False)
            response.success, states = self._chain_state(master)
            response.message = f"{done}: {states}"
            if response.success:                 # (rclpy: one severity per call site)
                self._logger.info(f"recover: {response.message}")
            else:
                self._logger.error(f"recover: {response.message}")
        except MasterError as exc:
            response.success = False
            response.message = str(exc)
        self._wake()
        return response

    def _bring_back(self, master: Cia402Master, init: bool) -> str:
        """~/init, ~/recover: restart a stopped simulation, re-initialise a lost bus (or one with a drive that
        rebooted), home the drives that need it (~/init), or reset faults and re-enable; what was done (""
        when ~/init found everything running)."""
        sim = self._simulation
        done = ""
        if sim is not None and sim.failed:
            why = sim.restart()
            master.reinitialise()
            done = f"simulation restarted ({why}), bus re-initialised"
        elif master.bus_state != "up" or not master.cycle_running or master.reinit_needed:
            master.reinitialise()
            done = "bus re-initialised"
        if not (init and master.homing.needed()):
            if done:
                return done
        else:
            homed = master.home()
            done = ", ".join(x for x in (done, homed) if x)
            init = False                 # then enabled as by ~/recover
        st = master.status()
        running = all(d.state in ("operation enabled", "quick stop active") for d in st.drives)
        if init and not st.fault and not st.halted and running:
            return ""
        beyond = master.supervisor.beyond_limits()
        if beyond:                       # never enabled out there: limp, to be moved back by hand
            master.disable()
            return ", ".join(x for x in (done, f"refused: {beyond}; the drives are powered off (limp): move the joint "
                                               "back inside its limits by hand, then call ~/recover again") if x)
        master.recover()                 # (each step: the driver's state_timeout)
        return ", ".join(x for x in (done, "faults reset, drives re-enabled") if x)

    def _chain_state(self, master: Cia402Master) -> tuple[bool, str]:
        """Whether the simulation, the bus and every drive run, and the drives' states."""
        st = master.status()
        # (quick stop active without a halt or a fault: holding, or leaving the hold for a fresh command)
        ok = (st.bus_state == "up" and st.cycle_running and not st.fault and not st.halted
              and all(d.state in ("operation enabled", "quick stop active") for d in st.drives))
        text = ", ".join(f"{d.name} {d.state}" + (f" ({d.emcy})" if d.emcy and d.state == "fault" else "")
                         + (f" ({d.hold})" if d.hold.startswith("csp: held") else "")
                         + (" (not homed)" if d.homing == "not homed" else "") for d in st.drives)
        if st.safety.holding and ok:
            text += f"; {hold_text(st.safety.startup)}"
        if st.fault:
            text += f"; fault stop: {st.fault}"
        sim = self._simulation
        if sim is not None and sim.failed:
            ok = False
            text += f"; simulation: {sim.sim.error if sim.sim is not None and sim.sim.error else 'not running'}"
        return ok, text
