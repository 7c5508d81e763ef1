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
   (:class:`~rdja_control.rdja.impedance.ImpedanceLaw`), for a calibrated joint adds the friction and divides
   by the torque gains (``compensation``, :class:`~rdja_control.rdja.compensation.CompensationLaw`: the
   prediction then takes the command in flight net of them), and passes the result through every limit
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

The step is three collaborating parts and the law: :class:`~rdja_control.rdja.ramp.GainSchedule` (the
targets, the ramp, the law's gains), :class:`~rdja_control.rdja.setpoint.SetPoint` (the reference given, the
start-up hold, the held pose, the return after a gap) and :class:`~rdja_control.rdja.command_guard.ResumeGuard`
(the saturation watch, a stop, the input timeout, a resume asked for, the driver's hold); the step itself
keeps the law, the prediction, the limits, the command in flight and the last stamp.

At 1 kHz the step works on plain floats: eq. 42 (:meth:`ImpedanceLaw.torques`) and the limits
(:class:`~rdja_control.rdja.command_limits.CommandLimits`, computed once from the model) take and give
floats, and the one array per sample is the command's tau_Am.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from rdja_control.rdja.command_guard import DEFAULT_SATURATION_TIMEOUT, ResumeGuard, SaturationWatch
from rdja_control.rdja.command_limits import CommandLimits
from rdja_control.rdja.compensation import CompensationLaw
from rdja_control.rdja.estimator_step import JointEstimate
from rdja_control.rdja.impedance import ImpedanceGains, ImpedanceLaw
from rdja_control.rdja.prediction import StatePredictor
from rdja_control.rdja.ramp import GainSchedule, GainTargets, Retarget
from rdja_control.rdja.setpoint import RETURN_SPEED, Reference, ReferenceReturn, SetPoint, balanced_reference
from rdja_control.step import Drop
from rdja_description.fast import frozen_instance
from rdja_description.rdja.model import RdjaModel

__all__ = ["RETURN_SPEED", "Command", "ImpedanceStep", "Reference", "ReferenceReturn", "Retarget",
           "balanced_reference"]

Vec = npt.NDArray[np.float64]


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
                 saturation_timeout: float = DEFAULT_SATURATION_TIMEOUT, resume_tolerance: float = 0.01,
                 compensation: CompensationLaw | None = None) -> None:
        self.model = model
        #: Torque gains and friction of a calibrated joint (None: eq. 42 alone, bit for bit as without it).
        self.compensation = compensation
        self.gains = GainSchedule(model, targets, ramp_time, M_d=M_d, M1d=M1d, law=law)
        self.law = self.gains.law
        self.predictor = predictor
        self.delay_compensation = predictor is not None
        self.limits = bool(limits)
        self._limits = CommandLimits(model, period=None if predictor is None else predictor.period)
        self._J1, self._J2, self._K_r = model.J1, model.J2, float(model.K_r)
        self.setpoint = SetPoint()
        self.guard = ResumeGuard(max_gap, saturation_timeout, resume_tolerance)
        self.inflight = np.zeros(2)
        self.last_ns: int | None = None
        self.steps = 0

    @classmethod
    def for_law(cls, law: ImpedanceLaw, predictor: StatePredictor | None = None, limits: bool = True) -> ImpedanceStep:
        """A step around a given law (its gains are the targets)."""
        g = law.gains
        return cls(law.model, GainTargets(Kd=g.Kd, zeta=g.zeta, zeta1=g.zeta1), predictor=predictor,
                   M_d=g.M_d, M1d=g.M1d, limits=limits, law=law)

    # ------------------------------------------------------------------------------ settings

    def gains_for(self, t: GainTargets) -> ImpedanceGains:
        """The gains of targets t (eq. 29-30, 50); raises ValueError when they are not admissible."""
        return self.gains.gains_for(t)

    def retarget(self, targets: GainTargets, ramp_time: float | None = None) -> None:
        """Ramp the gains to ``targets`` from the next sample on (checked here: ValueError, nothing changes)."""
        self.gains.retarget(targets, ramp_time)

    @property
    def targets(self) -> GainTargets:
        """The gain targets asked for last."""
        return self.gains.targets

    @property
    def ramp_time(self) -> float:
        """s of message time a retarget ramps over."""
        return self.gains.ramp_time

    @ramp_time.setter
    def ramp_time(self, value: float) -> None:
        self.gains.ramp_time = float(value)

    @property
    def ramping(self) -> bool:
        return self.gains.ramping

    def set_reference(self, reference: Reference) -> None:
        self.setpoint.set(reference)

    @property
    def reference(self) -> Reference | None:
        """The set-point in force: on the way back after a gap, where it is; else the last one given, else
        the held start-up angle (None before both)."""
        return self.setpoint.reference

    @property
    def hold(self) -> Reference | None:
        """The start-up output angle held until a reference comes (None before the first sample)."""
        return self.setpoint.hold

    @property
    def max_gap(self) -> float:
        """s: a longer gap between sample stamps re-initialises the step."""
        return self.guard.max_gap

    @max_gap.setter
    def max_gap(self, value: float) -> None:
        self.guard.max_gap = float(value)

    @property
    def resume_tolerance(self) -> float:
        """rad: after an interruption the reference stays if the output moved no more than this."""
        return self.guard.resume_tolerance

    @resume_tolerance.setter
    def resume_tolerance(self, value: float) -> None:
        self.guard.resume_tolerance = float(value)

    @property
    def saturation(self) -> SaturationWatch:
        return self.guard.saturation

    @property
    def stopped(self) -> str:
        """Why a saturation stop holds the step ("" if none)."""
        return self.guard.stopped

    @property
    def resumes(self) -> int:
        return self.guard.resumes

    @property
    def last_resume(self) -> str:
        return self.guard.last_resume

    @property
    def driver_hold(self) -> str:
        """Why the driver holds the drives ("" while they follow commands)."""
        return self.guard.driver_hold

    @property
    def driver_holds_seen(self) -> int:
        return self.guard.driver_holds_seen

    def zero_command(self) -> None:
        """The drives were sent zero torque (input timeout): that is the command in flight now, and the next
        sample resumes (see the module)."""
        self.inflight = np.zeros(2)
        self.guard.timed_out = True

    def request_resume(self, why: str = "~/resume") -> None:
        """Re-initialise at the next sample and command again after a saturation stop."""
        self.guard.resume_request = why

    def driver_holds(self, why: str) -> None:
        """The driver holds the drives (``why``, its safety status) or, with "", follows commands again."""
        if self.guard.driver_holds(why):
            self.setpoint.forget_held()

    # ------------------------------------------------------------------------------ re-initialising

    def _settle(self) -> None:
        """Start afresh: the gain ramp (or a pending gain request) taken at once, the saturation run
        forgotten."""
        self.gains.settle()
        self.guard.saturation.reset()

    def _resume(self, q: float, tau_E: float, why: str, t: float) -> None:
        guard, setpoint = self.guard, self.setpoint
        interrupted = guard.interrupted        # a gap or the input timeout: no stop
        still = interrupted and not setpoint.moved_since_step(q, guard.resume_tolerance)
        self._settle()
        self.inflight = np.zeros(2)     # the drives were sent zero torque, or none of the step's commands
        back = setpoint.resume(q, tau_E, self.law.gains.Kd, why, t, still,
                               self.gains.ramp_time if interrupted and not guard.driver_hold else None)
        ref = setpoint.reference
        guard.resumed(f"after {why}: q_d = {ref.q_d if ref else q:.6g} rad"
                      + (f", returning to {back.end.q_d:.6g} rad in {back.duration:.3g} s" if back else ""))

    # ------------------------------------------------------------------------------ the step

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
        guard, setpoint = self.guard, self.setpoint
        if last_ns is None:
            setpoint.first_sample(q)
        why = guard.reason(last_ns, t)
        self.last_ns = ns
        if why:
            self._resume(q, tau_E, why, t)
        held = guard.driver_hold
        if held:          # the commands are not applied: re-initialised at the balanced held pose (module);
            self._settle()    # the command in flight stays this step's own (at rest, the torque holding the load)
            setpoint.hold_pose(q, tau_E, self.law.gains.Kd, held)
        setpoint.stepped(q)
        if guard.stopped:
            return Drop("stale", f"stopped: {guard.stopped}")
        if self.gains.ramping:
            self.gains.advance(t)
        ref = setpoint.at(t, bool(held))
        u: Vec | tuple[float, float] = self.inflight if inflight is None else inflight
        # (the sample's state, in flight and tau_E: the power over the period the command acts in)
        sample = (e.q_A2e, v1 / self._J1, e.q_A2_dot, float(u[0]), float(u[1]), tau_E)
        comp = self.compensation
        try:
            if comp is not None:          # the net torque of the command in flight, at the sample's speeds
                w1, w2 = v1 / self._J1, (v - v1) / self._J2
                u = comp.applied(float(u[0]), float(u[1]), w1, w2)
            if self.delay_compensation and self.predictor is not None:
                q1, q, v1, v, tau_A2k = self.predictor.predict_joint(q1, q, v1, v, tau_A2k, u, tau_E)
            raw1, raw2 = self.law.torques(q1, q, v1, v, tau_A2k, tau_E, ref.q_d, ref.q_d_dot)
            if comp is not None:          # the command that gives eq. 42's torque net over the period it acts in
                p1, p2 = v1 / self._J1, (v - v1) / self._J2      # (predicted to its middle: the speed change
                lead = self.predictor.lead_cycles if self.delay_compensation and self.predictor else 0.0
                scale = 1.0 / lead if lead > 0.0 else 0.0        # over a period, from the prediction's)
                raw1, raw2 = comp.command(raw1, raw2, p1, p2, (p1 - w1) * scale, (p2 - w2) * scale)
            if self.limits:
                J1, J2, K_r = self._J1, self._J2, self._K_r
                q_A2e = -tau_A2k / K_r if K_r > 0.0 else (q - q1) / J2
                tau1, tau2, hit = self._limits.apply(raw1, raw2, v1 / J1, (v - v1) / J2, q_A2e, sample)
            else:
                tau1, tau2, hit = raw1, raw2, ()
        except ValueError as exc:  # an overflow from values that are finite but absurd
            return Drop("malformed", f"no command from this sample: {exc}")
        saturation = guard.saturation
        if saturation.exceeded(t, bool(hit)):
            self.inflight = np.zeros(2)
            guard.stopped = (f"command limited ({', '.join(hit)}) for {t - (saturation.since or t):.3f} s "
                             f"without a break (saturation_timeout {saturation.limit:g} s): law "
                             f"{np.round(np.array((raw1, raw2)), 4).tolist()} N m, limited to "
                             f"{np.round(np.array((tau1, tau2)), 4).tolist()} N m, "
                             f"limits {np.round(self.model.tau_A_max, 4).tolist()} N m; zero torque, stopped until "
                             "a resume")
            return Command(ns, np.zeros(2), hit, stopped=guard.stopped)
        tau_Am = np.array((tau1, tau2))
        self.inflight = tau_Am
        self.steps += 1
        return frozen_instance(Command, {"stamp_ns": ns, "tau_Am": tau_Am, "hit": hit, "stopped": ""})
