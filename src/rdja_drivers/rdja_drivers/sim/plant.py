"""Plant physics behind the simulated drives: the RDJ-DA joint and the 1m2b two-link arm.

Both plants are driven at the motor shafts (what a drive sees): ``step(h, tau_m)`` applies motor torques
tau_m (N m) for ``h`` seconds (at most the plant's ``substep``: :data:`MAX_SUBSTEP` = 0.1 ms for the
RDJ-DA, :data:`ARM_SUBSTEP` = 0.2 ms for the arm), ``motor_angles()`` /
``motor_velocities()`` (or both as Python lists, ``shaft_state()``, on the substeps' path) are the shaft
angles (rad) and speeds (rad/s) the drives' encoders read. A shaft turns ``direction * N`` times the
actuator it drives.

* :class:`RdjaPlant`: eq. 40-41 (M_A, J, the springs K_r about pulley A2, the external torque tau_E at the
  output through Jᵀ), stepped exactly over each 0.1 ms by the zero-order-hold discretisation of
  :func:`rdja_description.rdja.dynamics.state_space` (the same equations as
  :func:`~rdja_description.rdja.dynamics.actuator_acceleration`, which a test checks it against; exact for
  inputs held over the step and a few µs per step), with motor torques saturated at tau_m_max (eq. 46)
  and the hard stop at the spring stroke (eq. 44) as inputs held over the step: beyond
  |q_A2| = stroke a stiff, lightly damped contact (``sim.stop_stiffness``, ``sim.stop_damping`` of the
  hardware file) pushes back, so the energy the stop takes is its damping's, not a clamp's.
  ``step_held`` takes a longer stretch in one exact step while the torques are held and the stop is out
  of reach (a whole SYNC period, when the drives' torques do not depend on the state).
  Ground truth (names actuator1, actuator2, output, spring): positions q_A1, q_A2, q = J q_A, the spring
  deflection q_A2e (the spring zero is q_A2 = 0); velocities alike; efforts the applied motor torques on
  the actuator side (N tau_m), the external torque tau_E at the output, and the torque the spring pack
  puts on pulley A2 (-K_r q_A2e plus the hard-stop contact).
* :class:`ArmPlant`: the two links through Pinocchio (``ArmModel.forward_dynamics``) under the spring
  joint torques of [1m2b] eq. 19 (1m2b) or eq. 9 (4m: the structure is a collaborator, the springs of
  :mod:`rdja_drivers.sim.arm_springs`), Jᵀ F of the external end-effector force and viscous joint friction;
  each motor J_m m'' = tau_m - r_m f - b_m m' (the springs' pull on the motors). The spring forces f
  give both the joint torques T = -Dᵀ f (``joint_torque_1m2b``) and the motor loads r_m f
  (``motor_loads_1m2b``), with D of ``spring_jacobian_1m2b`` (a test checks both against those
  functions); a motor whose
  drive is off is held by its brake (``held``). The paper gives no motor dynamics: inertia, friction and
  the drives' servo gains are assumptions of the hardware file.
  Ground truth (names joint1, joint2 and the drives' names: mono, flexor, extensor, or flexor1, extensor1,
  flexor2, extensor2): theta and the motor angles (alpha1, phi12, epsilon12 or phi1, epsilon1, phi2,
  epsilon2); velocities; efforts the spring joint torques T (N m) and the applied motor torques (N m).
  A quadratic spring of eq. 17-18 is meant on its rising branch (dl >= -k1 / (2 k2)); below it the plant
  holds the least force (:meth:`ArmPlant.spring_forces`), as a spring that goes slack cannot pull harder
  the slacker it gets. The parabola's falling branch would: a negative rate, a pull growing as dl², and
  the arm ran away to theta2 = 1e19 rad near the stretched-out pose. A state that still leaves the finite
  bounds (:data:`ARM_SPEED_BOUND`) raises :class:`SimulationError` with the step restored, never a NaN.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Protocol

import numpy as np
import numpy.typing as npt

from rdja_description.arm.kinematics import jacobian
from rdja_description.arm.structure import STRUCTURE_1M2B, STRUCTURE_4M, ArmStructure
from rdja_description.arm.urdf import ArmModel
from rdja_description.params import ArmParams, RdjaParams
from rdja_description.rdja.dynamics import discretize, state_space
from rdja_description.rdja.model import RdjaModel
from rdja_drivers.hardware import ArmSimSpec, HardwareSpec, RdjaSimSpec
from rdja_drivers.sim.arm_springs import PlantSprings
from rdja_msgs_py.names import ARM_ACTUATORS, ARM_JOINTS, RDJA_ACTUATORS

__all__ = ["ARM_SPEED_BOUND", "ARM_SUBSTEP", "MAX_SUBSTEP", "ArmPlant", "Plant", "RdjaPlant", "SimulationError",
           "Torques", "make_plant"]

Vec = npt.NDArray[np.float64]
#: Motor-shaft torques a plant steps under, N m: any indexable run of floats (a list, a tuple, a numpy vector).
Torques = Sequence[float] | Vec

#: Longest integration step of the RDJ-DA, s (its stiff springs and small inertias).
MAX_SUBSTEP = 1e-4
#: Longest integration step of the arm, s: the drives' position loop (kp = 200 N m/rad, kd = 0.9 N m s/rad on
#: 2e-3 kg m^2: 316 rad/s, 450 1/s) and the spring modes (70-320 rad/s) take 100 steps or more a period
#: (omega h <= 0.07, kd h / J <= 0.09), and 5 kHz is a drive's position-loop rate (2.5-10 kHz in
#: industrial servo drives). At 10 kHz the arm's substeps took a quarter of the composed cycle.
ARM_SUBSTEP = 2e-4
#: Largest |velocity| of any arm coordinate (rad/s) the simulation accepts: far beyond anything the motors
#: (20 rad/s) and springs can give a bounded input; a state beyond it is a fault of the simulation.
ARM_SPEED_BOUND = 1e4


class SimulationError(RuntimeError):
    """The plant simulation cannot continue (its state would leave the finite bounds); the message says where."""


class Plant(Protocol):
    """What the simulated drives need of a plant."""

    t: float
    ground_truth_names: tuple[str, ...]

    def motor_angles(self) -> Vec: ...
    def motor_velocities(self) -> Vec: ...
    def at_rest(self) -> bool: ...
    def shaft_state(self) -> tuple[list[float], list[float]]: ...
    def joint_angles(self) -> Vec: ...
    def set_external(self, force: Vec, torque: Vec) -> None: ...
    def step(self, h: float, tau_m: Torques, held: Sequence[bool] | None = None) -> None: ...
    def ground_truth(self) -> tuple[Sequence[float], Sequence[float], Sequence[float]]: ...


def _directions(directions: Sequence[int], n: int) -> Vec:
    d = np.asarray(directions, dtype=float)
    if d.shape != (n,) or not np.all(np.abs(d) == 1.0):
        raise ValueError(f"directions must be {n} values of +1 or -1, got {list(directions)}")
    return d


class RdjaPlant:
    """The RDJ-DA joint (eq. 40-41) with the spring hard stop and motor saturation."""

    ground_truth_names = (*RDJA_ACTUATORS, "output", "spring")
    ZOH_CACHE = 4096          # ZOH steps kept (28 floats each)
    substep = MAX_SUBSTEP     # s, the longest step

    def __init__(self, model: RdjaModel, directions: Sequence[int], sim: RdjaSimSpec) -> None:
        self.model = model
        self.N = np.asarray(model.N, dtype=float)
        self.dir = _directions(directions, 2)
        self.gear = self.dir * self.N            # shaft angle per actuator angle
        self.tau_m_max = np.asarray(model.tau_m_max, dtype=float)
        self.stop_stiffness = sim.stop_stiffness
        self.stop_damping = sim.stop_damping
        self.t = 0.0
        self.tau_E = 0.0                         # external torque at the output, N m
        self._A, self._B = state_space(model)
        self._zoh: dict[float, tuple[tuple[float, ...], ...]] = {}
        self._g1, self._g2 = (float(g) for g in self.gear)
        self._m1, self._m2 = (float(m) for m in self.tau_m_max)
        self._stroke = float(model.stroke)
        self._J1, self._J2, self._K_r = model.J1, model.J2, model.K_r    # (the model is frozen)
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
        """Applied actuator-side motor torques (N tau_m after saturation), N m."""
        return np.array(self._tau)

    @property
    def q(self) -> Vec:
        """q_A, rad."""
        return np.array(self._s[:2])

    @property
    def v(self) -> Vec:
        """q_A', rad/s."""
        return np.array(self._s[2:])

    def motor_angles(self) -> Vec:
        return self.gear * self.q

    def motor_velocities(self) -> Vec:
        return self.gear * self.v

    def at_rest(self) -> bool:
        """Whether, without motor torque, the joint stays as it is (still, spring relaxed, no external torque)."""
        _, q2, v1, v2 = self._s
        return self.tau_E == 0.0 and abs(q2) < 1e-12 and abs(v1) < 1e-12 and abs(v2) < 1e-12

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

    def _stop(self, q2: float, v2: float) -> float:
        stroke = self._stroke
        if q2 > stroke:
            return min(0.0, -self.stop_stiffness * (q2 - stroke) - self.stop_damping * v2)
        if q2 < -stroke:
            return max(0.0, -self.stop_stiffness * (q2 + stroke) - self.stop_damping * v2)
        return 0.0

    def step(self, h: float, tau_m: Torques, held: Sequence[bool] | None = None) -> None:
        """Advance ``h`` s (<= MAX_SUBSTEP) under motor-shaft torques tau_m, N m (no brakes: ``held`` unused).

        x <- Phi x + Gamma [tau_Am1, tau_Am2 + stop torque, tau_E], the ZOH step of eq. 40-41, in scalars.
        """
        if not 0.0 < h <= MAX_SUBSTEP * (1.0 + 1e-9):
            raise ValueError(f"step must be in (0, {MAX_SUBSTEP}] s, got {h}")
        m1, m2 = self._m1, self._m2
        x1, x2 = float(tau_m[0]), float(tau_m[1])
        x1 = -m1 if -m1 > x1 else x1                  # min(max(x, -m), m), as the builtins compare
        x2 = -m2 if -m2 > x2 else x2
        t1 = self._g1 * (m1 if m1 < x1 else x1)
        t2 = self._g2 * (m2 if m2 < x2 else x2)
        self._tau = (t1, t2)
        s = self._s
        self._s = self._zoh_step(h, s, t1, t2 + self._stop(s[1], s[3]))
        self.t += h

    def _zoh_step(self, h: float, s: list[float], u1: float, u2: float) -> list[float]:
        """Phi s + Gamma [u1, u2, tau_E] over ``h``: the exact ZOH step of eq. 40-41, in scalars."""
        q1, q2, v1, v2 = s
        u3 = self.tau_E
        a, b, c, d = self._zoh.get(h) or self._discrete(h)
        return [a[0] * q1 + a[1] * q2 + a[2] * v1 + a[3] * v2 + a[4] * u1 + a[5] * u2 + a[6] * u3,
                b[0] * q1 + b[1] * q2 + b[2] * v1 + b[3] * v2 + b[4] * u1 + b[5] * u2 + b[6] * u3,
                c[0] * q1 + c[1] * q2 + c[2] * v1 + c[3] * v2 + c[4] * u1 + c[5] * u2 + c[6] * u3,
                d[0] * q1 + d[1] * q2 + d[2] * v1 + d[3] * v2 + d[4] * u1 + d[5] * u2 + d[6] * u3]

    def step_held(self, h: float, tau_m: tuple[float, float]) -> bool:
        """Advance ``h`` s of any length in one exact ZOH step under motor-shaft torques tau_m held over
        it (N m), if the hard stop stays out of it: ``|q_A2|`` below the stroke by the distance the spring
        can travel at its speed, before and after. False (the state as it was) if not: then
        :meth:`step` in substeps, with the stop's contact, must do it."""
        stroke, s0, t0 = self._stroke, self._s, self.t
        if abs(s0[1]) + abs(s0[3]) * h >= stroke:
            return False
        m1, m2 = self._m1, self._m2
        t1 = self._g1 * min(max(tau_m[0], -m1), m1)
        t2 = self._g2 * min(max(tau_m[1], -m2), m2)
        s = self._zoh_step(h, s0, t1, t2)
        if abs(s[1]) + abs(s[3]) * h >= stroke:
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
        J1, J2, stroke = self._J1, self._J2, self._stroke
        # model.spring_torque(q2) plus the stop's contact (:meth:`_stop`: none inside the stroke)
        spring = float(-self._K_r * q2) + (self._stop(q2, v2) if q2 > stroke or q2 < -stroke else 0.0)
        return ((q1, q2, J1 * q1 + J2 * q2, q2), (v1, v2, J1 * v1 + J2 * v2, v2),
                (self._tau[0], self._tau[1], self.tau_E, spring))


class ArmPlant:
    """A two-link arm of [1m2b]: Pinocchio link dynamics, the structure's springs, one servo-driven motor each.

    The structure (the 1m2b arm's SEA and bi-articular pair, or the 4m arm's two pairs) is a collaborator,
    :class:`~rdja_drivers.sim.arm_springs.PlantSprings`, not a subclass: the dynamics are the same for both.
    State z = (theta1, theta2, m_1 .. m_n) (1m2b: alpha1, phi12, epsilon12; 4m: phi1, epsilon1, phi2,
    epsilon2) with velocities z'. The springs act on z through their elongations dl = Dz z (Dz = [D | r_m I],
    eq. 1-4 or 13-15) as the generalised forces -Dzᵀ f: the joint torques T = -Dᵀ f of eq. 9 / 19 and the
    reactions -r_m f on the motors. The forces f are eq. 5-8 / 16-18 at every step (the same laws as
    :func:`~rdja_description.arm.torque.spring_forces_1m2b` and ``spring_forces_4m``, which unit tests check
    them against), in Python floats: at 5 kHz the checks and small arrays of the library functions cost ten
    times the arithmetic. Pinocchio's ABA is called once a step.
    """

    substep = ARM_SUBSTEP     # s, the longest step

    def __init__(self, p: ArmParams, arm: ArmModel, directions: Sequence[int], sim: ArmSimSpec,
                 structure: ArmStructure = STRUCTURE_1M2B, actuator_names: Sequence[str] = ARM_ACTUATORS) -> None:
        self.p = p
        self.arm = arm
        self.springs = springs = PlantSprings(p, structure)
        n = springs.n
        if len(actuator_names) != n:
            raise ValueError(f"the {structure.name} arm has {n} motors, got names {list(actuator_names)}")
        self.ground_truth_names: tuple[str, ...] = (*ARM_JOINTS, *actuator_names)
        self.dir = _directions(directions, n)
        self.tau_max = p.tau_motor_max
        self.J_m = sim.motor_inertia
        self.b_m = sim.motor_damping
        self.b_j = sim.joint_damping
        theta0 = np.array(sim.theta0, dtype=float)
        z0 = np.concatenate([theta0, np.asarray(structure.motor_angles(p, theta0, sim.f_cc0), dtype=float)])
        # The state as Python floats (the 5 kHz step's own form); ``z``, ``zd`` give arrays.
        self._z: list[float] = z0.tolist()
        self._zd: list[float] = [0.0] * (2 + n)
        self.t = 0.0
        self._tau: tuple[float, ...] = (0.0,) * n   # applied motor torques in the paper's motor directions
        self.force = np.zeros(2)                 # external end-effector force (x, y), N
        self._forced = False
        self.Dz = np.hstack([structure.spring_jacobian(p), p.r_m * np.eye(n)])   # d(dl)/dz
        self._T = tuple(float(x) for x in structure.joint_torque(p, theta0, z0[2:]))
        self._inv_J_m = 1.0 / sim.motor_inertia
        self._b = (float(sim.joint_damping), float(sim.motor_damping))
        self._dirl = [float(x) for x in self.dir]
        self._pin = arm._pin
        self._q = np.zeros(2)                    # Pinocchio's inputs, filled in place each step
        self._v = np.zeros(2)
        self._joint = np.zeros(2)

    @property
    def z(self) -> Vec:
        """State (theta1, theta2, motor angles), rad (a copy: assign to set it)."""
        return np.array(self._z)

    @z.setter
    def z(self, value: npt.ArrayLike) -> None:
        self._z = self._state(value, "z")

    @property
    def zd(self) -> Vec:
        """Velocities z', rad/s (a copy: assign to set it)."""
        return np.array(self._zd)

    @zd.setter
    def zd(self, value: npt.ArrayLike) -> None:
        self._zd = self._state(value, "z'")

    def _state(self, value: npt.ArrayLike, name: str) -> list[float]:
        v = np.asarray(value, dtype=float).reshape(2 + self.springs.n)
        if not np.all(np.isfinite(v)):
            raise ValueError(f"{name} must be finite, got {v.tolist()}")
        return v.tolist()

    @property
    def theta(self) -> Vec:
        return np.array(self._z[:2])

    @property
    def m(self) -> Vec:
        return np.array(self._z[2:])

    @property
    def T(self) -> Vec:
        """The springs' joint torques (T1, T2) of the last step, N m (eq. 9 / 19)."""
        return np.array(self._T)

    @property
    def tau_motor(self) -> Vec:
        """The applied motor torques of the last step in the paper's motor directions, N m."""
        return np.array(self._tau)

    def motor_angles(self) -> Vec:
        return self.dir * self.m

    def motor_velocities(self) -> Vec:
        return self.dir * np.array(self._zd[2:])

    def shaft_state(self) -> tuple[list[float], list[float]]:
        z, zd = self._z, self._zd
        return ([d * x for d, x in zip(self._dirl, z[2:], strict=True)],
                [d * w for d, w in zip(self._dirl, zd[2:], strict=True)])

    def at_rest(self) -> bool:
        """Whether, with the motors braked, the arm stays as it is (still, springs balanced, no force)."""
        return (not self.force.any() and all(abs(w) < 1e-12 for w in self._zd)
                and all(abs(x) < 1e-9 for x in self._T))

    def joint_angles(self) -> Vec:
        return self.theta

    def set_external(self, force: Vec, torque: Vec) -> None:
        """External force (x, y) at the end effector, N (base frame)."""
        f = np.asarray(force, dtype=float)[:2]
        if not np.all(np.isfinite(f)):
            raise ValueError(f"external force must be finite, got {f.tolist()}")
        self.force = f.copy()
        self._forced = bool(f.any())

    def spring_forces(self) -> Vec:
        """Spring forces at the current state, N, in the structure's spring order.

        eq. 5-8 / 16-18, except that a quadratic spring below its rising branch (dl < -k1 / (2 k2)) holds its
        least force k0 - k1² / (4 k2) (rate 0: the force stays continuous and never grows with slack)."""
        return np.array(self.springs.forces(self._z))

    def step(self, h: float, tau_m: Torques, held: Sequence[bool] | None = None) -> None:
        """Advance ``h`` s (<= ARM_SUBSTEP) under motor-shaft torques tau_m, N m; ``held`` motors are braked.

        Semi-implicit Euler on the joints (ABA through Pinocchio) and the motors: the springs act on the
        joints with T = −Dᵀ f (eq. 9 / 19) and load the motors with r_m f; viscous friction on both."""
        if not 0.0 < h <= ARM_SUBSTEP * (1.0 + 1e-9):
            raise ValueError(f"step must be in (0, {ARM_SUBSTEP}] s, got {h}")
        lim = self.tau_max
        low = -lim
        tau = []
        for d, x in zip(self._dirl, tau_m, strict=True):
            # min(max(x, -lim), lim), comparison for comparison as the builtins make them (NaN stays NaN)
            x = float(x)
            x = low if low > x else x
            tau.append(d * (lim if lim < x else x))
        z, zd = self._z, self._zd
        springs = self.springs
        f = springs.forces(z)
        T1, T2 = springs.joint_torque(f)
        bj, bm = self._b
        q, v, joint = self._q, self._v, self._joint
        q[0], q[1], v[0], v[1] = z[0], z[1], zd[0], zd[1]
        joint[0], joint[1] = T1 - bj * zd[0], T2 - bj * zd[1]
        if self._forced:
            joint += jacobian(self.p, q).T @ self.force
        qdd1, qdd2 = self._pin.aba(self.arm.model, self.arm.data, q, v, joint).tolist()
        r, k = springs.r_m, self._inv_J_m * h
        new = [zd[0] + qdd1 * h, zd[1] + qdd2 * h]
        new += [w + (ti - r * fi - bm * w) * k for w, ti, fi in zip(zd[2:], tau, f, strict=True)]
        if held is not None and any(held):
            for i, brake in enumerate(held):
                if brake:
                    new[2 + i] = 0.0          # holding brake: the motor stands, the brake takes the spring load
                    tau[i] = 0.0
        bound = ARM_SPEED_BOUND
        if not all(-bound < w < bound for w in new):      # (false for NaN too:) the state stays as it was
            raise SimulationError(
                f"arm simulation diverged at t = {self.t:.4f} s: velocities {[float(f'{w:.4g}') for w in new]} "
                f"rad/s beyond {bound:g} rad/s at theta = {[round(x, 4) for x in z[:2]]} rad, motors "
                f"{[round(x, 4) for x in z[2:]]} rad; the state is kept from before this step")
        self._T = (T1, T2)
        self._tau = tuple(tau)
        self._zd = new
        self._z = [x + w * h for x, w in zip(z, new, strict=True)]
        self.t += h

    def ground_truth(self) -> tuple[Sequence[float], Sequence[float], Sequence[float]]:
        """(position, velocity, effort) in the order of ``ground_truth_names`` (floats)."""
        return tuple(self._z), tuple(self._zd), (*self._T, *self._tau)


def ground_truth_names(hw: HardwareSpec) -> tuple[str, ...]:
    """The names of the ground truth of the plant ``hw`` describes, in :meth:`ground_truth` order."""
    return RdjaPlant.ground_truth_names if hw.mechanism == "rdja" else (*ARM_JOINTS, *hw.actuator_names)


def make_plant(hw: HardwareSpec) -> RdjaPlant | ArmPlant:
    """The plant a hardware file describes, at rest (the arm at ``sim.theta0`` with ``sim.f_cc0``)."""
    directions = [d.direction for d in hw.drives]
    if hw.mechanism == "rdja":
        assert isinstance(hw.params, RdjaParams) and isinstance(hw.sim, RdjaSimSpec)
        return RdjaPlant(RdjaModel.from_params(hw.params), directions, hw.sim)
    assert isinstance(hw.params, ArmParams) and isinstance(hw.sim, ArmSimSpec)
    structure = STRUCTURE_4M if hw.mechanism == "arm4m" else STRUCTURE_1M2B
    return ArmPlant(hw.params, ArmModel(hw.params.urdf), directions, hw.sim, structure, hw.actuator_names)
