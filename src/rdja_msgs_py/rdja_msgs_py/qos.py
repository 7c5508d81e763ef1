"""QoS profiles of the rdja topics.

* ``CONTROL``: the 1 kHz streams (states, commands, estimates). Reliable so that a recorded or replayed
  stream has no holes on loopback; depth 5 so that a slow reader gets the newest samples, not a backlog.
* ``INPUT``: how the nodes subscribe to user set-points (``reference``, ``equilibrium``): reliable and
  volatile, so every reliable publisher matches, volatile or transient-local (a plain rclpy publisher,
  ``ros2 topic pub``'s default). :func:`rdja_msgs_py.inputs.subscribe_input` adds a best-effort twin
  where a lost sample is safe.
* ``BEST_EFFORT_INPUT``: that twin: best-effort and volatile, it matches every publisher.
* ``SCHEDULED_INPUT``: how the simulated plant reads ``sim/external_wrench``: as ``INPUT``, with a queue,
  so wrenches stamped ahead (a schedule, see ``rdja_drivers.sim.simulated_hardware``) sent in a burst all
  arrive; a publisher of such a schedule needs a history as deep.
* ``COMMAND_INPUT``: how to *publish* a set-point: reliable and transient-local (what ``ros2 topic pub``
  offers by default), so that a subscriber that joins late and asks for transient-local (a bag
  recorder, ``ros2 topic echo --qos-durability transient_local``) still gets the last value. The nodes'
  own subscriptions are volatile: a node started after a set-point was sent waits for the next one.
* ``DIAGNOSTICS``: as diagnostic_updater publishes.
"""

from __future__ import annotations

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

__all__ = ["BEST_EFFORT_INPUT", "COMMAND_INPUT", "CONTROL", "DIAGNOSTICS", "INPUT", "SCHEDULED_INPUT"]

CONTROL = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=5,
    reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)

COMMAND_INPUT = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=1,
    reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)

INPUT = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=10,
    reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)

BEST_EFFORT_INPUT = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=10,
    reliability=ReliabilityPolicy.BEST_EFFORT, durability=DurabilityPolicy.VOLATILE)

SCHEDULED_INPUT = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=100,
    reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)

DIAGNOSTICS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=10,
    reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
