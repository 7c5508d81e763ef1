"""A CiA 402 master over python-can: bring-up with canopen (NMT, SDO), then a lean SYNC-driven cycle.

A few collaborating objects, each the only writer of its state (python-canopen's ``RemoteNode`` holds its
``sdo``, ``pdo``, ``nmt`` and ``emcy`` the same way), made and wired by the facade :class:`Cia402Master`
(:mod:`.cia402_master`), which keeps the driver's public API:

* :mod:`.clock` – :class:`~.clock.SyncClock`: the SYNC index, the times and stamps of the SYNCs, the period
  statistics and ``now`` (the wall clock, or in lockstep SYNCs x period), computed nowhere else;
* :mod:`.link` – :class:`~.link.BusLink`: opening and closing the bus, the Notifier while no cycle runs,
  the CAN log, the COB-ID dispatch table, ``send`` and ``receive_until``; a lost bus goes to the callback
  it is given (the only call up);
* :mod:`.drive` – one :class:`~.drive.Drive` per drive: its PDO mapping, what it reported (CiA 402 state,
  statusword, EMCY), its TPDOs paired with their SYNCs and decoded into SI values, the controlword towards
  the target it is given and its set-point packed after the limits; what it finds (a Fault, an EMCY, a
  silent drive, a malformed frame) it returns as a :class:`~.drive.DriveEvent`;
* :mod:`.commands` – :class:`~.commands.CommandSlot`: the latest command, its checks and freshness, the
  memory of the samples published (on-time and late answers), the event lockstep waits on;
* :mod:`.states` – :class:`~.states.DriveStates`: the only writer of each drive's target, the fault stop,
  the halt and the holds, and the command each SYNC applies (with the safety supervisor,
  :mod:`rdja_drivers.safety.supervisor`);
* :mod:`.cycle` – :class:`~.cycle.Cycle`: the thread, deadlines, lockstep pacing and answer wait, and one
  SYNC (write → read → update → observe);
* :mod:`.steps` – :class:`~.steps.StateSteps`: enable, disable, halt and power down, waiting for the drives;
* :mod:`.bringup` – :class:`~.bringup.BringUp`: the SDO configuration of the drives, following each drive's
  dictionary (the optional entries only where it has them; 0x6061 read back after 0x6060);
* :mod:`.sdo_client` – :class:`~.sdo_client.SdoClient`: every SDO request, retried, its failures naming the
  drive, the object and the time waited; :mod:`.worker` – :class:`~.worker.SdoWorker`: the SDO jobs off the
  cycle thread;
* :mod:`.hold` – :class:`~.hold.PositionHold`: the CSP hold of torque-mode drives (``hold: csp``);
* :mod:`.fault_query` – :class:`~.fault_query.FaultQuery`: 0x603F of a fault that came without an EMCY;
* :mod:`.heartbeat` – :class:`~.heartbeat.Heartbeats`: the drives' heartbeats watched, the master's sent;
* :mod:`.homing` – :class:`~.homing.Homing`: CiA 402 homing mode of the drives that need it;
* :mod:`.timing` – :class:`~.timing.MasterTiming`: the timeouts and heartbeats;
* :mod:`.recovery` – :class:`~.recovery.Recovery`: the only writer of ``bus_state``; bring-up, a lost bus
  and its re-initialisation, ``kill``, shutdown;
* :mod:`.report` – :class:`~.report.Reporter`: the last error and the events for ``on_event``;
* :mod:`.bus` – which bus to open (:class:`BusConfig`), :class:`MasterError`, the CAN log, thread priority;
* :mod:`.sample` – the :class:`Sample` of one SYNC; :mod:`.status` – :class:`MasterCounters` and the
  :class:`MasterStatus` snapshot.

Safety, in short: every command is cut at the soft URDF limits and to the motor's limits and the spring
stroke; the safety supervisor (``Cia402Master.supervisor``) stops the drives on a timing-watchdog breach (a
stall of the cycle of ``watchdog_stop_cycles`` SYNCs included), a URDF limit or a controller loss with the
``stop_reaction`` (hold: quick stop, the drives' own position loop, in CSP for ``hold: csp``); an EMCY, a
drive entering Fault reaction active or Fault, a silent drive or one whose heartbeat stopped latches a
fault stop with the ``fault_reaction`` (limp) until ``recover``, after which the drives hold until a fresh
command; a drive that needs homing is not enabled until it has homed; a lost bus is re-initialised from
a recovery thread; ``shutdown`` disables the drives (0x06, 0x00), releases their heartbeat consumers and
sends NMT stop before the bus closes.

The composed loop's hook: :meth:`Cia402Master.install_loop` runs a :class:`~rdja_msgs_py.loop.ControlLoop`
at every SYNC in the cycle thread, after the sample is decoded and the supervisor has checked it:
``loop.update(sample)`` → the command it returns taken at once (it goes out with the next SYNC) →
``on_sample`` → ``loop.observe()``; the sample carries the driver's :class:`~rdja_msgs_py.loop.DriveHold`.
"""

from rdja_drivers.master.bus import BusConfig, MasterError
from rdja_drivers.master.cia402_master import Cia402Master
from rdja_drivers.master.sample import Sample
from rdja_drivers.master.status import DriveStatus, MasterCounters, MasterStatus

__all__ = ["BusConfig", "Cia402Master", "DriveStatus", "MasterCounters", "MasterError", "MasterStatus", "Sample"]
