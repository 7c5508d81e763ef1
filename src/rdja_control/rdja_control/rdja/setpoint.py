"""The impedance step's set-point: the reference given, the start-up hold, the held pose and the return.

:class:`SetPoint` owns every reference state of :class:`~rdja_control.rdja.controller_step.ImpedanceStep`
(the module there tells the rules):

* the reference given last (:meth:`SetPoint.set`), else the output angle of the very first sample (the
  start-up hold, q_d = q);
* while the driver holds the drives, the balanced held pose (:func:`balanced_reference`), re-taken at every
  held sample unless a reference came during the hold;
* after a gap, the way back (:class:`ReferenceReturn`) from the balanced pose found to the reference in force
  before, at a peak rate of at most :data:`RETURN_SPEED`.

Message time only (the samples' stamps): a replayed stream gives the same set-points.
"""

from __future__ import annotations

from dataclasses import dataclass

from rdja_control.rdja.ramp import SMOOTHSTEP_MAX_SLOPE, smoothstep

__all__ = ["RETURN_SPEED", "Reference", "ReferenceReturn", "SetPoint", "balanced_reference"]

#: Peak rate of the set-point's return to the reference in force before a gap, rad/s.
RETURN_SPEED = 0.5


@dataclass(frozen=True)
class Reference:
    """The set-point: output angle q_d (rad), rate q_d' (rad/s), and where it came from."""

    q_d: float
    q_d_dot: float = 0.0
    source: str = "rdja/reference"


def balanced_reference(q: float, tau_E: float, Kd: float, why: str) -> Reference:
    """The set-point at rest whose equilibrium under the external torque ``tau_E`` (N m) is the output angle
    ``q`` (rad) at stiffness ``Kd`` (N m/rad): q_d = q - tau_E / Kd (eq. 42's closed loop at rest)."""
    q_d = q - tau_E / Kd
    return Reference(q_d, 0.0, f"{q_d:.6g} rad, balancing {tau_E:.4g} N m at the output angle {q:.6g} rad {why}")


@dataclass(frozen=True)
class ReferenceReturn:
    """After a gap: the set-point from ``start`` (rad, the balanced pose) back to ``end`` along the smoothstep
    s(u) of u = (t - t0) / duration, q_d = start + s (end.q_d - start), q_d' = s'(u) (end.q_d - start) /
    duration; ``duration`` s at least ``min_duration`` and long enough for a peak rate of ``speed`` rad/s."""

    start: float
    end: Reference
    t0: float
    duration: float

    @classmethod
    def towards(cls, start: float, end: Reference, t0: float, min_duration: float,
                speed: float = RETURN_SPEED) -> ReferenceReturn:
        return cls(start, end, t0, max(min_duration, SMOOTHSTEP_MAX_SLOPE * abs(end.q_d - start) / speed))

    def at(self, t: float) -> Reference | None:
        """The set-point at message time t s, None once the return is over (``end`` holds from then)."""
        u = (t - self.t0) / self.duration
        if u >= 1.0:
            return None
        u = max(0.0, u)
        delta = self.end.q_d - self.start
        return Reference(self.start + smoothstep(u) * delta, 6.0 * u * (1.0 - u) * delta / self.duration,
                         f"returning to {self.end.q_d:.6g} rad ({self.end.source}) after a gap, "
                         f"{u:.0%} of {self.duration:.3g} s")


class SetPoint:
    """The reference states of one impedance step (see the module); one writer, the step's thread, but for
    :meth:`set`, a single assignment a parameter or subscription callback may make."""

    def __init__(self) -> None:
        self.given_reference: Reference | None = None   # the last reference given
        self.hold: Reference | None = None        # the start-up output angle, until a reference comes
        self._held: Reference | None = None       # the reference set from the held pose
        self._return: ReferenceReturn | None = None   # the set-point's way back after a gap
        self._returning: Reference | None = None      # ... and where it was at the last step
        self._at_step: Reference | None = None    # the reference given at the last step
        self.last_q: float | None = None          # rad, the output angle of the last step

    def set(self, reference: Reference) -> None:
        self.given_reference = reference

    @property
    def reference(self) -> Reference | None:
        """The set-point in force: on the way back after a gap, where it is; else the one given (None before
        a reference and a first sample)."""
        if self._returning is not None:       # (set and cleared with _return)
            return self._returning
        return self.given()

    def given(self) -> Reference | None:
        """The set-point given: the last reference, else the held start-up angle (None before both)."""
        return self.given_reference if self.given_reference is not None else self.hold

    def first_sample(self, q: float) -> None:
        """The very first sample, at output angle q rad: held there until a reference comes."""
        if self.given_reference is None:
            self.hold = Reference(q, 0.0, f"holding the start-up output angle {q:.6g} rad")

    def forget_held(self) -> None:
        """A new hold of the driver began: its first sample takes the held pose afresh."""
        self._held = None

    def hold_pose(self, q: float, tau_E: float, Kd: float, why: str) -> None:
        """A sample while the driver holds: the balanced held pose (unless a reference came during the hold)."""
        if self._held is None or self.given_reference is self._held:
            self.given_reference = self._held = balanced_reference(q, tau_E, Kd, f"while the driver holds ({why})")

    def moved_since_step(self, q: float, tolerance: float) -> bool:
        """Whether the output angle q rad is more than ``tolerance`` rad from the last step's (or no step yet)."""
        return self.last_q is None or abs(q - self.last_q) > tolerance

    def resume(self, q: float, tau_E: float, Kd: float, why: str, t: float, still: bool, return_time: float | None
               ) -> ReferenceReturn | None:
        """Re-initialised at the sample at t s (output angle q rad under tau_E N m at stiffness Kd): a reference
        given since the last step stays, as does the old one if the joint is ``still``; otherwise the
        balanced pose is taken, and with ``return_time`` (an interruption: min. duration, s) the set-point
        returns from it to the one in force before. The return begun, if any."""
        end = self.given()             # (a return's end too)
        self._return = self._returning = None
        if self.given_reference is self._at_step and not still:
            balanced = balanced_reference(q, tau_E, Kd, f"resumed after {why}")
            if return_time is not None and end is not None:
                self._return = ReferenceReturn.towards(balanced.q_d, end, t, return_time)
                self._returning = Reference(balanced.q_d, 0.0, balanced.source)
            else:
                self.given_reference = balanced
        return self._return

    def stepped(self, q: float) -> None:
        """The step goes on with the sample at output angle q rad (after any resume or hold)."""
        self._at_step, self.last_q = self.given_reference, q

    def at(self, t: float, driver_holds: bool) -> Reference:
        """The set-point of the sample at t s: on the way back after a gap (ended by a new reference or a
        hold of the driver), else the one in force."""
        ret = self._return
        if ret is not None:
            here = ret.at(t) if self.given() is ret.end and not driver_holds else None
            if here is not None:
                self._returning = here
                return here
            self._return = self._returning = None
        ref = self.given()
        assert ref is not None
        return ref
