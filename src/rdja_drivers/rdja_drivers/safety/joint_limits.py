"""URDF joint limits on every sample: hard limits that stop the drives, soft limits that cut commands.

The limits come from the mechanism's URDF in rdja_description
(:func:`rdja_description.joint_limits.read_joint_limits`), and from the hardware file where the URDF has
no joint for a quantity:

* RDJ-DA (``rdja_bench.urdf``): ``actuator1``, ``actuator2`` (q_A, rad on the actuator side; velocity;
  effort tau_A, N m) and ``output`` (q = J q_A, eq. 3; position and velocity: its torque is not measured
  at the drives, the estimator gives it);
* arm (``arm_2link.urdf``): ``joint1``, ``joint2`` (theta from the joint encoders; position, velocity);
  the motors ``mono``, ``flexor``, ``extensor`` have no URDF joint: speed and torque from the hardware file.

**Hard** limits: a sample beyond one, or one that could no longer stop before it, is a violation naming
the joint, the value and the limit; the driver stops the drives. "Could no longer stop": the position
the quantity reaches at its measured speed over the **reaction time** plus three times the distance its
drive needs to brake at its torque limit (eq. 46) is beyond the limit. The reaction time is
``brake_time`` plus the driver's **latency**: how long after a sample's SYNC the next sample is checked
and its stop reaches the drives (measured by the supervisor, peak-held, at most
:data:`~rdja_drivers.safety.supervisor.LATENCY_BOUND`), so the check acts on a sample that is already
that old when the hold begins, and the hold starts before the hard limit. A quantity a spring pulls back
(actuator 2, the springs' stroke, eq. 44) is extrapolated over a quarter period of its spring mode at the
most (:meth:`Channel.quarter_period`, 5.5 ms: K_r = 444 N m/rad on M_A2 = 5.4e-3 kg m^2, 45 Hz): a free
extrapolation over the reaction time would carry a spring oscillation of a few mrad past the stroke.
**Soft** limits lie a ``margin`` (a fraction of each range) inside the hard ones: in torque mode a
torque that would push a quantity already at its soft limit further out is cut to zero (both actuators
move the output, so each actuator torque whose share pushes the output out is cut). The actuators' soft
position limits are also written as the drives' software position limits (0x607D) where a drive has
them, but the master does not rely on those in torque mode (CiA 402 defines 0x607D for the position
modes): this cut and the hard limits' predictive stop are what keep a torque-mode joint inside. In
position mode the set-points are motor angles, not joint angles; the drives' speed limit applies and the
joints have the hard check only.
ROS-free; :meth:`LimitMonitor.check` and :meth:`LimitMonitor.cut_torques` run once per SYNC.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from operator import mul

from rdja_description.joint_limits import JointLimit, read_joint_limits
from rdja_description.params import ArmParams, RdjaParams
from rdja_description.rdja.model import RdjaModel
from rdja_drivers.hardware import HardwareSpec

__all__ = ["Channel", "LimitMonitor", "limits_of"]

#: Safety factor on the braking distance (a load may push against the brake, the host may be late).
STOP_FACTOR = 3.0
#: Measured efforts are quantised to a thousandth of the rated torque: this much over the limit is noise.
EFFORT_TOLERANCE = 0.01


@dataclass(frozen=True)
class Channel:
    """One limited quantity: a combination of the actuator vector, or one joint-encoder angle."""

    limit: JointLimit
    coeffs: tuple[float, ...] = ()      # over the actuator positions (q = coeffs . q_A); empty: a joint
    joint: int = -1                     # index into the joint encoders
    actuator: int = -1                  # index of the drive whose effort this is (-1: effort not measured)
    inertia: float = 0.0                # kg m^2 it brakes (0: braking distance not modelled)
    torque: float = 0.0                 # N m, the most its drive can brake with
    stiffness: float = 0.0              # N m/rad of a spring that pulls it back to 0 (actuator 2: K_r)

    def stopping_distance(self, speed: float) -> float:
        """Distance, rad, the drive needs to stop from ``speed`` rad/s braking at its torque limit (eq. 46;
        the power limit caps motoring torque only, ``rdja_description.rdja.limits``): M v^2 / 2 tau."""
        M, tau = self.inertia, self.torque
        if M <= 0.0 or tau <= 0.0:
            return 0.0
        return M * speed * speed / (2.0 * tau)

    def quarter_period(self) -> float:
        """s: a quarter period of the spring mode sqrt(K / M) of a quantity a spring holds (inf without):
        the spring turns any motion round within it, so no free extrapolation runs longer."""
        K, M = self.stiffness, self.inertia
        if K <= 0.0 or M <= 0.0:
            return math.inf
        return 0.5 * math.pi / math.sqrt(K / M)


def limits_of(hw: HardwareSpec) -> list[Channel]:
    """The limited quantities of a hardware file's mechanism, with their limits."""
    params = hw.params
    urdf = read_joint_limits(params.urdf)
    n = len(hw.drives)

    def unit(i: int) -> tuple[float, ...]:
        return tuple(1.0 if k == i else 0.0 for k in range(n))

    out: list[Channel] = []
    if isinstance(params, RdjaParams):
        model = RdjaModel.from_params(params)
        J = model.J
        for i, d in enumerate(hw.drives):
            out.append(Channel(_need(urdf, d.name, params.urdf.name), unit(i), actuator=i,
                               inertia=float(model.M_A[i, i]), torque=d.tau_A_max,
                               stiffness=float(model.K_r) if i == 1 else 0.0))    # the springs act on q_A2
        out.append(Channel(_need(urdf, "output", params.urdf.name), (float(J[0]), float(J[1]))))
    else:
        assert isinstance(params, ArmParams)
        for i, d in enumerate(hw.drives):
            out.append(Channel(JointLimit(d.name, None, None, d.speed_A_max, d.tau_A_max, hw.source), unit(i),
                               actuator=i))
        for j, enc in enumerate(hw.joint_encoders):
            out.append(Channel(_need(urdf, enc.name, params.urdf.name), joint=j))
    return out


def _need(urdf: dict[str, JointLimit], name: str, where: str) -> JointLimit:
    if name not in urdf:
        raise ValueError(f"{where}: no <limit> for joint {name!r}")
    return urdf[name]


#: What :meth:`LimitMonitor.check` needs of one channel, as plain values: (index, channel, coeffs, joint,
#: upper rad (inf: none), lower rad (-inf: none), velocity rad/s (inf: none), actuator of the effort check
#: (-1: none), effort bound N m, quarter period s, braking inertia kg m^2 (0: not modelled), 2 x braking
#: torque N m).
_Check = tuple[int, Channel, tuple[float, ...], int, float, float, float, int, float, float, float, float]
#: What :meth:`LimitMonitor.cut_torques` needs of one actuator channel: (coeffs, (index, coeff) pairs,
#: soft lower, soft upper, soft velocity limit (None: none)).
_Cut = tuple[tuple[float, ...], tuple[tuple[int, float], ...], float | None, float | None, float | None]


class LimitMonitor:
    """Checks samples against the hard limits and cuts torques at the soft ones.

    Both run every SYNC, so the channels' figures are laid out once as plain floats (``_checks``,
    ``_cuts``): the same arithmetic as :class:`Channel`'s methods, without their calls per sample."""

    def __init__(self, channels: Sequence[Channel], margin: float = 0.05, brake_time: float = 0.01) -> None:
        if not 0.0 <= margin <= 0.5:
            raise ValueError(f"soft-limit margin must be in [0, 0.5] of each range, got {margin}")
        if not 0.0 <= brake_time <= 1.0:
            raise ValueError(f"brake_time must be in [0, 1] s, got {brake_time}")
        self.channels = tuple(channels)
        self.margin = margin
        self.brake_time = brake_time
        self.soft: list[tuple[float | None, float | None, float | None]] = []
        for ch in self.channels:
            lo, hi, vel = ch.limit.lower, ch.limit.upper, ch.limit.velocity
            if lo is not None and hi is not None:
                span = margin * (hi - lo)
                lo, hi = lo + span, hi - span
            self.soft.append((lo, hi, None if vel is None else (1.0 - margin) * vel))
        self.cuts = 0
        self._excused: set[int] = set()      # channels found beyond a hard limit when re-armed
        self._rearm = False
        self._checks: list[_Check] = []
        for k, ch in enumerate(self.channels):
            lim = ch.limit
            effort = lim.effort is not None and ch.actuator >= 0
            brakes = ch.inertia > 0.0 and ch.torque > 0.0        # as Channel.stopping_distance
            self._checks.append((
                k, ch, ch.coeffs, ch.joint, math.inf if lim.upper is None else lim.upper,
                -math.inf if lim.lower is None else lim.lower, math.inf if lim.velocity is None else lim.velocity,
                ch.actuator if effort else -1, lim.effort * (1.0 + EFFORT_TOLERANCE) if lim.effort is not None else 0.0,
                ch.quarter_period(), ch.inertia if brakes else 0.0, 2.0 * ch.torque))
        self._cuts: list[_Cut] = [(ch.coeffs, tuple(enumerate(ch.coeffs)), lo, hi, vmax)
                                  for ch, (lo, hi, vmax) in zip(self.channels, self.soft, strict=True) if ch.coeffs]
        #: The length of the actuator vectors the channels combine (None: no such channel).
        self._n = len(self._cuts[0][0]) if self._cuts else None

    def rearm(self) -> None:
        """After a recovery: a quantity still beyond its hard limit at the next sample is excused (the soft
        limits keep torque from pushing it further out) until it is back inside, so the joint can be
        brought back; one that crosses a limit afresh stops again."""
        self._rearm = True

    def _need_actuators(self, position: Sequence[float], velocity: Sequence[float]) -> None:
        """ValueError unless both vectors have the length the channels combine (q = coeffs . q_A)."""
        n = self._n
        if n is not None and (len(position) != n or len(velocity) != n):
            raise ValueError(f"the limits combine {n} actuator values, got {len(position)} and {len(velocity)}")

    def check(self, position: Sequence[float], velocity: Sequence[float], effort: Sequence[float],
              joint_position: Sequence[float] = (), joint_velocity: Sequence[float] = (),
              latency: float = 0.0) -> str:
        """The first hard-limit violation of one sample, as a sentence with the figures; "" when none.
        ``latency``, s: how much older than its SYNC the sample is when a stop it causes reaches the drives
        (added to ``brake_time``).

        A quantity q at speed v violates its limits when q, or where it gets to, q + v horizon ± 3 x its
        braking distance (:meth:`Channel.stopping_distance`; the horizon is the reaction time, at most
        :meth:`Channel.quarter_period`), is beyond a position limit, |v| beyond the velocity limit, or the
        measured effort beyond the effort limit by more than ``EFFORT_TOLERANCE``."""
        n = self._n
        if n is not None and (len(position) != n or len(velocity) != n):
            self._need_actuators(position, velocity)
        rearm, self._rearm = self._rearm, False
        excused = self._excused
        if rearm:
            excused.clear()
        reaction = self.brake_time + latency
        copysign = math.copysign
        for k, ch, coeffs, joint, hi, lo, vel, act, emax, quarter, inertia, two_tau in self._checks:
            if joint >= 0:
                q, v = float(joint_position[joint]), float(joint_velocity[joint])
            else:
                q, v = sum(map(mul, coeffs, position)), sum(map(mul, coeffs, velocity))
            horizon = min(reaction, quarter)      # a spring turns the motion round within it
            stop = inertia * v * v / two_tau if inertia else 0.0
            ahead = q + v * horizon + copysign(STOP_FACTOR * stop, v)
            if q > hi or ahead > hi:
                why = self._say(ch.limit, "position", q, f"<= {hi:g} rad", v)
            elif q < lo or ahead < lo:
                why = self._say(ch.limit, "position", q, f">= {lo:g} rad", v)
            elif abs(v) > vel:
                lim = ch.limit
                why = f"limit: {lim.name} velocity {v:+.4g} rad/s beyond its limit {vel:g} rad/s ({_src(lim)})"
            elif act >= 0 and abs(tau := float(effort[act])) > emax:
                lim = ch.limit
                why = f"limit: {lim.name} effort {tau:+.4g} N m beyond its limit {lim.effort:g} N m ({_src(lim)})"
            else:
                if excused:
                    excused.discard(k)
                continue
            if rearm:
                excused.add(k)
            elif k not in excused:
                return why
        return ""

    def beyond(self, position: Sequence[float], joint_position: Sequence[float] = ()) -> list[str]:
        """The quantities beyond their hard position limits now (not predicted), as sentences with the
        figures; empty when every one is inside."""
        out = []
        for _, ch, coeffs, joint, hi, lo, *_ in self._checks:
            if joint >= 0:
                if joint >= len(joint_position):
                    continue
                q = float(joint_position[joint])
            else:
                if len(coeffs) != len(position):
                    continue
                q = sum(map(mul, coeffs, position))
            if q > hi or q < lo:
                bound = hi if q > hi else lo
                out.append(f"{ch.limit.name} at {q:+.4f} rad is beyond its limit {bound:+g} rad ({_src(ch.limit)})")
        return out

    @staticmethod
    def _say(lim: JointLimit, what: str, q: float, bound: str, v: float) -> str:
        return f"limit: {lim.name} {what} {q:+.4f} rad at {v:+.3g} rad/s must stay {bound} ({_src(lim)})"

    def cut_torques(self, tau: list[float], position: Sequence[float], velocity: Sequence[float]) -> bool:
        """Zero in place each actuator torque that pushes a quantity at its soft limit further out; whether
        one was cut. (Torque mode; joints measured by separate encoders are not cut here.)"""
        n = self._n
        if n is not None and (len(position) != n or len(velocity) != n):
            self._need_actuators(position, velocity)
        cut = False
        for coeffs, pairs, lo, hi, vmax in self._cuts:
            q, v = sum(map(mul, coeffs, position)), sum(map(mul, coeffs, velocity))
            out = 1.0 if hi is not None and q >= hi else (-1.0 if lo is not None and q <= lo else 0.0)
            fast = 1.0 if vmax is not None and v >= vmax else (-1.0 if vmax is not None and v <= -vmax else 0.0)
            if out == 0.0 and fast == 0.0:
                continue
            for direction in (out, fast):
                if direction == 0.0:
                    continue
                for i, c in pairs:
                    if c * tau[i] * direction > 0.0:
                        tau[i] = 0.0
                        cut = True
        if cut:
            self.cuts += 1
        return cut


def _src(lim: JointLimit) -> str:
    return lim.source.rsplit("/", 1)[-1] if lim.source else "limits"
