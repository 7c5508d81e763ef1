"""The common shape of the per-sample steps: ``step(sample) -> output | Drop``.

Every piece of work done once per sample of the drives lives in a ROS-free step object that the nodes,
the composed loop, the closed-loop simulation and the replay regression share:

* :class:`rdja_control.rdja.estimator_step.RdjaEstimatorStep`: one actuator sample (stamp, q_A, q_A',
  tau_Am) -> the joint estimate of the RDJ-DA (q1, q2, q, their rates, the spring torque tau_A2k, tau_E);
* :class:`rdja_control.arm.estimator_step.ArmEstimatorStep`: one paired motor + joint reading of the 1m2b
  arm -> the end-effector force (spring forces and joint torques on the way);
* :class:`rdja_control.rdja.controller_step.ImpedanceStep`: a joint estimate -> the limited motor command
  of eq. 42, with the reference and the bumpless live gain retarget;
* :class:`rdja_control.arm.setpoint_step.ArmSetpointStep`: one drive sample -> the motor set-points of the
  arm's equilibrium and co-contraction, rate limited.

A step returns its output, or a :class:`Drop` saying why the sample was not used (the step's state is
then as the drop describes: a stale or malformed sample changes nothing). Steps never read a clock: they
compute from the samples (their stamps and values) and their settings only, so a replayed stream gives
the same outputs bit for bit. Settings that change while samples flow (gains, references) are immutable
objects that a setter swaps in one assignment and the step picks up at its next sample, so no lock has to
be held across a cycle when the steps run on a cycle thread and the settings change on another.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

__all__ = ["Drop", "DropKind"]

DropKind = Literal["malformed", "stale", "implausible"]


@dataclass(frozen=True)
class Drop:
    """A sample a step did not use: ``kind`` (malformed, stale, or implausible: an impossible state), a
    one-line ``reason``, and the ``source``
    it concerns when that is not the step's main input (e.g. ``"sensor"``)."""

    kind: DropKind
    reason: str
    source: str = ""
