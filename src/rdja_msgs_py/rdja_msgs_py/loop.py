"""The types of the composed control loop: what the driver's cycle hands the loop at each SYNC, what it takes back.

One SYNC of a composed graph (ros2_control's read → update → write):

1. **read** – the master decodes SYNC k's TPDOs into a :class:`Sample` (actuator side, SI units) with the
   driver's :class:`DriveHold` state at that SYNC;
2. **update** – the installed :class:`ControlLoop` (``rdja_control.composed.loop``) runs the estimator step
   and the controller step on it and returns the :class:`Command` answering the sample (or None);
3. **write** – the master takes the command; it goes out with SYNC k+1;
4. then observers (publishing to DDS, the in-process recorder's taps) see what the SYNC produced
   (:meth:`ControlLoop.observe`), off the command's path.

ROS-free: ``rdja_drivers`` fills the sample and applies the command, ``rdja_control`` computes, and the two
packages never import each other.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

__all__ = ["FOLLOWING", "Command", "ControlLoop", "DriveHold", "Floats", "LoopHost", "Sample"]


class Floats(tuple[float, ...]):
    """The values of a :class:`Sample`: a tuple of Python floats with numpy's ``tolist`` (a new list), so
    code written for the arrays a sample used to carry keeps working; a tuple costs less to build once a
    SYNC than a small array, and its consumers (the safety checks, the publishers) read floats."""

    __slots__ = ()

    def tolist(self) -> list[float]:
        return list(self)


@dataclass(frozen=True)
class DriveHold:
    """Whether the driver's drives follow commands at a SYNC, or hold position by themselves.

    ``holding`` is true during a fault stop, a halt, the hold after a recovery and the start-up hold until
    the first command: commands are then not applied (or only released by a fresh one), and a controller
    re-initialises at the held pose. ``reason`` says why ("" while the drives follow commands);
    ``stop_reaction`` is the driver's (``hold`` or ``limp``): what a lost controller gets; ``hardware_id``
    names the driver's hardware, so a controller reacts only to its own driver."""

    holding: bool = False
    reason: str = ""
    startup: bool = False
    stop_reaction: str = "hold"
    hardware_id: str = ""


#: The drives follow commands.
FOLLOWING = DriveHold()


@dataclass(frozen=True)
class Sample:
    """One SYNC's state of every drive (actuator side) and of the joint encoders, and the driver's hold."""

    stamp: float                  # s: wall clock (epoch) at the SYNC, or lockstep time
    position: Floats              # rad, q_A
    velocity: Floats              # rad/s
    effort: Floats                # N m, actuator-side torque (motor torque x N)
    joint_position: Floats        # rad, joint encoders (empty without)
    joint_velocity: Floats        # rad/s
    fresh: tuple[bool, ...]       # whether each drive's TPDO1 of this SYNC arrived
    hold: DriveHold = FOLLOWING   # the driver's hold state at this SYNC

    @property
    def stamp_ns(self) -> int:
        """The stamp in ns, as the states' ``header.stamp`` carries it."""
        return round(self.stamp * 1e9)


@dataclass(frozen=True)
class Command:
    """The answer to a sample: one value per drive (N m actuator side in torque mode, rad in position mode),
    stamped with the stamp of the sample it answers (ns), as a controller copies it."""

    values: tuple[float, ...]
    stamp_ns: int | None


class ControlLoop(Protocol):
    """What the master's cycle calls at each SYNC of a composed graph (see the module)."""

    def update(self, sample: Sample) -> Command | None:
        """SYNC k's sample -> the command answering it (None: no command this SYNC), in the cycle thread."""
        ...

    def observe(self) -> None:
        """After the command was taken: hand this SYNC's results to the observers (publishing, recording)."""
        ...


@runtime_checkable
class LoopHost(Protocol):
    """A driver that runs a :class:`ControlLoop` at every SYNC of whichever master it has (the master is made
    at configure and again after a re-initialisation): what a composed container installs the loop on."""

    def set_control_loop(self, loop: ControlLoop | None) -> None:
        """Run ``loop`` from the next SYNC on (None: no loop), and on every master made from now on."""
        ...
