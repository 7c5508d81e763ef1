"""The simulated RDJ-DA joint: eq. 40-41 at the motor shafts, its stops and, from a plant file, its flaws.

:class:`RdjaPlant` steps eq. 40-41 (M_A, J, the springs K_r about pulley A2, the external torque tau_E at the
output through Jᵀ) exactly over each 0.1 ms by the zero-order-hold discretisation of
:func:`rdja_description.rdja.dynamics.state_space` (the same equations as
:func:`~rdja_description.rdja.dynamics.actuator_acceleration`, which a test checks it against; exact for
inputs held over the step and a few µs per step), with motor torques saturated at tau_m_max (eq. 46). Two
stops act as inputs held over the step (:class:`~rdja_drivers.sim.contact.ContactStop`: stiff, damped,
one-sided, so the energy a stop takes is its damping's, not a clamp's):

* the hard stop at the spring stroke (eq. 44): beyond |q_A2| = stroke a contact of ``sim.stop_stiffness``,
  ``sim.stop_damping`` of the hardware file pushes back on pulley A2;
* the output's mechanical end stops ``sim.end_stop_margin`` beyond the URDF limits of the output joint
  (``sim.end_stop_stiffness``, ``sim.end_stop_damping``): a load the motors cannot hold ends there, pressed
  in by load / stiffness at rest, instead of turning the output without bound.

The plant's mechanism is a parameter set (the hardware file's, or a plant file's of its own:
:mod:`rdja_description.rdja.plant_file`) with optional non-ideal effects, each off by default: viscous
friction at the motors and the output (linear: in the ZOH map itself), dry friction there
(:class:`~rdja_drivers.sim.friction.DryFriction`, implicit per substep) and each motor's torque-constant
error (applied torque = gain x the torque the drive commands and reports). Encoder noise is the drives'
(:mod:`rdja_drivers.sim.encoder_noise`). ``step_held`` takes a longer stretch in one exact step while the
torques are held, no stop is within reach and no dry friction makes the torque depend on the state (a whole
SYNC period, when the drives' torques do not depend on the state).

Ground truth (names actuator1, actuator2, output, spring): positions q_A1, q_A2, q = J q_A, the spring
deflection q_A2e (the spring zero is q_A2 = 0); velocities alike; efforts the applied motor torques on the
actuator side (N x gain x tau_m), the external torque tau_E at the output, and the torque the spring pack
puts on pulley A2 (-K_r q_A2e plus the hard-stop contact).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import numpy.typing as npt

from rdja_description.joint_limits import read_joint_limits
from rdja_description.rdja.dynamics import discretize, state_space
from rdja_description.rdja.model import RdjaModel
from rdja_description.rdja.plant_file import NonIdeal
from rdja_drivers.hardware import RdjaSimSpec
from rdja_drivers.sim.contact import ContactStop
from rdja_drivers.sim.friction import DryFriction, FrictionPoint
from rdja_drivers.sim.shafts import Torques, Vec, directions
from rdja_msgs_py.names import RDJA_ACTUATORS

__all__ = ["MAX_SUBSTEP", "RdjaPlant", "end_stops_of"]

#: Longest integration step of the RDJ-DA, s (its stiff springs and small inertias).
MAX_SUBSTEP = 1e-4


def end_stops_of(model: RdjaModel, sim: RdjaSimSpec) -> ContactStop:
    """The output's end stops: ``sim.end_stop_margin`` beyond the URDF limits of the output joint of the
    model's bench (a joint without position limits: the end stops at ±pi beyond none, so at ±(pi + margin))."""
    limit = read_joint_limits(model.params.urdf).get("output")
    lower = -math.pi if limit is None or limit.lower is None else limit.lower
    upper = math.pi if limit is None or limit.upper is None else limit.upper
    return ContactStop(lower - sim.end_stop_margin, upper + sim.end_stop_margin, sim.end_stop_stiffness,
                       sim.end_stop_damping)


def _viscous(model: RdjaModel, nonideal: NonIdeal) -> npt.NDArray[np.float64] | None:
    """D_v in q_A space, N m s/rad: each motor's b N_i² on its actuator, the output's b Jᵀ J; None if all 0."""
    b1, b2 = (f.viscous for f in nonideal.motor_friction)
    b_out = nonideal.output_friction.viscous
    if b1 == 0.0 and b2 == 0.0 and b_out == 0.0:
        return None
    N = np.asarray(model.N, dtype=float)
    return np.diag([b1 * N[0] ** 2, b2 * N[1] ** 2]) + b_out * np.outer(model.J, model.J)


def _dry(model: RdjaModel, nonideal: NonIdeal) -> DryFriction:
    """The dry friction points: the motors' on the actuator side (through N_i), the output's along J."""
    N1, N2 = (float(n) for n in model.N)
    f1, f2 = nonideal.motor_friction
    return DryFriction([FrictionPoint(0, 1.0, 0.0, f1.scaled(N1)), FrictionPoint(1, 0.0, 1.0, f2.scaled(N2)),
                        FrictionPoint(2, model.J1, model.J2, nonideal.output_friction)])


class RdjaPlant:
    """The RDJ-DA joint (eq. 40-41) with the spring hard stop, the output's end stops and motor saturation."""

    ground_truth_names = (*RDJA_ACTUATORS, "output", "spring")
    ZOH_CACHE = 4096          # ZOH steps kept (28 floats each)
    substep = MAX_SUBSTEP     # s, the longest step

    def __init__(self, model: RdjaModel, directions_: Sequence[int], sim: RdjaSimSpec,
                 nonideal: NonIdeal | None = None) -> None:
        self.model = model
        self.nonideal = nonideal if nonideal is not None else NonIdeal()
        self.N = np.asarray(model.N, dtype=float)
        self.dir = directions(directions_, 2)
        self.gear = self.dir * self.N            # shaft angle per actuator angle
        self.tau_m_max = np.asarray(model.tau_m_max, dtype=float)
        self.stop_stiffness = sim.stop_stiffness
        self.stop_damping = sim.stop_damping
        self.spring_stop = ContactStop(-float(model.stroke), float(model.stroke), sim.stop_stiffness,
                                       sim.stop_damping) if math.isfinite(model.stroke) else None
        self.end_stop = end_stops_of(model, sim)
        self.t = 0.0
        self.tau_E = 0.0                         # external torque at the output, N m
        self._A, self._B = state_space(model, _viscous(model, self.nonideal))
        self._zoh: dict[float, tuple[tuple[float, ...], ...]] = {}
        self._g1, self._g2 = (float(g) for g in self.gear)
        # applied actuator-side torque per commanded motor torque: the gear and the torque constant's error
        self._k1, self._k2 = (float(g) * k for g, k in zip(self.gear, self.nonideal.torque_gain, strict=True))
        self._m1, self._m2 = (float(m) for m in self.tau_m_max)
        self._stroke = float(model.stroke)
        self._J1, self._J2, self._K_r = model.J1, model.J2, model.K_r    # (the model is frozen)
        friction = _dry(model, self.nonideal)
        self._friction = friction if friction else None
        # The state and the applied torques as Python floats: at 10 kHz, scalar arithmetic beats small arrays.
        self._s = [0.0, 0.0, 0.0, 0.0]          # [q_A1, q_A2e, q_A1', q_A2'] (the spring zero is q_A2 = 0)
        self._tau = (0.0, 0.0)                   # applied actuator-side motor torques, N m

    @property
    def x(self) -> Vec:
        """State [q_A1, q_A2e, q_A1', q_A2'] (rad, rad/s; a copy: assign to set it)."""
        return np.array(self._s)

    @x.setter
    def x(self, value: npt.ArrayLike) -> None:
        v = np.asarray(value, dtype=float).reshape(4)
        if not np.all(np.isfinite(v)):
            raise ValueError(f"the state must be finite, got {v.tolist()}")
        self._s = v.tolist()

    @property
    def tau_Am(self) -> Vec:
        """Applied actuator-side motor torques (N x gain x tau_m after saturation), N m."""
        return np.array(self._tau)

    @property
    def q(self) -> Vec:
        """q_A, rad."""
        return np.array(self._s[:2])

    @property
    def v(self) -> Vec:
        """q_A', rad/s."""
        return np.array(self._s[2:])

    @property
    def output(self) -> tuple[float, float]:
        """The output's angle q = J q_A (rad) and speed (rad/s), eq. 3."""
        q1, q2, v1, v2 = self._s
        return self._J1 * q1 + self._J2 * q2, self._J1 * v1 + self._J2 * v2

    @property
    def dry_friction(self) -> bool:
        """Whether the plant has dry friction (its torques then depend on the state: no ``step_held``)."""
        return self._friction is not None

    def motor_angles(self) -> Vec:
        return self.gear * self.q

    def motor_velocities(self) -> Vec:
        return self.gear * self.v

    def at_rest(self) -> bool:
        """Whether, without motor torque, the joint stays as it is (still, spring relaxed, off its end stops,
        no external torque)."""
        _, q2, v1, v2 = self._s
        q, _ = self.output
        return (self.tau_E == 0.0 and abs(q2) < 1e-12 and abs(v1) < 1e-12 and abs(v2) < 1e-12
                and self.end_stop.lower <= q <= self.end_stop.upper)

    def shaft_state(self) -> tuple[list[float], list[float]]:
        q1, q2, v1, v2 = self._s
        return [self._g1 * q1, self._g2 * q2], [self._g1 * v1, self._g2 * v2]

    def _discrete(self, h: float) -> tuple[tuple[float, ...], ...]:
        """The rows of [Phi Gamma] of the ZOH step h (4 rows of 7), cached: in wall clock a SYNC interval is
        a whole number of substeps up to ``MAX_CATCH_UP`` (a few thousand lengths, one matrix exponential
        each; a cache of 64 cleared itself on a loaded host and cost 3 % of the cycle)."""
        zoh = self._zoh.get(h)
        if zoh is None:
            if len(self._zoh) >= self.ZOH_CACHE:
                self._zoh.clear()
            Phi, Gamma = discretize(self._A, self._B, h)
            zoh = self._zoh[h] = tuple(tuple(row) for row in np.hstack([Phi, Gamma]).tolist())
        return zoh

    def joint_angles(self) -> Vec:
        return np.empty(0)

    def set_external(self, force: Vec, torque: Vec) -> None:
        """External wrench on the output link: its torque about z is tau_E, N m."""
        tau = float(torque[2])
        if not math.isfinite(tau):
            raise ValueError(f"external torque must be finite, got {tau}")
        self.tau_E = tau

    def stop_torque(self) -> float:
        """Torque of the hard stop on pulley A2, N m (zero inside the stroke; it only ever pushes back)."""
        return self._stop(self._s[1], self._s[3])

    def end_stop_torque(self) -> float:
        """Torque of the output's end stops at the output, N m (zero between them; it only ever pushes back)."""
        return self.end_stop.torque(*self.output)

    def _stop(self, q2: float, v2: float) -> float:
        stop = self.spring_stop
        return 0.0 if stop is None else stop.torque(q2, v2)

    def events(self) -> list[str]:
        """What the plant reports (the arm's end stops report their contacts; the RDJ-DA's overload is the
        driver's to report): nothing."""
        return []

    def step(self, h: float, tau_m: Torques, held: Sequence[bool] | None = None) -> None:
        """Advance ``h`` s (<= MAX_SUBSTEP) under motor-shaft torques tau_m, N m (no brakes: ``held`` unused).

        x <- Phi x + Gamma [tau_Am1, tau_Am2 + stop torque, tau_E + end-stop torque], the ZOH step of
        eq. 40-41 in scalars, then the dry friction's correction (:mod:`rdja_drivers.sim.friction`)."""
        if not 0.0 < h <= MAX_SUBSTEP * (1.0 + 1e-9):
            raise ValueError(f"step must be in (0, {MAX_SUBSTEP}] s, got {h}")
        m1, m2 = self._m1, self._m2
        x1, x2 = float(tau_m[0]), float(tau_m[1])
        x1 = -m1 if -m1 > x1 else x1                  # min(max(x, -m), m), as the builtins compare
        x2 = -m2 if -m2 > x2 else x2
        t1 = self._k1 * (m1 if m1 < x1 else x1)
        t2 = self._k2 * (m2 if m2 < x2 else x2)
        self._tau = (t1, t2)
        s = self._s
        u3 = self.tau_E
        end = self.end_stop
        q = self._J1 * s[0] + self._J2 * s[1]
        if q > end.upper or q < end.lower:
            u3 += end.torque(q, self._J1 * s[2] + self._J2 * s[3])
        new = self._zoh_step(h, s, t1, t2 + self._stop(s[1], s[3]), u3)
        friction = self._friction
        if friction is not None:
            new = friction.correct(self._zoh[h], s, new)
        self._s = new
        self.t += h

    def _zoh_step(self, h: float, s: list[float], u1: float, u2: float, u3: float) -> list[float]:
        """Phi s + Gamma [u1, u2, u3] over ``h``: the exact ZOH step of eq. 40-41, in scalars."""
        q1, q2, v1, v2 = s
        a, b, c, d = self._zoh.get(h) or self._discrete(h)
        return [a[0] * q1 + a[1] * q2 + a[2] * v1 + a[3] * v2 + a[4] * u1 + a[5] * u2 + a[6] * u3,
                b[0] * q1 + b[1] * q2 + b[2] * v1 + b[3] * v2 + b[4] * u1 + b[5] * u2 + b[6] * u3,
                c[0] * q1 + c[1] * q2 + c[2] * v1 + c[3] * v2 + c[4] * u1 + c[5] * u2 + c[6] * u3,
                d[0] * q1 + d[1] * q2 + d[2] * v1 + d[3] * v2 + d[4] * u1 + d[5] * u2 + d[6] * u3]

    def _clear(self, s: list[float], h: float) -> bool:
        """Whether neither stop can be reached from ``s`` at its speeds within ``h`` s."""
        if abs(s[1]) + abs(s[3]) * h >= self._stroke:
            return False
        J1, J2 = self._J1, self._J2
        return self.end_stop.clear(J1 * s[0] + J2 * s[1], J1 * s[2] + J2 * s[3], h)

    def step_held(self, h: float, tau_m: tuple[float, float]) -> bool:
        """Advance ``h`` s of any length in one exact ZOH step under motor-shaft torques tau_m held over
        it (N m), if no stop is within reach (the spring's stroke and the output's end stops, by the distance
        each can travel at its speed, before and after) and no dry friction makes the torque depend on the
        state. False (the state as it was) if not: then :meth:`step` in substeps must do it."""
        s0, t0 = self._s, self.t
        if self._friction is not None or not self._clear(s0, h):
            return False
        m1, m2 = self._m1, self._m2
        t1 = self._k1 * min(max(tau_m[0], -m1), m1)
        t2 = self._k2 * min(max(tau_m[1], -m2), m2)
        s = self._zoh_step(h, s0, t1, t2, self.tau_E)
        if not self._clear(s, h):
            return False
        self._s, self._tau, self.t = s, (t1, t2), t0 + h
        return True

    def restore(self, state: tuple[list[float], tuple[float, float], float]) -> None:
        """Put back a state :meth:`saved` gave."""
        self._s, self._tau, self.t = state

    def saved(self) -> tuple[list[float], tuple[float, float], float]:
        """The state (for :meth:`restore`; the lists are never changed in place)."""
        return self._s, self._tau, self.t

    def ground_truth(self) -> tuple[Sequence[float], Sequence[float], Sequence[float]]:
        """(position, velocity, effort) in the order of ``ground_truth_names`` (floats)."""
        q1, q2, v1, v2 = self._s
        J1, J2 = self._J1, self._J2
        # model.spring_torque(q2) plus the stop's contact (none inside the stroke)
        spring = float(-self._K_r * q2) + self._stop(q2, v2)
        return ((q1, q2, J1 * q1 + J2 * q2, q2), (v1, v2, J1 * v1 + J2 * v2, v2),
                (self._tau[0], self._tau[1], self.tau_E, spring))
