"""The 4m parameter set, the two structures behind one interface, and the inverse problem under a load."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from rdja_control.arm.force import actuator_torque_limits, fsmin, max_force_along
from rdja_description.arm.inputs import structure_of
from rdja_description.arm.inverse import (
    LoadError,
    holding_torque,
    loaded_motor_angles,
    loaded_spring_forces,
    motor_angles_1m2b,
    motor_angles_4m,
)
from rdja_description.arm.kinematics import jacobian
from rdja_description.arm.structure import STRUCTURE_1M2B, STRUCTURE_4M, ArmStructure, arm_structure
from rdja_description.arm.torque import joint_torque_4m, joint_torque_4m_scalar, spring_forces_4m
from rdja_description.params import ParameterError, Structure, load_arm

P1 = load_arm("salvucci2013")
P4 = load_arm("salvucci2013_4m")
POSES = [(0.0, math.radians(30.0)), (0.3, math.radians(90.0)), (-0.4, math.radians(150.0))]


def test_the_4m_set_shares_table_i_and_has_no_sea() -> None:
    """Table I is one table: the 4m set has the 1m2b's links, pulleys r_m, r1, r2, quadratic springs, motor
    limit and co-contraction range; no SEA spring k3 and no free pulley r12 (eq. 1-12 use neither)."""
    assert P4.structure == "4m" and P1.structure == "1m2b"
    for name in ("L1", "L2", "r_m", "r1", "r2", "k0", "k1", "k2", "tau_motor_max", "f_cc_min", "f_cc_max", "m1",
                 "m2", "I1", "I2"):
        assert getattr(P4, name) == getattr(P1, name), name
    assert P4.r12 == 0.0 and P4.k3 == 0.0
    # The analysis of the 4m arm is the same on either set; the 1m2b's needs the 1m2b set.
    theta = POSES[0]
    assert fsmin(P4, theta, "4m")[0] == fsmin(P1, theta, "4m")[0]
    np.testing.assert_array_equal(actuator_torque_limits(P4, "4m"), [9.5, 9.5])
    with pytest.raises(ValueError, match="describes a 4m arm"):
        structure_of(P4, "1m2b")
    with pytest.raises(ParameterError, match="a 1m2b arm's parameter set is needed"):
        load_arm("salvucci2013_4m", structure="1m2b")
    assert load_arm("salvucci2013", structure="4m").structure == "1m2b"    # (Table I describes both)


@pytest.mark.parametrize("s", [STRUCTURE_1M2B, STRUCTURE_4M], ids=["1m2b", "4m"])
def test_the_structures_dispatch_to_their_model(s: ArmStructure) -> None:
    p = P1 if s.name == "1m2b" else P4
    assert arm_structure(s.name) is s and s.n_motors == len(s.motors) == s.spring_jacobian(p).shape[0]
    for theta in POSES:
        m = s.motor_angles(p, theta, 20.0) + np.linspace(0.01, 0.04, s.n_motors)
        T = s.joint_torque(p, theta, m)
        np.testing.assert_allclose(s.joint_torque_scalar(p, *theta, *m), T, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(s.motor_loads(p, theta, m), p.r_m * s.spring_forces(p, theta, m))


def test_the_4m_scalar_torque_is_eq_9() -> None:
    theta, m = POSES[1], motor_angles_4m(P4, POSES[1], 10.0) + np.array([0.02, -0.01, 0.03, 0.0])
    f = spring_forces_4m(P4, theta, m)
    expected = (P4.r1 * (f[0] - f[1]), P4.r2 * (f[2] - f[3]))      # eq. 9, the second row's r1 read r2
    np.testing.assert_allclose(joint_torque_4m_scalar(P4, *theta, *m), expected, rtol=1e-13)
    np.testing.assert_allclose(joint_torque_4m(P4, theta, m), expected, rtol=1e-13)


@pytest.mark.parametrize("structure", ["1m2b", "4m"])
@pytest.mark.parametrize("theta", POSES)
def test_a_loaded_equilibrium_holds_the_load_with_each_slack_spring_at_f_cc(structure: Structure,
                                                                           theta: tuple[float, float]) -> None:
    """T = -Jᵀ F at theta (statics) with each pair's slacker spring at f_cc, the other at f_cc + |tau| / r."""
    p = P1 if structure == "1m2b" else P4
    s = arm_structure(structure)
    F = np.array([2.5, -1.5])
    T = holding_torque(p, theta, F)
    np.testing.assert_allclose(T + jacobian(p, theta).T @ F, 0.0, atol=1e-14)
    for f_cc in (5.0, 30.0):
        m = loaded_motor_angles(p, structure, theta, f_cc, T)
        np.testing.assert_allclose(s.joint_torque(p, theta, m), T, atol=1e-9)
        f = s.spring_forces(p, theta, m)
        pairs = [(1, 2)] if structure == "1m2b" else [(0, 1), (2, 3)]
        for a, b in pairs:
            assert min(f[a], f[b]) == pytest.approx(f_cc, abs=1e-9)
        if structure == "1m2b":     # the SEA carries tau_alpha = T1 - (r12 / r2) T2 (eq. 19)
            assert p.r1 * f[0] == pytest.approx(T[0] - p.r12 / p.r2 * T[1], abs=1e-9)
    # No load: the unloaded set-points, exactly.
    zero = motor_angles_1m2b(p, theta, 5.0) if structure == "1m2b" else motor_angles_4m(p, theta, 5.0)
    np.testing.assert_array_equal(loaded_motor_angles(p, structure, theta, 5.0), zero)


@pytest.mark.parametrize("structure", ["1m2b", "4m"])
def test_a_load_beyond_a_motor_limit_is_refused_at_the_analysis_maximum(structure: Structure) -> None:
    """The largest load the inverse accepts along a direction is the analysis's maximum force there (section
    III): the pair's r (tau_max / r_m - f_cc), the SEA's r1 tau_max / r_m."""
    p = P1 if structure == "1m2b" else P4
    theta = POSES[0]
    for deg in (0.0, 70.0, 200.0):
        d = np.array([math.cos(math.radians(deg)), math.sin(math.radians(deg))])
        F_max = float(max_force_along(p, theta, [math.radians(deg)], structure)[0])
        loaded_spring_forces(p, structure, holding_torque(p, theta, 0.999 * F_max * d), 5.0)
        with pytest.raises(LoadError, match="above its limit 10 N m"):
            loaded_spring_forces(p, structure, holding_torque(p, theta, 1.001 * F_max * d), 5.0)
    with pytest.raises(ValueError, match="torque"):
        loaded_spring_forces(p, structure, (math.nan, 0.0), 5.0)
    with pytest.raises(ValueError, match="outside"):
        loaded_spring_forces(p, structure, (0.0, 0.0), 101.0)


def test_a_bad_4m_set_is_refused(tmp_path: Path) -> None:
    text = Path(P4.source).read_text()
    for old, new, match in (("mechanism: arm_4m", "mechanism: arm_5m", "mechanism"),
                            ("  k2: 1.0e5", "  k2: -1.0e5", "k2")):
        bad = tmp_path / "bad.yaml"
        bad.write_text(text.replace(old, new))
        with pytest.raises(ParameterError, match=match):
            load_arm(str(bad))
    assert load_arm("salvucci2013_4m").k3_net == 0.0
