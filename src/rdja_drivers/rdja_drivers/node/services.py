"""The services of ``can_motor_driver`` (std_srvs/Trigger, as ros2_canopen names them).

``~/init`` brings the chain up from whatever state (configure, activate, or re-initialise a lost or killed
bus), ``~/halt`` quick-stops every drive (zero torque, or hold position) until ``~/recover``, ``~/recover``
resets faults and re-enables every drive (and re-initialises a lost bus).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from std_srvs.srv import Trigger

from rdja_drivers.master import MasterError

if TYPE_CHECKING:
    from rdja_drivers.driver_node import CanMotorDriver

__all__ = ["DriverServices"]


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
                response.message = ("drives in operation enabled" if response.success
                                    else "bring-up failed: see the log and /diagnostics")
            elif node.lifecycle == "active" and master is not None:
                if master.bus_state == "up" and master.cycle_running:
                    response.success = True
                    response.message = "already running"
                else:
                    master.reinitialise()
                    response.success = True
                    response.message = "bus re-initialised, drives in operation enabled"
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
            if master.bus_state != "up" or not master.cycle_running:
                master.reinitialise()
            else:
                master.recover()
            response.success = True
            response.message = "drives in operation enabled"
            node.get_logger().info("recovered: drives in operation enabled")
        except MasterError as exc:
            response.success = False
            response.message = str(exc)
        node.diagnostics.wake()
        return response
