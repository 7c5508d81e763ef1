"""The damping through the equilibrium bounded per mode (rdja_control.arm.damping): the critical gain of (3)
against the exact sampled loop of one mode, the lead per mode, and the 4m arm nearly extended at the high
level, which limit-cycled with damping_time 0.2 s, on the ROS-free closed loop (tests/rdja_arm_loop.py)."""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt
import pytest
import scipy.linalg
from rdja_arm_loop import LoopRig

from rdja_control.arm import damping
from rdja_control.arm.analysis import equilibrium_stiffness
from rdja_control.arm.damping import GAIN_MARGIN, DampingLead, critical_gain
from rdja_control.arm.measure.profiles import Transition
from rdja_control.arm.measure.session import DEFAULT_POSES_DEG, MeasurementPlan, move_to_pose
from rdja_control.arm.setpoint_step import VELOCITY_FILTER
from rdja_description.arm.kinematics import forward_kinematics
from rdja_description.arm.structure import arm_structure
from rdja_description.arm.urdf import ArmModel
from rdja_description.params import load_arm

Vec = npt.NDArray[np.float64]


def sampled_loop_radius(omega: float, tau: float, period: float, filter_time: float = VELOCITY_FILTER) -> float:
    """The spectral radius of one mode's exact sampled loop: eta'' = -omega² (eta - e) between samples (e held),
    the speed from the difference of two samples low-passed (a = T / (T + tau_f), as the set-point step's),
    the lead e = -tau v from the sample k acting from the sample k + 1. State: eta, eta', the last eta, the
    speed, the lead waiting to latch."""
    A = np.array([[0.0, 1.0], [-omega ** 2, 0.0]])
    B = np.array([[0.0], [omega ** 2]])
    E = scipy.linalg.expm(np.block([[A, B], [np.zeros((1, 3))]]) * period)
    Ad, Bd = E[:2, :2], E[:2, 2]
    a = period / (period + filter_time)
    speed = np.array([a / period, 0.0, -a / period, 1.0 - a, 0.0])        # v_k from eta_k, eta_k-1, v_k-1
    F = np.zeros((5, 5))
    F[:2, :2], F[:2, 4] = Ad, Bd                  # the plant over the period under the lead latched at k
    F[2, 0] = 1.0                                 # the last eta
    F[3] = speed
    F[4] = -tau * speed                           # the lead of sample k, latched at k + 1
    return float(np.max(np.abs(np.linalg.eigvals(F))))


def sampled_critical(omega: float, period: float) -> float:
    """The longest tau at which the exact sampled loop is stable (bisection), s."""
    low, high = 0.0, 20.0
    for _ in range(40):
        mid = 0.5 * (low + high)
        if sampled_loop_radius(omega, mid, period) < 1.0:
            low = mid
        else:
            high = mid
    return low


@pytest.mark.parametrize("period", [1e-3, 2e-3])
@pytest.mark.parametrize("omega", [10.0, 20.0, 29.5, 42.0, 60.0, 100.0])
def test_the_bound_keeps_a_margin_on_the_exact_sampled_loop(period: float, omega: float) -> None:
    """(4) of the module: within omega T <= 0.2 the bounded tau keeps the exact sampled loop stable with at least
    1.6 of gain margin, and the exact loop itself loses its stability at its critical tau (the model has teeth)."""
    bound = critical_gain(period, VELOCITY_FILTER) / (GAIN_MARGIN * omega ** 2)
    exact = sampled_critical(omega, period)
    assert sampled_loop_radius(omega, bound, period) < 1.0
    assert exact / bound >= 1.6
    assert sampled_loop_radius(omega, 1.05 * exact, period) > 1.0


def test_the_critical_gain_of_the_4m_on_its_2_ms_sync() -> None:
    """The module's figures: g_c = 265 1/s at T = 2 ms, tau_f = 10 ms, so 42 rad/s (theta2 = 10 deg, 90 N) is
    stable below 0.15 s and bounded to 0.075 s; the exact sampled loop at 40 rad/s (20 deg) is just stable with
    0.2 s, at 42 rad/s not."""
    g_c = critical_gain(2e-3, VELOCITY_FILTER)
    assert g_c == pytest.approx(265.3, abs=0.5)
    assert g_c / 42.0 ** 2 == pytest.approx(0.150, abs=1e-3)
    assert sampled_loop_radius(40.0, 0.2, 2e-3) < 1.0 < sampled_loop_radius(42.0, 0.2, 2e-3)
    with pytest.raises(ValueError, match="period"):
        critical_gain(0.0, VELOCITY_FILTER)


def test_the_lead_is_tau_d_on_the_modes_below_the_bound_and_bounded_on_the_stiff_one() -> None:
    """Unbounded the lead is D tau_d / r_m (Phi Phiᵀ M = I); at the 4m's theta2 = 10 deg, 90 N the stiff mode
    (42 rad/s) gets g_c / (2 omega²) and the slow mode keeps tau_d: the lead of the mode shapes is theirs."""
    p = load_arm("salvucci2013_4m", structure="4m")
    s = arm_structure("4m")
    lead = DampingLead(p, s, VELOCITY_FILTER)
    theta = np.array([0.0, math.radians(10.0)])
    slack = s.motor_angles(p, theta, 5.0)
    np.testing.assert_allclose(lead.matrix(theta, slack, 0.2, 2e-3), s.spring_jacobian(p) / p.r_m * 0.2, atol=1e-12)
    assert lead.taus == (0.2, 0.2)
    m = s.motor_angles(p, theta, 90.0)
    L = lead.matrix(theta, m, 0.2, 2e-3)
    omega = lead.omegas
    assert omega[1] == pytest.approx(42.04, abs=0.01)
    assert lead.taus[0] == 0.2 and lead.taus[1] == pytest.approx(265.3 / (2.0 * 42.04 ** 2), rel=2e-3)
    M = ArmModel(p.urdf).mass_matrix(theta)
    K = np.asarray(s.joint_stiffness(p, theta, m))
    w2, V = scipy.linalg.eigh(K, M)
    assert math.sqrt(w2[1]) == pytest.approx(omega[1], rel=1e-9)
    for i in range(2):
        np.testing.assert_allclose(L @ V[:, i], s.spring_jacobian(p) / p.r_m @ V[:, i] * lead.taus[i], atol=1e-12)


@pytest.mark.parametrize("f_cc", [5.0, 90.0])
def test_the_1m2b_arm_with_its_1_ms_sync_is_never_bounded_at_the_measured_poses(f_cc: float) -> None:
    """Its stiffest mode (29.5 rad/s at theta2 = 10 deg and 90 N) allows 0.30 s: the 1m2b's damping of 0.2 s is
    what it was at every default pose."""
    p = load_arm("salvucci2013", structure="1m2b")
    s = arm_structure("1m2b")
    lead = DampingLead(p, s, VELOCITY_FILTER)
    for deg in DEFAULT_POSES_DEG:
        theta = np.array([0.0, math.radians(deg)])
        lead.matrix(theta, s.motor_angles(p, theta, f_cc), 0.2, 1e-3)
        assert lead.taus == (0.2, 0.2), deg


def soft_push(rig: LoopRig, theta: Vec, f_cc: float) -> tuple[float, float, float]:
    """A push sized for 10 mm along the soft direction, over 2 s, held 2 s: (deflection measured over the last
    0.4 s, the model's, their standard deviation), m."""
    K = equilibrium_stiffness(rig.p, theta, "4m", f_cc)
    lam, V = np.linalg.eigh(K)
    u, force = V[:, 0], 0.01 * float(lam[0])
    xy0 = forward_kinematics(rig.p, theta)
    t0 = rig.free_from()
    rig.apply(Transition((0.0, 0.0), (force * float(u[0]), force * float(u[1])), t0, 2.0))
    rig.advance(t0 + 4.0)
    _, xy = rig.positions(t0 + 3.6, t0 + 4.0)
    d = (xy - xy0) @ u
    return float(d.mean()), force / float(lam[0]), float(d.std())


def test_damping_time_02_no_longer_makes_the_extended_4m_limit_cycle_at_90_n(monkeypatch: pytest.MonkeyPatch
                                                                           ) -> None:
    """The 4m arm at theta2 = 10 deg, 90 N, damping_time 0.2 s on the closed loop: with the bound it holds the
    push's 10 mm within 1 % and still to a micrometre, the motors short of their 10 N m; unbounded (the critical
    gain taken as infinite) the stiff mode limit-cycles, the motors at their limit."""
    plan = MeasurementPlan()
    theta = plan.theta(10.0)
    results = {}
    for bounded in (True, False):
        if not bounded:
            monkeypatch.setattr(damping, "critical_gain", lambda period, filter_time: math.inf)
        rig = LoopRig("salvucci2013_4m", damping_time=plan.damping_time)
        rig.advance(0.3)
        move_to_pose(rig, rig.p, "4m", plan, plan.theta(90.0), theta)
        rig.set_co_contraction(90.0)
        rig.advance(rig.now() + 3.0)
        rig.step.damping_time = 0.2
        n = len(rig.tau_log)
        results[bounded] = (*soft_push(rig, theta, 90.0), float(np.max(np.abs(rig.tau_log[n:]))), rig.step.damping_taus)
    measured, model, std, tau_max, taus = results[True]
    assert measured == pytest.approx(model, rel=0.01) and std < 1e-5 and tau_max < 9.9
    assert taus[0] == 0.2 and taus[1] < 0.08
    measured, model, std, tau_max, taus = results[False]
    assert taus == (0.2, 0.2)
    assert std > 1e-3 and tau_max >= 9.99
