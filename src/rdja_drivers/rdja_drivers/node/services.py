"""The services of ``can_motor_driver`` (std_srvs/Trigger, as ros2_canopen names them).

``~/init`` brings the chain up from whatever state (configure, activate, restart a stopped simulation,
re-initialise a lost or killed bus, reset faults), ``~/halt`` quick-stops every drive (hold position) until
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

from typing import TYPE_CHECKING

from std_srvs.srv import Trigger

from rdja_drivers.master import Cia402Master, MasterError
from rdja_drivers.safety.supervisor import hold_text

if TYPE_CHECKING:
    from rdja_drivers.driver_node import CanMotorDriver

__all__ = ["DriverServices"]

#: Seconds ~/init and ~/recover give the drives to reach operation enabled (fault reset, re-enable, hold).
RECOVER_TIMEOUT = 5.0


class DriverServices:
    """``~/init``, ``~/halt`` and ``~/recover`` of one driver node."""

    def __init__(self, node: CanMotorDriver) -> None:
        self.node = node
        node.create_service(Trigger, "~/init", self._srv_init)
        node.create_service(Trigger, "~/halt", self._srv_halt)
        node.create_service(Trigger, "~/recover", self._srv_recover)

    def _srv_init(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        node = self.node
        master = node.master
        try:
            if node.lifecycle in ("unconfigured", "inactive"):
                response.success = node.start()
                response.message = (node.master.enabled_text() if response.success and node.master is not None
                                    else "bring-up failed: see the log and /diagnostics")
            elif node.lifecycle == "active" and master is not None:
                done = self._bring_back(master, init=True)
                response.success, states = self._chain_state(master)
                response.message = f"{done or 'already running'}: {states}"
            else:
                response.success = False
                response.message = f"the node is {node.lifecycle}"
        except MasterError as exc:
            response.success = False
            response.message = str(exc)
        node.diagnostics.wake()
        return response

    def _srv_halt(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        node = self.node
        master = node.master
        if master is None or node.lifecycle != "active":
            response.success = False
            response.message = f"the node is {node.lifecycle}: nothing to halt"
            return response
        try:
            master.halt()
            response.success = True
            response.message = "drives quick-stopped; ~/recover re-enables them"
        except MasterError as exc:
            response.success = False
            response.message = str(exc)
        node.diagnostics.wake()
        return response

    def _srv_recover(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        node = self.node
        master = node.master
        if master is None or node.lifecycle != "active":
            response.success = False
            response.message = f"the node is {node.lifecycle}: use ~/init"
            return response
        try:
            done = self._bring_back(master, init=False)
            response.success, states = self._chain_state(master)
            response.message = f"{done}: {states}"
            log = node.get_logger()          # (rclpy: one severity per call site)
            if response.success:
                log.info(f"recover: {response.message}")
            else:
                log.error(f"recover: {response.message}")
        except MasterError as exc:
            response.success = False
            response.message = str(exc)
        node.diagnostics.wake()
        return response

    def _bring_back(self, master: Cia402Master, init: bool) -> str:
        """~/init, ~/recover: restart a stopped simulation, re-initialise a lost bus, or reset faults and
        re-enable; what was done ("" when ~/init found everything running)."""
        sim = self.node.simulation
        if sim is not None and sim.failed:
            why = sim.restart()
            master.reinitialise()
            return f"simulation restarted ({why}), bus re-initialised"
        if master.bus_state != "up" or not master.cycle_running:
            master.reinitialise()
            return "bus re-initialised"
        st = master.status()
        running = all(d.state in ("operation enabled", "quick stop active") for d in st.drives)
        if init and not st.fault and not st.halted and running:
            return ""
        beyond = master.supervisor.beyond_limits()
        if beyond:                       # never enabled out there: limp, to be moved back by hand
            master.disable()
            return (f"refused: {beyond}; the drives are powered off (limp): move the joint back inside its "
                    "limits by hand, then call ~/recover again")
        master.recover(RECOVER_TIMEOUT)
        return "faults reset, drives re-enabled"

    def _chain_state(self, master: Cia402Master) -> tuple[bool, str]:
        """Whether the simulation, the bus and every drive run, and the drives' states."""
        st = master.status()
        # (quick stop active without a halt or a fault: holding, or leaving the hold for a fresh command)
        ok = (st.bus_state == "up" and st.cycle_running and not st.fault and not st.halted
              and all(d.state in ("operation enabled", "quick stop active") for d in st.drives))
        text = ", ".join(f"{d.name} {d.state}" + (f" ({d.emcy})" if d.emcy and d.state == "fault" else "")
                         for d in st.drives)
        if st.safety.holding and ok:
            text += f"; {hold_text(st.safety.startup)}"
        if st.fault:
            text += f"; fault stop: {st.fault}"
        sim = self.node.simulation
        if sim is not None and sim.failed:
            ok = False
            text += f"; simulation: {sim.sim.error if sim.sim is not None and sim.sim.error else 'not running'}"
        return ok, text
