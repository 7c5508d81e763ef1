"""The impedance-controller step: a joint estimate -> the limited motor command of eq. 42 (or a Drop).

Per sample (:class:`~rdja_control.rdja.estimator_step.JointEstimate`: q1, q, q1', q', tau_A2k, tau_E and the
stamp) the step

1. drops a stale stamp (not later than the last step's) or a sample whose output is not q1 + q2 (eq. 18);
2. on the very first sample without a reference, holds the output angle it sees (q_d = q), so starting
   the controller never moves the joint;
3. takes up a pending gain retarget and moves the gains along the bumpless smoothstep ramp
   (:mod:`rdja_control.rdja.ramp`, message time: the ramp is anchored at the first sample after it);
4. predicts the state ``lead_cycles`` periods ahead under the command in flight (delay compensation,
   :class:`~rdja_control.rdja.prediction.StatePredictor`), applies eq. 42
   (:class:`~rdja_control.rdja.impedance.ImpedanceLaw`) and passes the result through every limit
   (:class:`~rdja_control.rdja.command_limits.CommandLimits`: stroke, speed, torque, power).

Safety (:mod:`rdja_control.rdja.command_guard`): a command limited without a break for longer than
``saturation_timeout`` s of message time is answered with one zero command (:attr:`Command.stopped` says
why) and then :class:`Drop` ("stopped") until :meth:`request_resume`. After the input timeout
(:meth:`zero_command`), a stamp gap longer than ``max_gap``, a saturation stop or :meth:`request_resume`,
the next sample re-initialises the step at the pose it finds (bumpless resume: q_d' = 0, no command in
flight, gain ramp finished). The reference stays if one was set during the stop, or, after a gap or
timeout, if the output moved no more than ``resume_tolerance`` rad.

**The return after a gap.** A gap or an input timeout is an interruption, not a stop: nobody asked for a
new set-point, yet the joint may have moved (it ran open loop under its load while the stream stalled).
The step resumes at the balanced pose (below), so its first command holds the load where the joint is,
and then :class:`ReferenceReturn` takes the set-point back to the one in force before, along a smoothstep
whose peak rate is at most :data:`RETURN_SPEED` (and over ``ramp_time`` at least): the user's set-point
survives a stall of the host without a lurch. A reference given meanwhile, or a hold of the driver, ends
the return. After a stop (a saturation stop's ``~/resume``, a hold of the driver: a fault stop, a halt, a
recovery) the step keeps the held pose, as a controller activated on a joint does.

**The balanced pose.** Where the step re-initialises, the new reference is the one whose equilibrium is
the pose found under the load found: from the closed loop M_d q'' + D_d q' + Kd (q - q_d) = tau_E,
q_d = q - tau_E / Kd (:func:`balanced_reference`). Its first command holds the load where the joint is,
as the drives' own hold did: the output neither sags by tau_E / Kd (q_d = q would let the load push it
there, with the overshoot of zeta on the way) nor lurches.

**The driver's hold** (:meth:`driver_holds`, fed by the node from the driver's ``safety`` status): while
the driver's drives hold position by themselves (a fault stop, a halt, the hold after a recovery), the
commands are not applied, so the step re-initialises at every sample at the balanced pose of the held
one (unless a reference came during the hold), the saturation watch and the gain ramp reset. The command
it computes is taken as the one in flight: at rest under the load it is the torque the drives' hold
applies. The driver may apply commands again a little before the step hears of it: those commands hold
the load where it is, so the first command applied, and those until the step hears, start from the held
pose with no lurch and no sag.

Settings that change while samples flow are immutable and swapped in one assignment: :meth:`retarget`
stores a new :class:`Retarget` (the gain targets and the ramp time) that the next sample turns into a ramp
from wherever the gains are then; :meth:`set_reference` stores a new :class:`Reference`. A parameter change
on another thread therefore never needs a lock held across a cycle. The step reads no clock: a replayed
stream gives the same commands bit for bit on one machine (``tests/data/impedance_regression``; on another
CPU, OpenBLAS's kernels may change the law's coefficients in their last bits).

At 1 kHz the step works on plain floats: eq. 42 (:meth:`ImpedanceLaw.torques`) and the limits
(:class:`~rdja_control.rdja.command_limits.CommandLimits`, computed once from the model) take and give
floats, and the one array per sample is the command's tau_Am.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from rdja_control.rdja.command_guard import DEFAULT_SATURATION_TIMEOUT, SaturationWatch, resume_reason
from rdja_control.rdja.command_limits import CommandLimits
from rdja_control.rdja.estimator_step import JointEstimate
from rdja_control.rdja.impedance import ImpedanceGains, ImpedanceLaw
from rdja_control.rdja.prediction import StatePredictor
from rdja_control.rdja.ramp import SMOOTHSTEP_MAX_SLOPE, GainRamp, GainTargets, smoothstep
from rdja_control.step import Drop
from rdja_description.fast import frozen_instance
from rdja_description.rdja.model import RdjaModel

__all__ = ["RETURN_SPEED", "Command", "ImpedanceStep", "Reference", "ReferenceReturn", "Retarget",
           "balanced_reference"]

Vec = npt.NDArray[np.float64]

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


@dataclass(frozen=True)
class Retarget:
    """A live gain change: ramp to ``targets`` over ``ramp_time`` s of message time."""

    targets: GainTargets
    ramp_time: float


@dataclass(frozen=True)
class Command:
    """The command of one sample: tau_Am (2,) N m on the actuator side, and the limits it met."""

    stamp_ns: int
    tau_Am: Vec
    hit: tuple[str, ...]
    stopped: str = ""      # set on the zero command of a saturation stop: why


class ImpedanceStep:
    """eq. 42 per sample with delay compensation, bumpless live gains and every limit (see the module).

    ``predictor`` None: no delay compensation. ``limits`` False leaves the law's torque unlimited (a design
    study's closed loop only; nothing that drives a motor does that).
    """

    def __init__(self, model: RdjaModel, targets: GainTargets, *, predictor: StatePredictor | None = None,
                 M_d: float | None = None, M1d: float | None = None, ramp_time: float = 0.25,
                 limits: bool = True, law: ImpedanceLaw | None = None, max_gap: float = 0.1,
                 saturation_timeout: float = DEFAULT_SATURATION_TIMEOUT, resume_tolerance: float = 0.01) -> None:
        self.model = model
        self.M_d, self.M1d = M_d, M1d
        self.law = law if law is not None else ImpedanceLaw(model, self.gains_for(targets), springs=model.K_r > 0.0)
        self.predictor = predictor
        self.delay_compensation = predictor is not None
        self.limits = bool(limits)
        self._limits = CommandLimits(model, period=None if predictor is None else predictor.period)
        self._J1, self._J2, self._K_r = model.J1, model.J2, float(model.K_r)
        self.ramp_time = float(ramp_time)
        self.targets = targets          # what was asked for last
        self.current = targets          # where the gains are now
        self.ramp: GainRamp | None = None
        self._request: Retarget | None = None
        self._taken: Retarget | None = None
        self._reference: Reference | None = None
        self.hold: Reference | None = None   # the start-up output angle, until a reference comes
        self.inflight = np.zeros(2)
        self.last_ns: int | None = None
        self.steps = 0
        self.max_gap = float(max_gap)
        self.saturation = SaturationWatch(float(saturation_timeout))
        self.resume_tolerance = float(resume_tolerance)
        self.timed_out = False         # zero_command() since the last step
        self.stopped = ""              # why a saturation stop holds the step, empty if none
        self.resume_request = ""
        self.resumes = 0
        self.last_resume = ""
        self.last_q: float | None = None
        self._reference_at_step: Reference | None = None
        self.driver_hold = ""           # why the driver holds the drives (its safety status), empty if not
        self._held_reference: Reference | None = None   # the reference set from the held pose
        self._return: ReferenceReturn | None = None      # the set-point's way back after a gap
        self._returning: Reference | None = None         # ... and where it was at the last step
        self.driver_holds_seen = 0      # holds of the driver the step re-initialised for

    @classmethod
    def for_law(cls, law: ImpedanceLaw, predictor: StatePredictor | None = None, limits: bool = True) -> ImpedanceStep:
        """A step around a given law (its gains are the targets)."""
        g = law.gains
        return cls(law.model, GainTargets(Kd=g.Kd, zeta=g.zeta, zeta1=g.zeta1), predictor=predictor,
                   M_d=g.M_d, M1d=g.M1d, limits=limits, law=law)

    # ------------------------------------------------------------------------------ settings

    def gains_for(self, t: GainTargets) -> ImpedanceGains:
        """The gains of targets t (eq. 29-30, 50); raises ValueError when they are not admissible."""
        return ImpedanceGains.from_targets(self.model, t.Kd, t.zeta, t.zeta1, M_d=self.M_d, M1d=self.M1d)

    def retarget(self, targets: GainTargets, ramp_time: float | None = None) -> None:
        """Ramp the gains to ``targets`` from the next sample on (checked here: ValueError, nothing changes)."""
        self.gains_for(targets)
        request = Retarget(targets, self.ramp_time if ramp_time is None else float(ramp_time))
        GainRamp(start=targets, end=targets, duration=request.ramp_time)   # checks the duration
        self.targets = targets
        self._request = request

    def set_reference(self, reference: Reference) -> None:
        self._reference = reference

    @property
    def reference(self) -> Reference | None:
        """The set-point in force: on the way back after a gap, where it is; else the last one given, else
        the held start-up angle (None before both)."""
        if self._returning is not None:       # (set and cleared with _return)
            return self._returning
        return self._given()

    def _given(self) -> Reference | None:
        """The set-point given: the last reference, else the held start-up angle (None before both)."""
        return self._reference if self._reference is not None else self.hold

    @property
    def ramping(self) -> bool:
        return self.ramp is not None or (self._request is not None and self._request is not self._taken)

    def zero_command(self) -> None:
        """The drives were sent zero torque (input timeout): that is the command in flight now, and the next
        sample resumes (see the module)."""
        self.inflight = np.zeros(2)
        self.timed_out = True

    def request_resume(self, why: str = "~/resume") -> None:
        """Re-initialise at the next sample and command again after a saturation stop."""
        self.resume_request = why

    def driver_holds(self, why: str) -> None:
        """The driver holds the drives (``why``, its safety status) or, with "", follows commands again."""
        if why and not self.driver_hold:
            self.driver_holds_seen += 1
            self._held_reference = None
        self.driver_hold = why

    def _reinit_held(self, q: float, tau_E: float) -> None:
        """One sample while the driver holds: re-initialise at the balanced held pose (see the module); the
        command in flight stays this step's own (at rest, the torque that holds the load)."""
        self._settle()
        if self._held_reference is None or self._reference is self._held_reference:
            self._reference = self._held_reference = balanced_reference(
                q, tau_E, self.law.gains.Kd, f"while the driver holds ({self.driver_hold})")

    def _settle(self) -> None:
        """Start afresh: the gain ramp (or a pending gain request) taken at once, the saturation run
        forgotten."""
        if self.ramp is not None or (self._request is not None and self._request is not self._taken):
            self._taken = self._request
            self.current, self.ramp = self.targets, None
            self.law.set_gains(self.gains_for(self.current))
        self.saturation.reset()

    def _resume(self, q: float, tau_E: float, why: str, t: float) -> None:
        interrupted = not self.stopped and not self.resume_request     # a gap or the input timeout: no stop
        still = interrupted and self.last_q is not None and abs(q - self.last_q) <= self.resume_tolerance
        self._settle()
        self.inflight = np.zeros(2)     # the drives were sent zero torque, or none of the step's commands
        end = self._given()             # (a return's end too)
        self._return = self._returning = None
        if self._reference is self._reference_at_step and not still:
            balanced = balanced_reference(q, tau_E, self.law.gains.Kd, f"resumed after {why}")
            if interrupted and end is not None and not self.driver_hold:
                self._return = ReferenceReturn.towards(balanced.q_d, end, t, self.ramp_time)
                self._returning = Reference(balanced.q_d, 0.0, balanced.source)
            else:
                self._reference = balanced
        self.timed_out, self.stopped, self.resume_request = False, "", ""
        self.resumes += 1
        ref = self.reference
        back = self._return
        self.last_resume = (f"after {why}: q_d = {ref.q_d if ref else q:.6g} rad"
                            + (f", returning to {back.end.q_d:.6g} rad in {back.duration:.3g} s" if back else ""))

    def _reference_now(self, t: float) -> Reference:
        """The set-point of the sample at t s: on the way back after a gap (ended by a new reference or a
        hold of the driver), else the one in force."""
        ret = self._return
        if ret is not None:
            here = ret.at(t) if self._given() is ret.end and not self.driver_hold else None
            if here is not None:
                self._returning = here
                return here
            self._return = self._returning = None
        ref = self._given()
        assert ref is not None
        return ref

    # ------------------------------------------------------------------------------ the step

    def _advance_ramp(self, t: float) -> None:
        request = self._request
        if request is not None and request is not self._taken:
            self._taken = request
            # from where the gains are now (mid-ramp included) to the new targets, anchored at this sample
            self.ramp = GainRamp(start=self.current, end=request.targets, duration=request.ramp_time)
        if self.ramp is None:
            return
        self.ramp = self.ramp.anchored(t)
        self.current = self.ramp.value(t)
        self.law.set_gains(self.gains_for(self.current))
        if self.ramp.done(t):
            self.current = self.ramp.end
            self.ramp = None

    def step(self, e: JointEstimate, inflight: Vec | None = None) -> Command | Drop:
        """The limited command for one estimate, or why it is dropped.

        ``inflight``: the command the drives hold while this one travels (default: the last one returned,
        the bus's one-SYNC transport delay).
        """
        ns, last_ns = e.stamp_ns, self.last_ns
        if last_ns is not None and ns <= last_ns:
            return Drop("stale", f"stamp {ns * 1e-9:.6f} s is not later than the last step's "
                        f"{last_ns * 1e-9:.6f} s")
        q, q1, q2 = e.q, e.q1, e.q2
        v, v1, v2 = e.q_dot, e.q1_dot, e.q2_dot
        tau_A2k, tau_E = e.tau_A2k, e.tau_E
        if abs(q - (q1 + q2)) > 1e-9 + 1e-6 * abs(q) or abs(v - (v1 + v2)) > 1e-9 + 1e-6 * abs(v):
            return Drop("malformed", f"output {q:.6g} rad, {v:.6g} rad/s is not q1 + q2 = {q1 + q2:.6g} rad, "
                        f"{v1 + v2:.6g} rad/s (eq. 18)")
        t = ns * 1e-9
        if last_ns is None and self._reference is None:
            self.hold = Reference(q, 0.0, f"holding the start-up output angle {q:.6g} rad")
        why = resume_reason(None if last_ns is None else last_ns * 1e-9, t, self.max_gap,
                            self.timed_out, self.resume_request)
        self.last_ns = ns
        if why:
            self._resume(q, tau_E, why, t)
        if self.driver_hold:
            self._reinit_held(q, tau_E)
        self._reference_at_step, self.last_q = self._reference, q
        if self.stopped:
            return Drop("stale", f"stopped: {self.stopped}")
        if self.ramp is not None or (self._request is not None and self._request is not self._taken):  # ramping
            self._advance_ramp(t)
        ref = self._reference_now(t)
        u = self.inflight if inflight is None else inflight
        # (the sample's state, in flight and tau_E: the power over the period the command acts in)
        sample = (e.q_A2e, v1 / self._J1, e.q_A2_dot, float(u[0]), float(u[1]), tau_E)
        try:
            if self.delay_compensation and self.predictor is not None:
                q1, q, v1, v, tau_A2k = self.predictor.predict_joint(q1, q, v1, v, tau_A2k, u, tau_E)
            raw1, raw2 = self.law.torques(q1, q, v1, v, tau_A2k, tau_E, ref.q_d, ref.q_d_dot)
            if self.limits:
                J1, J2, K_r = self._J1, self._J2, self._K_r
                q_A2e = -tau_A2k / K_r if K_r > 0.0 else (q - q1) / J2
                tau1, tau2, hit = self._limits.apply(raw1, raw2, v1 / J1, (v - v1) / J2, q_A2e, sample)
            else:
                tau1, tau2, hit = raw1, raw2, ()
        except ValueError as exc:  # an overflow from values that are finite but absurd
            return Drop("malformed", f"no command from this sample: {exc}")
        if self.saturation.exceeded(t, bool(hit)):
            self.inflight = np.zeros(2)
            self.stopped = (f"command limited ({', '.join(hit)}) for {t - (self.saturation.since or t):.3f} s "
                            f"without a break (saturation_timeout {self.saturation.limit:g} s): law "
                            f"{np.round(np.array((raw1, raw2)), 4).tolist()} N m, limited to "
                            f"{np.round(np.array((tau1, tau2)), 4).tolist()} N m, "
                            f"limits {np.round(self.model.tau_A_max, 4).tolist()} N m; zero torque, stopped until "
                            "a resume")
            return Command(ns, np.zeros(2), hit, stopped=self.stopped)
        tau_Am = np.array((tau1, tau2))
        self.inflight = tau_Am
        self.steps += 1
        return frozen_instance(Command, {"stamp_ns": ns, "tau_Am": tau_Am, "hit": hit, "stopped": ""})
