"""Plant physics behind the simulated drives: the RDJ-DA joint and the 1m2b two-link arm.

Both plants are driven at the motor shafts (what a drive sees): ``step(h, tau_m)`` applies motor torques
tau_m (N m) for ``h`` seconds (at most the plant's ``substep``: :data:`MAX_SUBSTEP` = 0.1 ms for the
RDJ-DA, :data:`ARM_SUBSTEP` = 0.2 ms for the arm), ``motor_angles()`` /
``motor_velocities()`` (or both as Python lists, ``shaft_state()``, on the substeps' path) are the shaft
angles (rad) and speeds (rad/s) the drives' encoders read. A shaft turns ``direction * N`` times the
actuator it drives.

* :class:`RdjaPlant` (:mod:`rdja_drivers.sim.rdja_plant`): eq. 40-41 stepped exactly by their ZOH map, the
  hard stop at the spring stroke (eq. 44), the output's end stops beyond its URDF limits, motor saturation,
  and a plant file's own mechanism and non-ideal effects (``make_plant(hw, plant)``).
* :class:`ArmPlant`: the two links through Pinocchio (``ArmModel.forward_dynamics``) under the spring
  joint torques of [1m2b] eq. 19, Jᵀ F of the external end-effector force and viscous joint friction;
  each motor J_m m'' = tau_m - r_m f - b_m m' (the springs' pull on the motors). The spring forces f
  give both the joint torques T = -Dᵀ f (``joint_torque_1m2b``) and the motor loads r_m f
  (``motor_loads_1m2b``), with D of ``spring_jacobian_1m2b`` (a test checks both against those
  functions); a motor whose
  drive is off is held by its brake (``held``). The paper gives no motor dynamics: inertia, friction and
  the drives' servo gains are assumptions of the hardware file.
  Ground truth (names joint1, joint2, mono, flexor, extensor): theta and the motor angles alpha1, phi12,
  epsilon12; velocities; efforts the spring joint torques T (N m) and the applied motor torques (N m).
  Each joint has mechanical end stops ``sim.end_stop_margin`` beyond its URDF limits (a stiff, damped
  contact, ``sim.end_stop_stiffness``, ``sim.end_stop_damping``, the law of the RDJ-DA's stroke stop:
  :mod:`rdja_drivers.sim.end_stops`), so a push that folds the arm past a limit ends on the stop; each hit
  and its end are :meth:`ArmPlant.events` (the simulation reports them as errors).
  A quadratic spring of eq. 17-18 is meant on its rising branch (dl >= -k1 / (2 k2)); below it the plant
  holds the least force (:meth:`ArmPlant.spring_forces`), as a spring that goes slack cannot pull harder
  the slacker it gets. The parabola's falling branch would: a negative rate, a pull growing as dl², and
  the arm ran away to theta2 = 1e19 rad near the stretched-out pose. A state that still leaves the finite
  bounds (:data:`ARM_SPEED_BOUND`) raises :class:`SimulationError` with the step restored, never a NaN.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Protocol

import numpy as np
import numpy.typing as npt

from rdja_description.arm.inverse import motor_angles_1m2b
from rdja_description.arm.kinematics import jacobian
from rdja_description.arm.torque import (
    joint_torque_1m2b,
    spring_jacobian_1m2b,
)
from rdja_description.arm.urdf import ArmModel
from rdja_description.joint_limits import position_limits
from rdja_description.params import ArmParams, ParameterError, RdjaParams
from rdja_description.rdja.model import RdjaModel
from rdja_description.rdja.plant_file import PlantFile
from rdja_drivers.hardware import ArmSimSpec, HardwareSpec, RdjaSimSpec
from rdja_drivers.sim.end_stops import JointEndStops
from rdja_drivers.sim.rdja_plant import MAX_SUBSTEP, RdjaPlant
from rdja_drivers.sim.shafts import Torques, Vec
from rdja_drivers.sim.shafts import directions as _directions
from rdja_msgs_py.names import ARM_ACTUATORS, ARM_JOINTS

__all__ = ["ARM_SPEED_BOUND", "ARM_SUBSTEP", "MAX_SUBSTEP", "ArmPlant", "Plant", "RdjaPlant", "SimulationError",
           "Torques", "check_plant_file", "make_plant"]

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
    def events(self) -> list[str]: ...


class ArmPlant:
    """The 1m2b two-link arm: Pinocchio link dynamics, [1m2b] eq. 19 springs, three servo-driven motors.

    State z = (theta1, theta2, alpha1, phi12, epsilon12) with velocities z'. The springs act on z through
    their elongations dl = Dz z (Dz = [D | r_m I], eq. 13-15) as the generalised forces -Dzᵀ f: the joint
    torques T = -Dᵀ f of eq. 19 and the reactions -r_m f on the motors. The forces f are eq. 16-18 at
    every step (the same laws as :func:`~rdja_description.arm.torque.spring_forces_1m2b`, which a unit
    test checks them against), written out in Python floats: at 5 kHz the checks and small arrays of the
    library functions cost ten times the arithmetic. Pinocchio's ABA is called once a step.
    """

    ground_truth_names = (*ARM_JOINTS, *ARM_ACTUATORS)
    substep = ARM_SUBSTEP     # s, the longest step

    def __init__(self, p: ArmParams, arm: ArmModel, directions: Sequence[int], sim: ArmSimSpec) -> None:
        self.p = p
        self.arm = arm
        self.dir = _directions(directions, 3)
        self.tau_max = p.tau_motor_max
        self.J_m = sim.motor_inertia
        self.b_m = sim.motor_damping
        self.b_j = sim.joint_damping
        theta0 = np.array(sim.theta0, dtype=float)
        z0 = np.concatenate([theta0, np.asarray(motor_angles_1m2b(p, theta0, sim.f_cc0), dtype=float)])
        # The state as Python floats (the 5 kHz step's own form); ``z``, ``zd`` give arrays.
        self._z: list[float] = z0.tolist()
        self._zd: list[float] = [0.0] * 5
        self.t = 0.0
        self._tau = (0.0, 0.0, 0.0)              # applied motor torques in the paper's motor directions
        self.force = np.zeros(2)                 # external end-effector force (x, y), N
        self._forced = False
        self.Dz = np.hstack([spring_jacobian_1m2b(p), p.r_m * np.eye(3)])   # d(dl)/dz
        self._T = tuple(float(x) for x in joint_torque_1m2b(p, theta0, z0[2:]))
        self._inv_J_m = 1.0 / sim.motor_inertia
        # The 5 kHz step in Python floats: the rows of D (3 x 2), r_m, the spring constants, the damping.
        self._D = [(float(a), float(b)) for a, b in spring_jacobian_1m2b(p).tolist()]
        self._r_m = float(p.r_m)
        self._k = (float(p.k3_net), float(p.k2), float(p.k1), float(p.k0))
        # The quadratic springs below their rising branch hold the least force (see the module).
        self._dl_min = -p.k1 / (2.0 * p.k2)
        self._f_min = p.k0 - p.k1 * p.k1 / (4.0 * p.k2)
        self._b = (float(sim.joint_damping), float(sim.motor_damping))
        self._dirl = [float(x) for x in self.dir]
        self._pin = arm._pin
        lower, upper = position_limits(p.urdf, ARM_JOINTS)
        self.end_stops = JointEndStops(ARM_JOINTS, lower, upper, sim.end_stop_margin, sim.end_stop_stiffness,
                                       sim.end_stop_damping)
        (lo1, hi1), (lo2, hi2) = self.end_stops.stops
        self._free = (lo1, hi1, lo2, hi2)        # the joints' range without contact, rad
        self._q = np.zeros(2)                    # Pinocchio's inputs, filled in place each step
        self._v = np.zeros(2)
        self._joint = np.zeros(2)

    @property
    def z(self) -> Vec:
        """State (theta1, theta2, alpha1, phi12, epsilon12), rad (a copy: assign to set it)."""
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

    @staticmethod
    def _state(value: npt.ArrayLike, name: str) -> list[float]:
        v = np.asarray(value, dtype=float).reshape(5)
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
        """The springs' joint torques (T1, T2) of the last step, N m (eq. 19)."""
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
        d1, d2, d3 = self._dirl
        z, zd = self._z, self._zd
        return [d1 * z[2], d2 * z[3], d3 * z[4]], [d1 * zd[2], d2 * zd[3], d3 * zd[4]]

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
        """Spring forces (f_alpha, f_phi12, f_eps12) at the current state, N.

        eq. 16-18, except that a quadratic spring below its rising branch (dl < -k1 / (2 k2)) holds its
        least force k0 - k1² / (4 k2) (rate 0: the force stays continuous and never grows with slack)."""
        return np.array(self._spring_forces(self._z))

    def _spring_forces(self, z: list[float]) -> list[float]:
        """:meth:`spring_forces` at ``z`` = [theta1, theta2, alpha1, phi12, epsilon12], in floats."""
        t1, t2 = z[0], z[1]
        r = self._r_m
        (a1, b1), (a2, b2), (a3, b3) = self._D
        k3, k2, k1, k0 = self._k
        dl_min, f_min = self._dl_min, self._f_min
        dl_phi = r * z[3] + a2 * t1 + b2 * t2           # eq. 13-15: dl = r_m m + D theta
        dl_eps = r * z[4] + a3 * t1 + b3 * t2
        return [k3 * (r * z[2] + a1 * t1 + b1 * t2),     # eq. 16: the SEA, linear
                f_min if dl_phi < dl_min else (k2 * dl_phi + k1) * dl_phi + k0,   # eq. 17-18
                f_min if dl_eps < dl_min else (k2 * dl_eps + k1) * dl_eps + k0]

    def step(self, h: float, tau_m: Torques, held: Sequence[bool] | None = None) -> None:
        """Advance ``h`` s (<= ARM_SUBSTEP) under motor-shaft torques tau_m, N m; ``held`` motors are braked.

        Semi-implicit Euler on the joints (ABA through Pinocchio) and the motors: the springs act on the
        joints with T = −Dᵀ f (eq. 19) and load the motors with r_m f; viscous friction on both."""
        if not 0.0 < h <= ARM_SUBSTEP * (1.0 + 1e-9):
            raise ValueError(f"step must be in (0, {ARM_SUBSTEP}] s, got {h}")
        lim = self.tau_max
        x1, x2, x3 = tau_m
        d1, d2, d3 = self._dirl
        # min(max(x, -lim), lim), comparison for comparison as the builtins make them (NaN stays NaN)
        low = -lim
        x1, x2, x3 = float(x1), float(x2), float(x3)
        x1 = low if low > x1 else x1
        x2 = low if low > x2 else x2
        x3 = low if low > x3 else x3
        tau = [d1 * (lim if lim < x1 else x1), d2 * (lim if lim < x2 else x2), d3 * (lim if lim < x3 else x3)]
        z, zd = self._z, self._zd
        f1, f2, f3 = self._spring_forces(z)
        (a1, b1), (a2, b2), (a3, b3) = self._D
        T1 = -(a1 * f1 + a2 * f2 + a3 * f3)             # -Q[:2], Q = Dzᵀ f
        T2 = -(b1 * f1 + b2 * f2 + b3 * f3)
        bj, bm = self._b
        q, v, joint = self._q, self._v, self._joint
        q[0], q[1], v[0], v[1] = z[0], z[1], zd[0], zd[1]
        joint[0], joint[1] = T1 - bj * zd[0], T2 - bj * zd[1]
        lo1, hi1, lo2, hi2 = self._free
        if not (lo1 <= z[0] <= hi1 and lo2 <= z[1] <= hi2):      # on an end stop
            s1, s2 = self.end_stops.torques(self.t, z[:2], zd[:2])
            joint[0] += s1
            joint[1] += s2
        if self._forced:
            joint += jacobian(self.p, q).T @ self.force
        qdd1, qdd2 = self._pin.aba(self.arm.model, self.arm.data, q, v, joint).tolist()
        r, k = self._r_m, self._inv_J_m * h
        w1, w2, w3 = zd[2], zd[3], zd[4]
        new = [zd[0] + qdd1 * h, zd[1] + qdd2 * h, w1 + (tau[0] - r * f1 - bm * w1) * k,
               w2 + (tau[1] - r * f2 - bm * w2) * k, w3 + (tau[2] - r * f3 - bm * w3) * k]
        if held is not None and any(held):
            for i, brake in enumerate(held):
                if brake:
                    new[2 + i] = 0.0          # holding brake: the motor stands, the brake takes the spring load
                    tau[i] = 0.0
        bound = ARM_SPEED_BOUND
        n0, n1, n2, n3, n4 = new                      # (every one inside, written out; false for NaN too:)
        if not (-bound < n0 < bound and -bound < n1 < bound and -bound < n2 < bound and -bound < n3 < bound
                and -bound < n4 < bound):             # the state stays as it was
            raise SimulationError(
                f"arm simulation diverged at t = {self.t:.4f} s: velocities {[float(f'{w:.4g}') for w in new]} "
                f"rad/s beyond {bound:g} rad/s at theta = {[round(x, 4) for x in z[:2]]} rad, motors "
                f"{[round(x, 4) for x in z[2:]]} rad; the state is kept from before this step")
        self._T = (T1, T2)
        self._tau = (tau[0], tau[1], tau[2])
        self._zd = new
        self._z = [z[0] + new[0] * h, z[1] + new[1] * h, z[2] + new[2] * h, z[3] + new[3] * h, z[4] + new[4] * h]
        self.t += h

    def ground_truth(self) -> tuple[Sequence[float], Sequence[float], Sequence[float]]:
        """(position, velocity, effort) in the order of ``ground_truth_names`` (floats)."""
        return tuple(self._z), tuple(self._zd), (*self._T, *self._tau)

    def events(self) -> list[str]:
        """The end stops' hits and their ends since the last call (:meth:`JointEndStops.events`), once each."""
        return self.end_stops.events(self.t)


def ground_truth_names(hw: HardwareSpec) -> tuple[str, ...]:
    """The names of the ground truth of the plant ``hw`` describes, in :meth:`ground_truth` order."""
    return RdjaPlant.ground_truth_names if hw.mechanism == "rdja" else ArmPlant.ground_truth_names


def check_plant_file(hw: HardwareSpec, plant: PlantFile) -> None:
    """ParameterError unless ``plant`` can be the simulated plant of ``hw``: an RDJ-DA with the hardware's gear
    ratios (the drives' encoders count motor turns through them; a plant file may differ in everything else)."""
    if hw.mechanism != "rdja":
        raise ParameterError(f"{plant.source}: a plant file of its own is for the RDJ-DA; the {hw.mechanism} plant "
                             f"of {hw.source} is its parameter set {hw.parameter_set}")
    params = hw.params
    assert isinstance(params, RdjaParams)
    for key, mine, theirs in (("N1", plant.params.N1, params.N1), ("N2", plant.params.N2, params.N2)):
        if mine != theirs:
            raise ParameterError(f"{plant.source}: design.{key}: {mine:g} differs from {theirs:g} of the hardware "
                                 f"{hw.name} (parameter set {hw.parameter_set}): the drives' encoders count the "
                                 "hardware's gear ratios")


def make_plant(hw: HardwareSpec, plant: PlantFile | None = None) -> RdjaPlant | ArmPlant:
    """The plant a hardware file describes, at rest (the arm at ``sim.theta0`` with ``sim.f_cc0``); ``plant``:
    the RDJ-DA's own mechanism and non-ideal effects instead of the hardware's parameter set
    (:func:`check_plant_file`)."""
    directions = [d.direction for d in hw.drives]
    if plant is not None:
        check_plant_file(hw, plant)
    if hw.mechanism == "rdja":
        assert isinstance(hw.params, RdjaParams) and isinstance(hw.sim, RdjaSimSpec)
        if plant is None:
            return RdjaPlant(RdjaModel.from_params(hw.params), directions, hw.sim)
        return RdjaPlant(RdjaModel.from_params(plant.params), directions, hw.sim, plant.nonideal)
    assert isinstance(hw.params, ArmParams) and isinstance(hw.sim, ArmSimSpec)
    return ArmPlant(hw.params, ArmModel(hw.params.urdf), directions, hw.sim)
