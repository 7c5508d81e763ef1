"""QoS profiles of the rdja topics.

* ``CONTROL``: the 1 kHz streams (states, commands, estimates). Reliable so that a recorded or replayed
  stream has no holes on loopback; depth 5 so that a slow reader gets the newest samples, not a backlog.
* ``COMMAND_INPUT``: user set-points (``reference``, ``equilibrium``, ``sim/external_wrench``):
  transient-local, so a node that starts late still gets the last value.
* ``DIAGNOSTICS``: as diagnostic_updater publishes.
"""

from __future__ import annotations

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

__all__ = ["COMMAND_INPUT", "CONTROL", "DIAGNOSTICS"]

CONTROL = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=5,
    reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)

COMMAND_INPUT = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=1,
    reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)

DIAGNOSTICS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=10,
    reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
