"""When the impedance controller stops commanding and when it starts again from where the joint is.

Two rules of message time (the samples' stamps, so a replay behaves identically):

* **Saturation bound.** A command that leaves the law limited (torque/power of eq. 46-47, speed of eq. 45,
  stroke of eq. 44) for longer than ``limit`` s without a break is not control any more: the joint is
  pushed at the motors' limit against something the law cannot win against (a runaway load, a wrong
  model, a blocked joint). :class:`SaturationWatch` measures the unbroken limited time; past the bound the
  controller commands zero once, says why and stays silent, so the driver's command timeout stops and
  holds the drives, until ``~/resume``.
* **Bumpless resume.** After its input stopped (the input timeout fired, or the stamps jump by more than
  ``max_gap``: the estimator, the driver or the controller process itself was stopped), or after a
  saturation stop, the joint is where the stop left it (held by the drives, or run off under its load).
  Continuing with the old reference, velocity reference, command in flight and gain ramp would command
  K_d (q - q_d) from a stale q_d: a saturated lurch. :func:`resume_reason` says when to re-initialise; the
  controller then takes the current output angle as its reference (q_d = q, q_d' = 0), forgets the
  command in flight (the drives applied none of it) and finishes any gain ramp at its target, so its first
  command is the law at rest where the joint is: -D_d q' damping plus the load's feed-forward, never
  K_d times an old error.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = ["DEFAULT_SATURATION_TIMEOUT", "SaturationWatch", "resume_reason"]

#: Default longest unbroken time the command may stay limited, s.
DEFAULT_SATURATION_TIMEOUT = 0.5


@dataclass
class SaturationWatch:
    """Unbroken time (s, message time) the command has been limited; ``limit`` the bound."""

    limit: float
    since: float | None = None      # stamp of the first limited sample of the current run
    last: float | None = None       # stamp of the last sample seen

    def __post_init__(self) -> None:
        if not (math.isfinite(self.limit) and self.limit > 0.0):
            raise ValueError(f"saturation limit must be finite and > 0 s, got {self.limit}")

    def update(self, t: float, limited: bool) -> float:
        """Record the sample at ``t`` s; the unbroken limited time up to it (0 when not limited)."""
        self.last = t
        if not limited:
            self.since = None
            return 0.0
        if self.since is None:
            self.since = t
        return t - self.since

    def exceeded(self, t: float, limited: bool) -> bool:
        """:meth:`update`, then whether the limited time is beyond ``limit``."""
        return self.update(t, limited) > self.limit

    def reset(self) -> None:
        self.since = None
        self.last = None


def resume_reason(last_t: float | None, t: float, max_gap: float, timed_out: bool,
                  requested: str = "") -> str | None:
    """Why the controller must re-initialise from the joint's pose before stepping on the sample at ``t`` s.

    ``last_t``: the stamp it last stepped on (None: the first sample, which initialises anyway);
    ``max_gap``: the longest stamp gap (s) that is still one stream; ``timed_out``: its input timeout fired
    since; ``requested``: a reason given from outside (``~/resume``), empty if none.
    """
    if requested:
        return requested
    if last_t is None:
        return None
    if timed_out:
        return "the input timeout"
    if t - last_t > max_gap:
        return f"a gap of {t - last_t:.3f} s in the sample stamps (more than {max_gap:g} s)"
    return None
