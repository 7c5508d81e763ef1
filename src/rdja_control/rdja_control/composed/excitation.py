"""rdja_sweep: the demo's eq. 43 torque sweep sent from the graph's own process (wall clock).

``composed_stack --sweep SUBSET [--sweep-min-dwell S]`` adds this node to the process: on
``/rdja_sweep/start`` (std_srvs/Trigger) it sends the sweep (:func:`rdja_control.tools.demo_sweep.plan_sweep`
of the controller's parameter set) on ``rdja/sim/external_wrench`` with a
:class:`~rdja_control.tools.demo_sweep.SweepSender`: the torque of every SYNC period up to ``AHEAD`` s
ahead of the wall clock, stamped with the start of its period, ``BATCH`` periods every ``BATCH`` ms, from
a thread of its own (a :class:`~rdja_msgs_py.hotpath.Ticker`, never the cycle's). The simulated plant
applies each from its stamp; the in-process recorder takes them from this publisher directly.

Why in the graph's process: on a busy host another process (the demo's own) may get the CPU a few dozen
times a second and then cannot publish 1000 torques a second however far ahead it stamps them (on a host
at a load average of 10 the demo's torques reached the plant up to 5 s late). The graph's process runs on
``SCHED_FIFO`` in wall clock and its 1 kHz loop needs the CPU anyway.

Its /diagnostics status ``rdja_sweep: excitation`` gives the state (``waiting``: for ``~/start``,
``running``, ``finished``), ``progress_s`` and ``duration_s`` of the sweep, the torques sent and their peak.
"""

from __future__ import annotations

import time
from typing import Any

from rclpy.node import Node
from std_srvs.srv import Trigger

from rdja_control.tools.demo_graph import SWEEP_QOS
from rdja_control.tools.demo_sweep import SweepPlan, SweepSender
from rdja_msgs_py.conversions import diagnostic_status
from rdja_msgs_py.hotpath import HotPath, Ticker
from rdja_msgs_py.names import OUTPUT_FRAME, RDJA
from rdja_msgs_py.publishing import DiagnosticsPublisher, TorqueOut

__all__ = ["AHEAD", "BATCH", "NAME", "InProcessSweep"]

NAME = "rdja_sweep"
#: How far ahead of the wall clock the torques are sent, s (below the simulation's 1 s scheduling horizon).
AHEAD = 0.5
#: Periods sent together, one wake-up of the ticker every BATCH periods.
BATCH = 25
#: Seconds between /diagnostics statuses.
DIAGNOSTIC_PERIOD = 0.5


class InProcessSweep(Node):
    """Sends a :class:`SweepPlan` on ``rdja/sim/external_wrench`` from this process once asked (see the module)."""

    def __init__(self, plan: SweepPlan, period: float = 1e-3, **kwargs: Any) -> None:
        super().__init__(NAME, **kwargs)
        self.plan = plan
        # latched and deep, as the plant and a recorder in another process expect it
        self.out = TorqueOut(self, RDJA.sim_external_wrench, OUTPUT_FRAME, SWEEP_QOS)
        self.sender = SweepSender(plan, self.out.publish, period=period, ahead=AHEAD, batch=BATCH)
        self.state = "waiting"
        self._last_status = 0.0
        self.diagnostics = DiagnosticsPublisher(self)
        self.hot_path = HotPath(self, "sweep")
        self.create_service(Trigger, "~/start", self.hot_path.locked(self._on_start))
        self.ticker = Ticker(self.hot_path, BATCH * period, self._tick, "rdja-sweep")
        self.ticker.start()

    def _on_start(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        del request
        response.success = self.state == "waiting"
        if response.success:
            self.state = "running"
            self.get_logger().info(f"sweep {self.plan.subset}: {len(self.plan.dwells)} dwells, "
                                   f"{self.plan.duration:.1f} s of excitation, sent {AHEAD:g} s ahead")
        response.message = f"sweep {self.plan.subset} {self.state}"
        return response

    def _tick(self) -> None:
        now = time.time()
        if self.state == "running" and self.sender.advance(now):
            self.state = "finished"
            self.get_logger().info(f"sweep {self.plan.subset} finished: {self.sender.samples} torques sent")
            self._last_status = 0.0         # say so at once
        if now - self._last_status >= DIAGNOSTIC_PERIOD:
            self._last_status = now
            self._publish_status()

    def _publish_status(self) -> None:
        s = self.sender
        self.diagnostics.publish([diagnostic_status(
            f"{NAME}: excitation", self.plan.subset, "ok", f"sweep {self.state}",
            {"state": self.state, "progress_s": s.progress(), "duration_s": self.plan.duration,
             "torques_sent": s.samples, "peak_Nm": s.peak})])

    def destroy_node(self) -> None:
        self.ticker.stop()
        self.hot_path.stop()
        super().destroy_node()
