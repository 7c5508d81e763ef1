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

:class:`ResumeGuard` is the impedance step's part that keeps these rules' state: the saturation watch, a
stop and why, the input timeout, a resume asked for, the resumes so far, and the driver's hold.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = ["DEFAULT_SATURATION_TIMEOUT", "ResumeGuard", "SaturationWatch", "resume_reason"]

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


class ResumeGuard:
    """When the impedance step stops and when it re-initialises (see the module): ``max_gap`` s, the
    ``saturation_timeout`` s of :class:`SaturationWatch`, ``resume_tolerance`` rad."""

    def __init__(self, max_gap: float, saturation_timeout: float, resume_tolerance: float) -> None:
        self.max_gap = float(max_gap)
        self.saturation = SaturationWatch(float(saturation_timeout))
        self.resume_tolerance = float(resume_tolerance)
        self.timed_out = False         # zero_command() since the last step
        self.stopped = ""              # why a saturation stop holds the step, empty if none
        self.resume_request = ""
        self.resumes = 0
        self.last_resume = ""
        self.driver_hold = ""           # why the driver holds the drives (its safety status), empty if not
        self.driver_holds_seen = 0      # holds of the driver the step re-initialised for

    def reason(self, last_ns: int | None, t: float) -> str | None:
        """Why the step re-initialises at the sample at t s (the last one stepped on at ``last_ns``)."""
        return resume_reason(None if last_ns is None else last_ns * 1e-9, t, self.max_gap, self.timed_out,
                             self.resume_request)

    def driver_holds(self, why: str) -> bool:
        """The driver holds the drives (``why``) or, with "", follows commands again; whether a hold began."""
        began = bool(why) and not self.driver_hold
        if began:
            self.driver_holds_seen += 1
        self.driver_hold = why
        return began

    @property
    def interrupted(self) -> bool:
        """Whether a resume now ends an interruption (a gap or the input timeout), not a stop or a request."""
        return not self.stopped and not self.resume_request

    def resumed(self, text: str) -> None:
        """The step re-initialised (``text``: how, for the log)."""
        self.timed_out, self.stopped, self.resume_request = False, "", ""
        self.resumes += 1
        self.last_resume = text
