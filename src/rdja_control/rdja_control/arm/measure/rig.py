"""The arm under test as a measurement sees it, and the waits the measurements share.

A :class:`Rig` is driven in the arm's own time (the stamps of its samples: simulated time in lockstep):
forces are given as profiles of that time and act exactly from it (the node graph schedules them on the
simulated plant and, as the equilibrium load, on the controller), positions are the end effector's at
those stamps. ``advance`` blocks until the arm's time has passed a moment. A measurement never reads a
wall clock.
"""

from __future__ import annotations

import math
from typing import Protocol

import numpy as np
import numpy.typing as npt

from rdja_control.arm.measure.profiles import Profile

__all__ = ["ArmError", "Rig", "mean_position", "settle"]

Vec = npt.NDArray[np.float64]


class ArmError(RuntimeError):
    """The arm under test cannot go on with the measurement (a node died, a stop that did not recover)."""


class Rig(Protocol):
    """The arm under test (see the module)."""

    def now(self) -> float:
        """The arm's time, s: the newest sample's stamp."""
        ...

    def positions(self, since: float, until: float = math.inf) -> tuple[Vec, Vec]:
        """(t (n,) s, xy (n, 2) m) of the end effector's samples with since < t <= until."""
        ...

    def advance(self, until: float) -> None:
        """Return once the arm's time is at or past ``until`` (s), applying the profile meanwhile."""
        ...

    def free_from(self) -> float:
        """The first moment (s) whose force is not yet given to the arm: a profile applied now acts from it."""
        ...

    def profile_force(self) -> Vec:
        """The force (N) the current profile gives at :meth:`free_from`: where a new profile starts from."""
        ...

    def apply(self, profile: Profile, load: bool = False) -> None:
        """The end-effector force follows ``profile`` (N, base frame) from :meth:`free_from` on; with ``load``
        the controller holds the equilibrium against it (the equilibrium load), else against none."""
        ...

    def move_to(self, xy: tuple[float, float]) -> None:
        """Set the equilibrium (end-effector point, m); raises ValueError with the controller's reason if
        it is refused."""
        ...

    def set_co_contraction(self, f_cc: float) -> None:
        """Set the stiffness level (co-contraction, N); ValueError with the reason if it is refused."""
        ...

    def set_move_speed(self, speed: float) -> None:
        """Set the rate limit of the controller's set-points (rad/s per motor, its ``max_motor_speed``);
        ValueError with the reason if it is refused."""
        ...

    def recover(self) -> str:
        """Clear a stop of the drives if one latched (the reason, empty when there was none)."""
        ...


def mean_position(rig: Rig, t0: float, t1: float) -> Vec:
    """The mean end-effector position (m) over the samples in (t0, t1] s; ArmError if there are none."""
    t, xy = rig.positions(t0, t1)
    if len(t) == 0:
        raise ArmError(f"no end-effector samples between {t0:.3f} and {t1:.3f} s")
    return np.asarray(xy.mean(axis=0))


def settle(rig: Rig, window: float = 1.0, motion: float = 2e-4, timeout: float = 15.0) -> Vec:
    """Wait until the end effector moved less than ``motion`` m over the last ``window`` s (or ``timeout`` s
    passed, of the arm's time); its mean position over that window."""
    start = rig.now()
    step = min(0.25, window / 2.0)
    while True:
        now = rig.now()
        rig.advance(now + step)
        now = rig.now()
        if now - start >= window:
            _, xy = rig.positions(now - window, now)
            if len(xy) and (float(np.ptp(xy, axis=0).max()) < motion or now - start >= timeout):
                return np.asarray(xy.mean(axis=0))
