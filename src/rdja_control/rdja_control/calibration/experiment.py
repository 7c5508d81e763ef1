"""The calibration experiment: phases of motor excitation and known output loads that make each parameter of
eq. 40-41 observable, and the tracking law that drives them through the driver's ``actuator_commands``.

The controller is off: the experiment is its own law, one command per sample of the drives (in lockstep the
plant waits for it; in wall clock the driver applies the newest, within its ``command_timeout``). Each
actuator tracks a reference r(t) (rad, with its rates) by a PD law with the nominal model's feed-forward,

    tau_Am = M_A r'' + [0, K_r r_2] - Jᵀ tau_E,load + Kp (r - q_A) + Kd (r' - q_A')        (eq. 40-41)

or, where a phase leaves actuator 2 free, only a light damping -kd2 q_A2' plus an open-loop torque. The
feed-forward uses the nominal parameter set: the identification never needs it to be right (the fit reads
the torques the drives applied, not the references), it only keeps the motion near the plan. Every command
is clipped at ``torque_share`` of the actuator limits N tau_m,max (eq. 46) and, while motoring, at
``power_share`` of P_max (eq. 47: the drive's own power limit would cut the torque within a period, and
its one reported effort per period would then not be the torque that acted), and the experiment stops
commanding (the driver's command timeout then stops and holds the joint) when actuator 2 comes within
``stroke_share`` of the spring stroke (eq. 44) or actuator 1 beyond ``q1_max`` rad. Near its spring mode
actuator 2's tracking error is amplified by the mode's light damping whenever the joint is not the nominal
one (its mode shifted by the unknown spring and inertia), so a speed governor brakes actuator 2 beyond
``speed2_max`` rad/s, -``governor_gain`` (|q_A2'| - speed2_max) sign(q_A2'): the driver's stop check (the
spring-held actuator's braking distance within the stroke) would otherwise stop the drives at about 20 rad/s.

The phases and what each makes observable (section "identifiability" of :mod:`rdja_control.calibration`):

1. ``multisine``: both actuators track multisines on interleaved lines (decorrelated accelerations, the
   spring deflected from static up to beyond the spring mode): M_A (M_A11, M_A12, M_A22), K_r / gains;
2. ``speeds1``: actuator 1 at constant speeds from far below motor 1's Stribeck velocity to 14 rad/s,
   there and back, while actuator 2 oscillates (the output's speed changes sign while actuator 1's does
   not): motor 1's Coulomb, breakaway (Stribeck curve) and viscous friction, and the output's;
3. ``speeds2``: actuator 2 likewise within a few hundredths of a radian of the spring zero: motor 2's;
4. ``resonance``: actuator 2 at large amplitude near its spring mode (the motor's torque small, its speed
   high, at most 14 rad/s: faster, the driver's stop check finds that the spring-held actuator could no
   longer stop before the stroke, with its braking distance tripled, and stops the drives), at several
   speeds, while actuator 1 swings: motor 2's viscous friction apart from its Coulomb friction and from the
   output's viscous friction (in actuator 2's equation J2 b_out J q_A' is as large as N2² b2 q_A2', and only
   an output speed other than J2 q_A2' tells them apart), the spring against the inertia;
5. ``loaded``: a known output load in steps (a calibrated weight on a lever, or the simulation's
   ``sim/external_wrench``) while actuator 1 holds and actuator 2 is free: the spring deflects by
   J2 tau_E / K_r and actuator 1 balances J1 tau_E: the absolute scale (torque gains, K_r, inertias).

ROS-free: the node :mod:`rdja_control.composed.calibration` runs it on the samples.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from rdja_control.calibration.signals import Multisine, Signal, Sinusoid, SpeedSweep, Zero
from rdja_description.rdja.model import RdjaModel

__all__ = ["ExcitationPlan", "Phase", "Steps", "TrackingGains", "plan_experiment"]


@dataclass(frozen=True)
class Steps(Signal):
    """Piecewise constant levels (N m), each for ``dwell`` s, with raised-cosine transitions of ``ramp`` s; zero
    before, after, and at both ends."""

    levels: Sequence[float]
    dwell: float
    ramp: float = 0.1

    @property
    def duration(self) -> float:  # type: ignore[override]
        return (len(self.levels) + 1) * self.dwell

    def at(self, t: float) -> tuple[float, float, float]:
        if not 0.0 <= t <= self.duration:
            return 0.0, 0.0, 0.0
        seq = [0.0, *self.levels, 0.0]
        k = min(int(t // self.dwell), len(seq) - 2)
        u = t - k * self.dwell
        lo, hi = seq[k], seq[k + 1]
        if u >= self.dwell - self.ramp:                 # moving to the next level
            s = (u - (self.dwell - self.ramp)) / self.ramp
            w = math.pi / self.ramp
            d = hi - lo
            return (lo + d * 0.5 * (1.0 - math.cos(math.pi * s)), d * 0.5 * w * math.sin(math.pi * s),
                    d * 0.5 * w * w * math.cos(math.pi * s))
        return lo, 0.0, 0.0


@dataclass(frozen=True)
class Phase:
    """One stretch of the experiment: references of actuator 1 and 2 (None: actuator 2 free, damped only), an
    open-loop torque on actuator 2 (N m), the known output load (N m), what it makes observable."""

    name: str
    purpose: str
    ref1: Signal
    ref2: Signal | None
    torque2: Signal
    load: Signal

    @property
    def duration(self) -> float:
        return max(s.duration for s in (self.ref1, self.ref2 or Zero(), self.torque2, self.load))


@dataclass(frozen=True)
class TrackingGains:
    """The tracking law's gains: actuator 1 (N m/rad, N m s/rad), actuator 2 tracked, actuator 2 free."""

    kp1: float = 40.0
    kd1: float = 1.0
    kp2: float = 60.0
    kd2: float = 0.3
    kd2_free: float = 0.1


class ExcitationPlan:
    """The phases in order, and the command of any sample (see the module)."""

    def __init__(self, model: RdjaModel, phases: Sequence[Phase], gains: TrackingGains | None = None,
                 torque_share: float = 0.8, stroke_share: float = 0.85, q1_max: float = 5.5,
                 power_share: float = 0.6, speed2_max: float = 14.5, governor_gain: float = 1.5) -> None:
        if not phases:
            raise ValueError("an experiment needs at least one phase")
        self.model = model
        self.phases = tuple(phases)
        self.gains = gains if gains is not None else TrackingGains()
        self.starts = []
        t = 0.0
        for p in self.phases:
            self.starts.append(t)
            t += p.duration
        self.duration = t
        self.cap = tuple(float(x) * torque_share for x in model.tau_A_max)
        self.power = tuple(float(p) * power_share for p in model.power_max)
        self.stroke_limit = stroke_share * float(model.stroke)
        self.q1_max = float(q1_max)
        self.speed2_max, self.governor_gain = float(speed2_max), float(governor_gain)
        M = model.M_A
        self._M = (float(M[0, 0]), float(M[0, 1]), float(M[1, 1]))
        self._J1, self._J2, self._K_r = model.J1, model.J2, float(model.K_r)

    def phase_at(self, t: float) -> tuple[int, float]:
        """(index of the phase at t s from the start, time into it); the last phase after the end."""
        k = 0
        for i, s in enumerate(self.starts):
            if t >= s:
                k = i
        return k, t - self.starts[k]

    def load(self, t: float) -> float:
        """The known output load at t s from the start, N m (zero before and after)."""
        if t < 0.0 or t >= self.duration:
            return 0.0
        k, u = self.phase_at(t)
        return self.phases[k].load.at(u)[0]

    def unsafe(self, q_A: Sequence[float]) -> str:
        """Why the experiment must stop at the measured q_A (rad), or ""."""
        q1, q2 = float(q_A[0]), float(q_A[1])
        if abs(q2) > self.stroke_limit:
            share = self.stroke_limit / self.model.stroke
            return (f"actuator2 at {q2:+.4f} rad, beyond {self.stroke_limit:.4f} rad ({share:.0%} of the spring "
                    f"stroke {self.model.stroke:.4f} rad, eq. 44)")
        if abs(q1) > self.q1_max:
            return f"actuator1 at {q1:+.4f} rad, beyond {self.q1_max:g} rad"
        return ""

    def command(self, t: float, q_A: Sequence[float], v_A: Sequence[float]) -> tuple[float, float]:
        """tau_Am (N m, actuator side) for the sample at t s with positions q_A (rad) and speeds v_A (rad/s)."""
        if t < 0.0 or t >= self.duration:
            k, u = (0, 0.0) if t < 0.0 else (len(self.phases) - 1, self.phases[-1].duration)
        else:
            k, u = self.phase_at(t)
        p, g = self.phases[k], self.gains
        M11, M12, M22 = self._M
        tau_E = p.load.at(u)[0]
        r1, w1, a1 = p.ref1.at(u)
        q1, q2 = float(q_A[0]), float(q_A[1])
        v1, v2 = float(v_A[0]), float(v_A[1])
        w2 = 0.0
        if p.ref2 is not None:
            r2, w2, a2 = p.ref2.at(u)
            tau2 = (M12 * a1 + M22 * a2 + self._K_r * r2 - self._J2 * tau_E
                    + g.kp2 * (r2 - q2) + g.kd2 * (w2 - v2))
        else:
            a2 = 0.0
            tau2 = -g.kd2_free * v2
        tau2 += p.torque2.at(u)[0]
        excess = abs(v2) - self.speed2_max
        if excess > 0.0:                                # the speed governor (module)
            tau2 -= math.copysign(self.governor_gain * excess, v2)
        tau1 = M11 * a1 + M12 * a2 - self._J1 * tau_E + g.kp1 * (r1 - q1) + g.kd1 * (w1 - v1)
        c1, c2 = self.cap
        return (self._powered(min(max(tau1, -c1), c1), v1, max(abs(v1), abs(w1)), 0),
                self._powered(min(max(tau2, -c2), c2), v2, max(abs(v2), abs(w2)), 1))

    def _powered(self, tau: float, v: float, speed: float, i: int) -> float:
        """``tau`` (N m) while motoring (tau v >= 0 at the measured speed ``v``) at most ``power_share`` of P_max /
        ``speed`` (eq. 47; the larger of the measured and the planned speed, rad/s): the drive's own power limit
        would otherwise cut the torque within the period, and the effort it reports (one value per period) would
        not be the torque that acted. A braking torque is not limited by power (neither is the drive's)."""
        if tau * v < 0.0:
            return tau
        cap = self.power[i] / speed if speed > 0.0 else math.inf
        return min(max(tau, -cap), cap)

    def describe(self) -> list[dict[str, object]]:
        """The phases for a report: name, purpose, start and duration (s)."""
        return [{"name": p.name, "purpose": p.purpose, "t_start": s, "duration": p.duration}
                for p, s in zip(self.phases, self.starts, strict=True)]


def _resonance(model: RdjaModel, omegas: Sequence[float], speeds: Sequence[float], dwell: float, budget: float,
               amplitude: float) -> tuple[Signal, ...]:
    """Actuator 2 at each of ``omegas`` (rad/s) near its spring mode with peak speed ``speeds`` (rad/s): its
    amplitude the least of speed / omega, ``amplitude`` (rad) and what ``budget`` N m of motor torque gives there
    by the nominal model, |K_r - M_A22 w²|. Several speeds: the viscous friction against the Coulomb friction
    (b v against F_C sign(v): a single amplitude leaves them nearly collinear)."""
    M22, K_r = float(model.M_A[1, 1]), float(model.K_r)
    return tuple(Sinusoid(dwell, w, min(v / w, amplitude, budget / max(abs(K_r - M22 * w * w), 1e-9)))
                 for w, v in zip(omegas, speeds, strict=True))


class _Sequence(Signal):
    """Signals one after the other."""

    def __init__(self, parts: Sequence[Signal]) -> None:
        self.parts = tuple(parts)
        self.duration = sum(p.duration for p in self.parts)

    def at(self, t: float) -> tuple[float, float, float]:
        for p in self.parts:
            if t <= p.duration:
                return p.at(t)
            t -= p.duration
        return 0.0, 0.0, 0.0


def plan_experiment(model: RdjaModel, scale: float = 1.0) -> ExcitationPlan:
    """The calibration experiment for a joint of (nominal) ``model``; ``scale`` stretches every phase's length
    (1: the full experiment, about a minute of the joint's time; 0.4: a short one)."""
    if not (math.isfinite(scale) and 0.1 <= scale <= 10.0):
        raise ValueError(f"scale must be in [0.1, 10], got {scale}")
    s = scale
    stroke = float(model.stroke)
    ms_time = max(4.0, 10.0 * s)
    multisine = Phase(
        "multisine", "M_A11, M_A12, M_A22 and K_r: decorrelated accelerations of both actuators, 1-60 Hz",
        Multisine(ms_time, 0.5, 1.0, 60.0, x_max=0.3, a_max=800.0, step=2, offset=0),
        Multisine(ms_time, 0.5, 1.0, 60.0, x_max=0.03 * stroke / 0.331, a_max=800.0, step=2, offset=1),
        Zero(), Zero())
    speeds1 = SpeedSweep((0.03, 0.06, 0.12, 0.25, 0.5, 1.0, 2.0, 4.0, 8.0, 12.0), hold=0.5 * s + 0.2,
                         travel=3.0, accel=50.0)
    friction1 = Phase(
        "speeds1", "motor 1's Coulomb, breakaway (Stribeck) and viscous friction, and the output's: actuator 1 "
        "at constant speeds there and back while actuator 2 oscillates",
        speeds1, Multisine(speeds1.duration, 0.5, 2.0, 20.0, x_max=0.004, a_max=300.0), Zero(), Zero())
    slow1 = SpeedSweep((0.015, 0.03, 0.06, 0.1, 0.15, 0.3), hold=0.5 * s + 0.1, travel=0.5, accel=20.0)
    friction_out = Phase(
        "output", "the output's breakaway (Stribeck) friction: actuator 1 slow while actuator 2 holds (the output "
        "at J1 times actuator 1's speed, motor 1's curve known from speeds1)",
        slow1, Zero(slow1.duration), Zero(), Zero())
    speeds2 = SpeedSweep((0.02, 0.03, 0.05, 0.08, 0.12, 0.2, 0.3, 0.5, 1.0), hold=0.3 * s + 0.1,
                         travel=0.022 * stroke / 0.331, accel=30.0)
    friction2 = Phase(
        "speeds2", "motor 2's Coulomb and breakaway (Stribeck) friction, and the output's: actuator 2 at constant "
        "speeds within a few hundredths of a radian of the spring zero while actuator 1 holds (the output at "
        "J2 times actuator 2's speed: the two Stribeck curves on their own speed scales)",
        Zero(speeds2.duration), speeds2, Zero(), Zero())
    dwell = max(1.0, 2.5 * s)
    resonance_parts = _resonance(model, (260.0, 280.0, 300.0, 320.0, 340.0), (4.0, 7.0, 10.0, 12.0, 14.0), dwell,
                                 budget=4.0, amplitude=0.12 * stroke)
    resonance = _Sequence(resonance_parts)
    reso = Phase(
        "resonance", "motor 2's viscous friction at high speed and the spring against the inertia: actuator 2 "
        "near its spring mode, while actuator 1 swings at up to 3.6 rad/s (the output's speed then differs from "
        "J2 times actuator 2's: its viscous friction apart from motor 2's)",
        Sinusoid(resonance.duration, 3.0, 1.2, fade=0.5), resonance, Zero(), Zero())
    load_dwell = max(0.8, 1.5 * s)
    levels = (8.0, -8.0, 16.0, -16.0, 4.0, -4.0)
    load = Steps(levels, load_dwell)
    loaded = Phase(
        "loaded", "the scale: a known output load in steps (the torque gains against it, K_r from the spring's "
        "deflection J2 tau_E / K_r); actuator 1 holds it, actuator 2 is free",
        Multisine(load.duration, 0.5, 1.0, 40.0, x_max=0.1, a_max=400.0, step=2, offset=0), None,
        Multisine(load.duration, 0.5, 2.0, 60.0, x_max=2.0, a_max=1e9, step=2, offset=1), load)
    hold = Phase("hold", "settle: the joint held at its start", Zero(0.5), Zero(0.5), Zero(), Zero())
    return ExcitationPlan(model, (hold, multisine, friction1, friction_out, friction2, reso, loaded))
