"""A CiA 402 master over python-can: bring-up with canopen (NMT, SDO), then a lean SYNC-driven cycle.

One concept per module, each a mixin over the shared state of :mod:`.state`, combined in order into
:class:`Cia402Master` (:mod:`.cia402_master`):

* :mod:`.bus` – which bus to open (:class:`BusConfig`), :class:`MasterError`, the CAN log, thread priority;
* :mod:`.runtime` – the run-time state of one drive; :mod:`.sample` – the :class:`Sample` of one SYNC;
* :mod:`.faults` – statusword and EMCY handling, the fault stop;
* :mod:`.decoding` – TPDOs paired with their SYNC, decoded into SI values and one :class:`Sample`;
* :mod:`.link` – opening and closing the bus, sending, the receive path;
* :mod:`.bringup` – bring-up by SDO (device checks, PDO mapping, limits) and the CiA 402 state steps
  (``enable``, ``disable``, ``halt``, ``recover``);
* :mod:`.commands` – ``set_command``, freshness, the limits, packing into RPDO1;
* :mod:`.cycle` – the cycle thread (deadlines or lockstep) and one cycle;
* :mod:`.recovery` – connect → configure → start (once), bus loss and re-initialisation, ``kill``;
* :mod:`.status` – :class:`MasterCounters` and the :class:`MasterStatus` snapshot built from them.

Each module's docstring says what its part does (bring-up steps, the cycle, lockstep, the safety rules).
Safety, in short: every command is cut at the soft URDF limits and to the motor's limits and the spring
stroke; the safety supervisor (:mod:`rdja_drivers.safety.supervisor`, ``self.supervisor``) stops the
drives on a timing-watchdog breach, a URDF limit or a controller loss with the ``stop_reaction`` (hold:
quick stop, the drives' own position loop); an EMCY, a Fault or a silent drive latches a fault stop with
the ``fault_reaction`` (limp) until ``recover``, after which the drives hold until a fresh command; a lost
bus is re-initialised from a recovery thread; ``shutdown`` disables the drives (0x06, 0x00) and sends NMT
stop before the bus closes.

The seams of the per-SYNC path (in the cycle thread, in this order at SYNC k):

* :meth:`~.decoding.Decoding._sample_of_sync` – the TPDOs of SYNC k decoded into the :class:`Sample`
  (or None), and :meth:`~.decoding.Decoding._publish` which hands it to ``on_sample``. A composed loop
  (TPDOs → estimator → controller → RPDOs before SYNC k+1) computes its next command synchronously in
  ``on_sample`` (or in an override of ``_publish``) and calls ``set_command`` there: the next cycle picks
  it up, and in lockstep the cycle does not wait for it (``set_command`` sets the event it waits on).
  The safety supervisor checks every sample against the URDF limits there (``Supervisor.on_sample``).
* :meth:`~.commands.Commands._command_to_apply` – the values the SYNC k+1 applies (freshness and the
  enable/fault/halt gate), or None for zero torque / hold; the supervisor's watchdog judges it there
  (``Supervisor.on_command``) and the hold after a recovery ends there (``Supervisor.releases_hold``).
* :meth:`~.commands.Commands._pack_setpoint` – one drive's set-point after the limits, packed into its
  RPDO1; :meth:`~.commands.Commands._send_setpoints` sends them all, after the soft limits
  (``Supervisor.cut_torques``).
"""

from rdja_drivers.master.bus import BusConfig, MasterError
from rdja_drivers.master.cia402_master import Cia402Master
from rdja_drivers.master.sample import Sample
from rdja_drivers.master.status import DriveStatus, MasterCounters, MasterStatus

__all__ = ["BusConfig", "Cia402Master", "DriveStatus", "MasterCounters", "MasterError", "MasterStatus", "Sample"]
