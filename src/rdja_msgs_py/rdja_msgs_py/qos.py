"""QoS profiles of the rdja topics.

* ``CONTROL``: the 1 kHz streams (states, commands, estimates). Reliable so that a recorded or replayed
  stream has no holes on loopback; depth 5 so that a slow reader gets the newest samples, not a backlog.
* ``COMMAND_INPUT``: user set-points (``reference``, ``equilibrium``, ``sim/external_wrench``):
  transient-local, so a node that starts late still gets the last value.
* ``SCHEDULED_INPUT``: how the simulated plant reads ``sim/external_wrench``: as ``COMMAND_INPUT``, with a
  queue, so wrenches stamped ahead (a schedule, see ``rdja_drivers.sim.simulated_hardware``) sent in a
  burst all arrive; a
  publisher of such a schedule needs a history as deep (``COMMAND_INPUT`` keeps only the newest).
* ``DIAGNOSTICS``: as diagnostic_updater publishes.
"""

from __future__ import annotations

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

__all__ = ["COMMAND_INPUT", "CONTROL", "DIAGNOSTICS", "SCHEDULED_INPUT"]

CONTROL = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=5,
    reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)

COMMAND_INPUT = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=1,
    reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)

SCHEDULED_INPUT = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=100,
    reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)

DIAGNOSTICS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=10,
    reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
