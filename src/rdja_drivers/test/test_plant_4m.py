"""The 4m arm's plant (the ArmPlant with the 4m structure's springs) against [1m2b] eq. 1-12 and the analysis;
its hardware file (four CSP drives, two joint encoders, a 2 ms SYNC)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rdja_control.arm.analysis import equilibrium_stiffness
from rdja_control.arm.measure.planning import loaded_stiffness
from rdja_description.arm.inverse import holding_torque, loaded_motor_angles, motor_angles_4m
from rdja_description.arm.kinematics import jacobian
from rdja_description.arm.stiffness import cartesian_stiffness
from rdja_description.arm.torque import joint_stiffness_4m, joint_torque_4m, motor_loads_4m, spring_forces_4m
from rdja_description.params import ArmParams
from rdja_drivers.busload import frame_bits
from rdja_drivers.hardware import ArmSimSpec, load_hardware
from rdja_drivers.sim.plant import ArmPlant, ground_truth_names, make_plant
from rdja_msgs_py.names import ARM4M_ACTUATORS, ARM_JOINTS

HW = load_hardware("salvucci2013_4m")
assert isinstance(HW.params, ArmParams) and isinstance(HW.sim, ArmSimSpec)
P: ArmParams = HW.params
SIM: ArmSimSpec = HW.sim
H = ArmPlant.substep
POSES = [(0.0, math.radians(30.0)), (0.4, math.radians(90.0)), (-0.3, math.radians(150.0))]


def plant() -> ArmPlant:
    p = make_plant(HW)
    assert isinstance(p, ArmPlant)
    return p


def at(p: ArmPlant, theta: tuple[float, float], m: np.ndarray) -> None:
    p.z = np.concatenate([theta, m])
    p.zd = np.zeros(6)


def test_the_hardware_file_is_four_csp_drives_and_two_joint_encoders() -> None:
    assert HW.mechanism == "arm4m" and HW.mode == "csp" and HW.actuator_names == ARM4M_ACTUATORS
    assert [(e.name, e.drive) for e in HW.joint_encoders] == [("joint1", "flexor1"), ("joint2", "flexor2")]
    assert all(d.gear_ratio == 1.0 and d.tau_max == P.tau_motor_max for d in HW.drives)
    assert HW.sync_period == 0.002 and P.structure == "4m"
    # One 2 ms cycle: SYNC, four RPDO1, four TPDO1, the flexors' TPDO2 every 10 ms: 50.7 % of 1 Mbit/s.
    bits = frame_bits(0) + sum(frame_bits(sum(o.size for o in d.rpdo1)) + frame_bits(sum(o.size for o in d.tpdo1))
                               for d in HW.drives)
    bits_10ms = 5 * bits + sum(frame_bits(sum(o.size for o in d.tpdo2)) for d in HW.drives if d.tpdo2)
    assert bits_10ms / 0.01 / 1e6 == pytest.approx(0.5065, abs=1e-4)


def test_the_4m_plant_starts_at_rest_with_its_names() -> None:
    p = plant()
    assert p.ground_truth_names == (*ARM_JOINTS, *ARM4M_ACTUATORS) == ground_truth_names(HW)
    assert np.allclose(p.theta, SIM.theta0)
    np.testing.assert_allclose(p.m, motor_angles_4m(P, SIM.theta0, SIM.f_cc0))
    assert np.allclose(p.T, 0.0, atol=1e-9)
    m0 = p.m.copy()
    for _ in range(500):
        p.step(H, np.zeros(4), [True] * 4)
    assert np.allclose(p.m, m0) and np.allclose(p.theta, SIM.theta0, atol=1e-9) and p.at_rest()


@pytest.mark.parametrize("theta", POSES)
def test_the_4m_plant_springs_are_eq_5_9_and_load_the_motors(theta: tuple[float, float]) -> None:
    p = plant()
    m = motor_angles_4m(P, theta, 20.0) + np.array([0.01, -0.02, 0.015, 0.0])
    at(p, theta, m)
    np.testing.assert_allclose(p.spring_forces(), spring_forces_4m(P, theta, m), rtol=1e-12)
    p.step(H, np.zeros(4), [True] * 4)
    np.testing.assert_allclose(p.T, joint_torque_4m(P, theta, m), rtol=1e-12, atol=1e-12)
    f = p.spring_forces()
    np.testing.assert_allclose(p.Dz.T[2:] @ f, motor_loads_4m(P, p.theta, p.m), rtol=1e-12)


@pytest.mark.parametrize("theta", POSES)
def test_the_4m_plant_statics_match_the_analysis(theta: tuple[float, float]) -> None:
    """At the loaded set-points the springs balance the external force F (T = -Jᵀ F: no joint acceleration),
    and the plant's own joint stiffness -dT/dtheta (finite differences of its springs) is eq. 10, its
    Cartesian stiffness eq. 28 of the analysis, at both co-contraction levels."""
    F = np.array([1.0, -1.5])
    for f_cc in (P.f_cc_min, 40.0):
        p = plant()
        m = loaded_motor_angles(P, "4m", theta, f_cc, holding_torque(P, theta, F))
        at(p, theta, m)
        p.set_external(np.array([*F, 0.0]), np.zeros(3))
        p.step(H, np.zeros(4), [True] * 4)
        assert np.max(np.abs(p.zd[:2])) < 1e-10                   # rad/s after one step: in balance
        # The plant's joint stiffness from its springs, by central differences about the unloaded equilibrium.
        m0 = motor_angles_4m(P, theta, f_cc)
        Kj = np.zeros((2, 2))
        for j in range(2):
            T = []
            for sign in (1.0, -1.0):
                q = np.array(theta, dtype=float)
                q[j] += sign * 1e-6
                at(p, (float(q[0]), float(q[1])), m0)
                p.set_external(np.zeros(3), np.zeros(3))
                p.step(H, np.zeros(4), [True] * 4)
                T.append(p.T)
            Kj[:, j] = -(T[0] - T[1]) / 2e-6
        np.testing.assert_allclose(Kj, joint_stiffness_4m(P, theta, m0), rtol=1e-6, atol=1e-6)
        K = cartesian_stiffness(Kj, jacobian(P, theta))
        np.testing.assert_allclose(K, equilibrium_stiffness(P, theta, "4m", f_cc), rtol=1e-6)


@pytest.mark.parametrize(("hardware", "force", "stable"), [("salvucci2013", 8.0, True), ("salvucci2013", 20.0, False),
                                                           ("salvucci2013_4m", 15.0, True),
                                                           ("salvucci2013_4m", 30.0, False)])
def test_a_push_along_the_extended_arm_buckles_the_plant_where_the_loaded_stiffness_says(
        hardware: str, force: float, stable: bool) -> None:
    """Motors braked at the loaded set-points for F along −x at theta2 = 10 deg: the plant holds it where the
    loaded stiffness (springs and the force's geometric term) is positive definite and runs away where it
    is not (why ``rdja-arm measure`` ramps forces over the stable half circle only)."""
    hw = load_hardware(hardware)
    p_arm = hw.params
    assert isinstance(p_arm, ArmParams)
    plant_ = make_plant(hw)
    assert isinstance(plant_, ArmPlant)
    structure = p_arm.structure
    theta = np.array([0.0, math.radians(10.0)])
    F = np.array([-force, 0.0])
    assert (np.linalg.eigvalsh(loaded_stiffness(p_arm, structure, theta, 5.0, F))[0] > 0.0) == stable
    m = loaded_motor_angles(p_arm, structure, theta, 5.0, holding_torque(p_arm, theta, F))
    n = len(m)
    plant_.z = np.concatenate([theta + np.array([0.0, 1e-3]), m])        # a milliradian off
    plant_.zd = np.zeros(2 + n)
    plant_.set_external(np.array([*F, 0.0]), np.zeros(3))
    for _ in range(int(2.5 / H)):
        plant_.step(H, np.zeros(n), [True] * n)
    off = float(np.max(np.abs(plant_.theta - theta)))
    assert (off < 5e-3) == stable, off
