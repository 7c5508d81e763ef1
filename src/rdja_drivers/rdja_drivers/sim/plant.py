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

from rdja_description.arm.kinematics import jacobian
from rdja_description.arm.structure import STRUCTURE_1M2B, STRUCTURE_4M, ArmStructure
from rdja_description.arm.urdf import ArmModel
from rdja_description.joint_limits import position_limits
from rdja_description.params import ArmParams, ParameterError, RdjaParams
from rdja_description.rdja.model import RdjaModel
from rdja_description.rdja.plant_file import PlantFile
from rdja_drivers.hardware import ArmSimSpec, HardwareSpec, RdjaSimSpec
from rdja_drivers.sim.arm_springs import PlantSprings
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
        lo1, hi1, lo2, hi2 = self._free
        if not (lo1 <= z[0] <= hi1 and lo2 <= z[1] <= hi2):      # on an end stop
            s1, s2 = self.end_stops.torques(self.t, z[:2], zd[:2])
            joint[0] += s1
            joint[1] += s2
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

    def events(self) -> list[str]:
        """The end stops' hits and their ends since the last call (:meth:`JointEndStops.events`), once each."""
        return self.end_stops.events(self.t)


def ground_truth_names(hw: HardwareSpec) -> tuple[str, ...]:
    """The names of the ground truth of the plant ``hw`` describes, in :meth:`ground_truth` order."""
    return RdjaPlant.ground_truth_names if hw.mechanism == "rdja" else (*ARM_JOINTS, *hw.actuator_names)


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
    structure = STRUCTURE_4M if hw.mechanism == "arm4m" else STRUCTURE_1M2B
    return ArmPlant(hw.params, ArmModel(hw.params.urdf), directions, hw.sim, structure, hw.actuator_names)
