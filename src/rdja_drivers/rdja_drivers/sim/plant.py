"""Plant physics behind the simulated drives: the RDJ-DA joint and the 1m2b two-link arm.

Both plants are driven at the motor shafts (what a drive sees): ``step(h, tau_m)`` applies motor torques
tau_m (N m) for ``h`` seconds (at most :data:`MAX_SUBSTEP` = 0.1 ms), ``motor_angles()`` /
``motor_velocities()`` (or both as Python lists, ``shaft_state()``, on the 10 kHz path) are the shaft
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
  Ground truth (names actuator1, actuator2, output, spring): positions q_A1, q_A2, q = J q_A, the spring
  deflection q_A2e (the spring zero is q_A2 = 0); velocities alike; efforts the applied motor torques on
  the actuator side (N tau_m), the external torque tau_E at the output, and the torque the spring pack
  puts on pulley A2 (-K_r q_A2e plus the hard-stop contact).
* :class:`ArmPlant`: the two links through Pinocchio (``ArmModel.forward_dynamics``) under the spring
  joint torques of [1m2b] eq. 19, Jᵀ F of the external end-effector force and viscous joint friction;
  each motor J_m m'' = tau_m - r_m f - b_m m' (the springs' pull on the motors). The spring forces f
  give both the joint torques T = -Dᵀ f (``joint_torque_1m2b``) and the motor loads r_m f
  (``motor_loads_1m2b``), with D of ``spring_jacobian_1m2b`` (see :class:`ArmPlant` for how f is
  evaluated; a test checks both against those functions); a motor whose
  drive is off is held by its brake (``held``). The paper gives no motor dynamics: inertia, friction and
  the drives' servo gains are assumptions of the hardware file.
  Ground truth (names joint1, joint2, mono, flexor, extensor): theta and the motor angles alpha1, phi12,
  epsilon12; velocities; efforts the spring joint torques T (N m) and the applied motor torques (N m).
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

from rdja_description.arm.inverse import motor_angles_1m2b
from rdja_description.arm.kinematics import jacobian
from rdja_description.arm.torque import (
    elongations_1m2b,
    joint_torque_1m2b,
    spring_forces_1m2b,
    spring_jacobian_1m2b,
    spring_rates_1m2b,
)
from rdja_description.arm.urdf import ArmModel
from rdja_description.params import ArmParams, RdjaParams
from rdja_description.rdja.dynamics import discretize, state_space
from rdja_description.rdja.model import RdjaModel
from rdja_drivers.hardware import ArmSimSpec, HardwareSpec, RdjaSimSpec
from rdja_msgs_py.names import ARM_ACTUATORS, ARM_JOINTS, RDJA_ACTUATORS

__all__ = ["ARM_SPEED_BOUND", "MAX_SUBSTEP", "ArmPlant", "Plant", "RdjaPlant", "SimulationError", "Torques",
           "make_plant"]

Vec = npt.NDArray[np.float64]
#: Motor-shaft torques a plant steps under, N m: any indexable run of floats (a list, a tuple, a numpy vector).
Torques = Sequence[float] | Vec

#: Longest integration step, s.
MAX_SUBSTEP = 1e-4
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
    def ground_truth(self) -> tuple[Vec, Vec, Vec]: ...


def _directions(directions: Sequence[int], n: int) -> Vec:
    d = np.asarray(directions, dtype=float)
    if d.shape != (n,) or not np.all(np.abs(d) == 1.0):
        raise ValueError(f"directions must be {n} values of +1 or -1, got {list(directions)}")
    return d


class RdjaPlant:
    """The RDJ-DA joint (eq. 40-41) with the spring hard stop and motor saturation."""

    ground_truth_names = (*RDJA_ACTUATORS, "output", "spring")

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
        """The rows of [Phi Gamma] of the ZOH step h (4 rows of 7), cached."""
        zoh = self._zoh.get(h)
        if zoh is None:
            if len(self._zoh) > 64:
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
        t1 = self._g1 * min(max(float(tau_m[0]), -m1), m1)
        t2 = self._g2 * min(max(float(tau_m[1]), -m2), m2)
        self._tau = (t1, t2)
        q1, q2, v1, v2 = self._s
        u2 = t2 + self._stop(q2, v2)
        u3 = self.tau_E
        a, b, c, d = self._discrete(h)
        self._s = [a[0] * q1 + a[1] * q2 + a[2] * v1 + a[3] * v2 + a[4] * t1 + a[5] * u2 + a[6] * u3,
                   b[0] * q1 + b[1] * q2 + b[2] * v1 + b[3] * v2 + b[4] * t1 + b[5] * u2 + b[6] * u3,
                   c[0] * q1 + c[1] * q2 + c[2] * v1 + c[3] * v2 + c[4] * t1 + c[5] * u2 + c[6] * u3,
                   d[0] * q1 + d[1] * q2 + d[2] * v1 + d[3] * v2 + d[4] * t1 + d[5] * u2 + d[6] * u3]
        self.t += h

    def ground_truth(self) -> tuple[Vec, Vec, Vec]:
        """(position, velocity, effort) in the order of ``ground_truth_names``."""
        m = self.model
        q1, q2, v1, v2 = self._s
        J1, J2 = m.J1, m.J2
        spring = float(m.spring_torque(q2)) + self._stop(q2, v2)
        return (np.array([q1, q2, J1 * q1 + J2 * q2, q2]),
                np.array([v1, v2, J1 * v1 + J2 * v2, v2]),
                np.array([self._tau[0], self._tau[1], self.tau_E, spring]))


class ArmPlant:
    """The 1m2b two-link arm: Pinocchio link dynamics, [1m2b] eq. 19 springs, three servo-driven motors.

    State z = (theta1, theta2, alpha1, phi12, epsilon12) with velocities z'. The springs act on z through
    their elongations dl = Dz z (Dz = [D | r_m I], eq. 13-15) as the generalised forces -Dzᵀ f: the joint
    torques T = -Dᵀ f of eq. 19 and the reactions -r_m f on the motors. The forces f come from
    :func:`~rdja_description.arm.torque.spring_forces_1m2b` at an anchor state every ``ANCHOR_STEPS`` steps
    (0.5 ms) and from its second-order expansion in between, f = f0 + k0 d + c d² with d = dl - dl0,
    k0 = :func:`~rdja_description.arm.torque.spring_rates_1m2b` at the anchor and c half the derivative of
    the rates (taken once from the rates themselves). The springs of eq. 16-18 are at most quadratic, so
    the expansion is exact (a unit test compares it with the full model at every step); it only keeps
    the 0.1 ms steps affordable in real time.
    """

    ground_truth_names = (*ARM_JOINTS, *ARM_ACTUATORS)
    #: Steps between evaluations of the full spring model.
    ANCHOR_STEPS = 5

    def __init__(self, p: ArmParams, arm: ArmModel, directions: Sequence[int], sim: ArmSimSpec) -> None:
        self.p = p
        self.arm = arm
        self.dir = _directions(directions, 3)
        self.tau_max = p.tau_motor_max
        self.J_m = sim.motor_inertia
        self.b_m = sim.motor_damping
        self.b_j = sim.joint_damping
        theta0 = np.array(sim.theta0, dtype=float)
        self.z = np.concatenate([theta0, np.asarray(motor_angles_1m2b(p, theta0, sim.f_cc0), dtype=float)])
        self.zd = np.zeros(5)
        self.t = 0.0
        self.tau_motor = np.zeros(3)             # applied motor torques in the paper's motor directions
        self.force = np.zeros(2)                 # external end-effector force (x, y), N
        self.Dz = np.hstack([spring_jacobian_1m2b(p), p.r_m * np.eye(3)])   # d(dl)/dz
        self.T = np.asarray(joint_torque_1m2b(p, theta0, self.z[2:]), dtype=float)
        self._damping = np.array([sim.joint_damping] * 2 + [sim.motor_damping] * 3)
        self._inv_J_m = 1.0 / sim.motor_inertia
        self._anchor_left = 0
        self._z0 = self.z.copy()
        self._f0 = np.zeros(3)
        self._k0 = np.zeros(3)
        # c = (1/2) dk/d(dl): the rates at elongations eps longer (every motor turned by eps / r_m).
        eps = 1e-4
        k_lo = np.asarray(spring_rates_1m2b(p, theta0, self.z[2:]), dtype=float)
        k_hi = np.asarray(spring_rates_1m2b(p, theta0, self.z[2:] + eps / p.r_m), dtype=float)
        self._c = (k_hi - k_lo) / (2.0 * eps)
        # The 10 kHz step in Python floats (small numpy arrays cost more than their arithmetic):
        # the rows of D (3 x 2), r_m, the expansion's anchor and coefficients, the damping.
        self._D = [tuple(row) for row in spring_jacobian_1m2b(p).tolist()]
        self._r_m = float(p.r_m)
        self._anchor = (self._z0.tolist(), self._f0.tolist(), self._k0.tolist())
        self._cl = self._c.tolist()
        # The quadratic springs below their rising branch hold the least force (see the module).
        self._dl_min = -p.k1 / (2.0 * p.k2)
        self._f_min = p.k0 - p.k1 * p.k1 / (4.0 * p.k2)
        self._dl0 = [0.0, 0.0, 0.0]
        self._b = (float(sim.joint_damping), float(sim.motor_damping))
        self._dirl = [float(x) for x in self.dir]
        self._pin = arm._pin

    @property
    def theta(self) -> Vec:
        return self.z[:2]

    @property
    def m(self) -> Vec:
        return self.z[2:]

    def motor_angles(self) -> Vec:
        return self.dir * self.z[2:]

    def motor_velocities(self) -> Vec:
        return self.dir * self.zd[2:]

    def shaft_state(self) -> tuple[list[float], list[float]]:
        return (self.dir * self.z[2:]).tolist(), (self.dir * self.zd[2:]).tolist()

    def at_rest(self) -> bool:
        """Whether, with the motors braked, the arm stays as it is (still, springs balanced, no force)."""
        return (not self.force.any() and bool(np.all(np.abs(self.zd) < 1e-12))
                and bool(np.all(np.abs(self.T) < 1e-9)))

    def joint_angles(self) -> Vec:
        return self.z[:2].copy()

    def set_external(self, force: Vec, torque: Vec) -> None:
        """External force (x, y) at the end effector, N (base frame)."""
        f = np.asarray(force, dtype=float)[:2]
        if not np.all(np.isfinite(f)):
            raise ValueError(f"external force must be finite, got {f.tolist()}")
        self.force = f.copy()

    def spring_forces(self) -> Vec:
        """Spring forces (f_alpha, f_phi12, f_eps12) at the current state, N (expanded about the anchor).

        eq. 16-18, except that a quadratic spring below its rising branch (dl < -k1 / (2 k2)) holds its
        least force k0 - k1² / (4 k2) (rate 0: the force stays continuous and never grows with slack)."""
        return np.array(self._spring_forces(self.z.tolist()))

    def _spring_forces(self, z: list[float]) -> list[float]:
        """:meth:`spring_forces` at ``z`` = [theta1, theta2, alpha1, phi12, epsilon12], in floats."""
        if self._anchor_left <= 0:
            arr = np.array(z)
            self._f0 = np.asarray(spring_forces_1m2b(self.p, arr[:2], arr[2:]), dtype=float)
            self._k0 = np.asarray(spring_rates_1m2b(self.p, arr[:2], arr[2:]), dtype=float)
            self._dl0 = np.asarray(elongations_1m2b(self.p, arr[:2], arr[2:]), dtype=float).tolist()
            self._z0 = arr
            self._anchor = (z, self._f0.tolist(), self._k0.tolist())
            self._anchor_left = self.ANCHOR_STEPS
            f = list(self._anchor[1])
            for i in (1, 2):
                if self._dl0[i] < self._dl_min:
                    f[i] = self._f_min
            return f
        z0, f0, k0 = self._anchor
        d1, d2 = z[0] - z0[0], z[1] - z0[1]
        r = self._r_m
        out = []
        for i, (a, b) in enumerate(self._D):   # d = D (theta - theta0) + r_m (m - m0): elongation change
            d = a * d1 + b * d2 + r * (z[2 + i] - z0[2 + i])
            if i and self._dl0[i] + d < self._dl_min:
                out.append(self._f_min)         # slack: the least force (the expansion is exact otherwise)
            else:
                out.append(f0[i] + d * (k0[i] + self._cl[i] * d))
        return out

    def step(self, h: float, tau_m: Torques, held: Sequence[bool] | None = None) -> None:
        """Advance ``h`` s (<= MAX_SUBSTEP) under motor-shaft torques tau_m, N m; ``held`` motors are braked.

        Semi-implicit Euler on the joints (ABA through Pinocchio) and the motors: the springs act on the
        joints with T = −Dᵀ f (eq. 19) and load the motors with r_m f; viscous friction on both."""
        if not 0.0 < h <= MAX_SUBSTEP * (1.0 + 1e-9):
            raise ValueError(f"step must be in (0, {MAX_SUBSTEP}] s, got {h}")
        lim = self.tau_max
        tau = [dr * min(max(float(x), -lim), lim) for dr, x in zip(self._dirl, tau_m, strict=True)]
        z = self.z.tolist()
        zd = self.zd.tolist()
        f = self._spring_forces(z)
        self._anchor_left -= 1
        (a1, b1), (a2, b2), (a3, b3) = self._D
        T1 = -(a1 * f[0] + a2 * f[1] + a3 * f[2])       # -Q[:2], Q = Dzᵀ f
        T2 = -(b1 * f[0] + b2 * f[1] + b3 * f[2])
        self.T = np.array([T1, T2])
        bj, bm = self._b
        joint = np.array([T1 - bj * zd[0], T2 - bj * zd[1]])
        if self.force[0] != 0.0 or self.force[1] != 0.0:
            joint += jacobian(self.p, z[:2]).T @ self.force
        qdd = self._pin.aba(self.arm.model, self.arm.data, self.z[:2], self.zd[:2], joint)
        r, inv_J = self._r_m, self._inv_J_m
        zd = [zd[0] + float(qdd[0]) * h, zd[1] + float(qdd[1]) * h,
              *(w + (t - r * fi - bm * w) * inv_J * h for w, t, fi in zip(zd[2:], tau, f, strict=True))]
        if held is not None and any(held):
            for i, brake in enumerate(held):
                if brake:
                    zd[2 + i] = 0.0           # holding brake: the motor stands, the brake takes the spring load
                    tau[i] = 0.0
        bound = ARM_SPEED_BOUND
        if not all(-bound < w < bound for w in zd):   # also false for NaN: the state stays as it was
            raise SimulationError(
                f"arm simulation diverged at t = {self.t:.4f} s: velocities {[float(f'{w:.4g}') for w in zd]} "
                f"rad/s beyond {bound:g} rad/s at theta = {[round(q, 4) for q in z[:2]]} rad, motors "
                f"{[round(q, 4) for q in z[2:]]} rad; the state is kept from before this step")
        self.tau_motor = np.array(tau)
        self.zd[:] = zd
        self.z[:] = [q + w * h for q, w in zip(z, zd, strict=True)]
        self.t += h

    def ground_truth(self) -> tuple[Vec, Vec, Vec]:
        """(position, velocity, effort) in the order of ``ground_truth_names``."""
        return self.z.copy(), self.zd.copy(), np.concatenate([self.T, self.tau_motor])


def ground_truth_names(hw: HardwareSpec) -> tuple[str, ...]:
    """The names of the ground truth of the plant ``hw`` describes, in :meth:`ground_truth` order."""
    return RdjaPlant.ground_truth_names if hw.mechanism == "rdja" else ArmPlant.ground_truth_names


def make_plant(hw: HardwareSpec) -> RdjaPlant | ArmPlant:
    """The plant a hardware file describes, at rest (the arm at ``sim.theta0`` with ``sim.f_cc0``)."""
    directions = [d.direction for d in hw.drives]
    if hw.mechanism == "rdja":
        assert isinstance(hw.params, RdjaParams) and isinstance(hw.sim, RdjaSimSpec)
        return RdjaPlant(RdjaModel.from_params(hw.params), directions, hw.sim)
    assert isinstance(hw.params, ArmParams) and isinstance(hw.sim, ArmSimSpec)
    return ArmPlant(hw.params, ArmModel(hw.params.urdf), directions, hw.sim)
