"""The simulation ``can_motor_driver`` hosts with ``simulate:=true``: the simulated drives and plant
(:class:`~rdja_drivers.sim.simulated_hardware.SimulatedHardware`), their topics and debug services. In a
composed process they answer in the master's own thread over the synchronous in-process bus
(:mod:`rdja_drivers.sim.sync_bus`); in a driver process of its own (``ros2 run``, ``--separate``) they run in
their own thread on python-can's ``virtual`` bus.

It subscribes ``<mech>/sim/external_wrench`` and publishes ``<mech>/sim/ground_truth``;
``~/sim/<drive>/inject_fault`` makes that simulated drive fault (EMCY 0x2310), ``~/sim/kill_master`` stops
the master's cycle abruptly, sending nothing more, ``~/sim/bus_off`` puts a bus-off error frame on the bus
(the master re-initialises the bus in-process).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import numpy.typing as npt
from geometry_msgs.msg import WrenchStamped
from std_srvs.srv import Trigger

from rdja_description.params import ParameterError
from rdja_description.rdja.plant_file import PlantFile, load_plant
from rdja_drivers.hardware import HardwareSpec
from rdja_drivers.master import Cia402Master
from rdja_drivers.node.parameters import DriverParameters
from rdja_drivers.node.shared import Publishing
from rdja_drivers.sim.plant import check_plant_file
from rdja_drivers.sim.simulated_hardware import SimulatedHardware
from rdja_drivers.sim.sync_bus import SyncBus, SyncSimulation
from rdja_msgs_py import qos
from rdja_msgs_py.conversions import MessageError, read_wrench_cdr, stamp_seconds
from rdja_msgs_py.names import BASE_FRAME, OUTPUT_FRAME, Topics
from rdja_msgs_py.node_support import StartupError
from rdja_msgs_py.publishing import JointStateOut

__all__ = ["SimulationHost"]

Vec = npt.NDArray[np.float64]


def _plant_file(name: str, hw: HardwareSpec) -> PlantFile | None:
    """The ``sim_plant`` file, checked against the hardware (StartupError saying why not); None for ""."""
    if not name:
        return None
    try:
        plant = load_plant(name)
        check_plant_file(hw, plant)
    except ParameterError as exc:
        raise StartupError(f"sim_plant: {exc}") from exc
    return plant


class SimulationHost:
    """The simulated hardware of one driver node (made at configure, stopped at cleanup)."""

    def __init__(self, hw: HardwareSpec, p: DriverParameters, topics: Topics, *, truth: JointStateOut,
                 subscribe: Callable[..., Any], create_service: Callable[..., Any],
                 master: Callable[[], Cia402Master | None], refuse: Callable[[str, str], None],
                 wake: Callable[[], None], logger: Any, publishing: Publishing) -> None:
        """``truth``: the publisher of the ground truth; ``subscribe`` and ``create_service``: the driver's
        hot path's and the node's (the wrench subscription and the debug services are theirs); ``master``:
        the driver's master now (None while unconfigured); ``refuse``: a refused input (what, why);
        ``wake``: publish the diagnostics now."""
        self._hw = hw
        self._p = p
        self._topics = topics
        self._truth = truth
        self._master = master
        self._refuse = refuse
        self._wake = wake
        self._logger = logger
        self._publishing = publishing
        self.plant = _plant_file(p.sim_plant, hw)
        if self.plant is not None:
            logger.info(f"simulated plant: {self.plant.name} ({self.plant.source}), not the model "
                        f"{hw.parameter_set}; non-ideal effects: {self.plant.nonideal.describe()}")
        self.sim: SimulatedHardware | None = None
        self.sync: SyncSimulation | None = None
        #: Serve the simulation in the master's cycle thread over the synchronous bus (a composed process:
        #: the whole chain in one thread); False: its own thread on python-can's ``virtual`` bus (a driver
        #: process of its own, whose cycle thread then carries no plant, so a loaded host stalls it less).
        self.synchronous = True
        # On the driver's hot path, not its executor: a 1 kHz excitation (the demo's sweep) through the
        # executor cost about half a millisecond of Python a message, holding the GIL against the cycle.
        subscribe(WrenchStamped, topics.sim_external_wrench, self._on_wrench, qos.SCHEDULED_INPUT, raw=True)
        for drive in hw.actuator_names:
            create_service(Trigger, f"~/sim/{drive}/inject_fault", self._fault_service(drive))
        create_service(Trigger, "~/sim/kill_master", self._srv_kill)
        create_service(Trigger, "~/sim/bus_off", self._srv_bus_off)

    def start(self) -> None:
        """Start the simulated drives and plant on the node's channel."""
        p = self._p
        self.sim = SimulatedHardware(self._hw, p.channel, p.sync_period, lockstep=p.lockstep,
                                     on_ground_truth=self._on_truth, on_error=self._on_sim_error,
                                     plant=self.plant)
        if not self.synchronous:
            self.sim.start()
            return
        self.sync = SyncSimulation(self.sim)
        self.sync.start()

    @property
    def bus_factory(self) -> Callable[[bool], SyncBus] | None:
        """The master's ``bus_factory``: the synchronous bus, or None (the master opens ``virtual``)."""
        return self.open_bus if self.synchronous else None

    def open_bus(self, receive_own_messages: bool) -> SyncBus:
        """The master's end of the simulation's bus (its ``bus_factory``)."""
        assert self.sync is not None
        return self.sync.open_bus(receive_own_messages)

    @property
    def running(self) -> bool:
        if self.sync is not None:
            return self.sync.running
        return self.sim is not None and self.sim.running

    @property
    def failed(self) -> bool:
        """Whether the simulation stopped (an error in its thread) while it should run."""
        return self.sim is not None and (self.sim.error is not None or not self.running)

    def restart(self) -> str:
        """Start the simulation afresh after it stopped; why it had stopped."""
        why = (self.sim.error if self.sim is not None else None) or "not running"
        self.stop()
        self.start()
        return why

    def stop(self) -> None:
        if self.sync is not None:
            self.sync.stop()
            self.sync = None
        if self.sim is not None:
            self.sim.stop()
            self.sim = None

    def _on_wrench(self, data: bytes) -> None:
        frame = OUTPUT_FRAME if self._hw.mechanism == "rdja" else BASE_FRAME
        try:
            stamp_ns, force, torque = read_wrench_cdr(data, frame)
        except MessageError as exc:
            self._refuse(f"wrench on {self._topics.sim_external_wrench}", str(exc))
            return
        if self.sim is not None:
            self.sim.set_external(force, torque, stamp_seconds(*divmod(stamp_ns, 1_000_000_000)))

    def _on_truth(self, stamp: float, names: Sequence[str], position: Sequence[float], velocity: Sequence[float],
                  effort: Sequence[float]) -> None:
        """From the simulation's thread: its ground truth."""
        publishing = self._publishing
        if not publishing.on:
            return
        try:
            self._truth.publish(round(stamp * 1e9), position, velocity, effort)
        except Exception:   # the context is shutting down
            publishing.stop()

    def _on_sim_error(self, text: str) -> None:
        self._logger.error(text)

    def _fault_service(self, drive: str) -> Any:
        def serve(request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
            return self._srv_fault(drive, response)
        return serve

    def _srv_fault(self, drive: str, response: Trigger.Response) -> Trigger.Response:
        if self.sim is None or not self.running:
            response.success = False
            response.message = "the simulation is not running"
            return response
        self.sim.inject_fault(drive)
        response.success = True
        response.message = f"simulated drive {drive} faulted (EMCY 0x2310)"
        self._logger.warning(f"debug: {response.message}")
        return response

    def _srv_kill(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        master = self._master()
        if master is None or not master.cycle_running:
            response.success = False
            response.message = "no cycle is running"
            return response
        master.kill()
        response.success = True
        response.message = "master cycle stopped without a frame more; ~/init re-initialises"
        self._logger.warning(f"debug: {response.message}")
        self._wake()
        return response

    def _srv_bus_off(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        if self.sim is None or not self.running:
            response.success = False
            response.message = "the simulation is not running"
            return response
        self.sim.inject_bus_off()
        response.success = True
        response.message = "bus-off error frame sent; the master re-initialises the bus"
        self._logger.warning(f"debug: {response.message}")
        return response
