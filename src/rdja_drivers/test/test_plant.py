"""Plant physics: the RDJ-DA joint against eq. 40-41 (actuator_acceleration), hard stop, saturation; the arm
against [1m2b] eq. 19 and Pinocchio."""

from __future__ import annotations

import numpy as np
import pytest

from rdja_description.arm.kinematics import jacobian
from rdja_description.arm.torque import joint_torque_1m2b, motor_loads_1m2b, spring_forces_1m2b
from rdja_description.rdja.dynamics import actuator_acceleration
from rdja_description.rdja.model import RdjaModel
from rdja_drivers.hardware import ArmSimSpec, load_hardware
from rdja_drivers.sim.plant import ARM_SPEED_BOUND, MAX_SUBSTEP, ArmPlant, RdjaPlant, SimulationError, make_plant

H = MAX_SUBSTEP


def rdja() -> RdjaPlant:
    p = make_plant(load_hardware("nagai2011"))
    assert isinstance(p, RdjaPlant)
    return p


def arm() -> ArmPlant:
    p = make_plant(load_hardware("salvucci2013"))
    assert isinstance(p, ArmPlant)
    return p


def rk4(model: RdjaModel, x: np.ndarray, tau_Am: np.ndarray, tau_E: float, dt: float, n: int) -> np.ndarray:
    """Reference: eq. 40-41 through actuator_acceleration, RK4 with n steps."""
    def f(x: np.ndarray) -> np.ndarray:
        return np.concatenate([x[2:], actuator_acceleration(model, float(x[1]), tau_Am, tau_E)])
    h = dt / n
    for _ in range(n):
        k1 = f(x)
        k2 = f(x + 0.5 * h * k1)
        k3 = f(x + 0.5 * h * k2)
        k4 = f(x + h * k3)
        x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return x


def test_rdja_steps_solve_eq_40_41() -> None:
    p = rdja()
    m = p.model
    p.x = np.array([0.1, 0.02, 1.0, -2.0])
    p.set_external(np.zeros(3), np.array([0.0, 0.0, 3.0]))
    tau_m = np.array([0.2, -0.1])                                  # motor shaft, N m
    for _ in range(200):                                           # 20 ms through the spring's swing
        p.step(H, tau_m)
    ref = rk4(m, np.array([0.1, 0.02, 1.0, -2.0]), m.N * tau_m, 3.0, 0.02, 2000)
    assert np.allclose(p.x, ref, rtol=1e-8, atol=1e-10)
    assert p.t == pytest.approx(0.02)


def test_rdja_acceleration_is_M_A_inverse_tau() -> None:
    p = rdja()
    a = 300.0
    tau_A = p.model.M_A @ np.array([a, 0.0])                       # the spring stays at rest
    for _ in range(100):
        p.step(H, tau_A / p.N)
    assert p.v[0] == pytest.approx(a * 0.01, rel=1e-9)
    assert p.q[0] == pytest.approx(0.5 * a * 0.01**2, rel=1e-9)
    assert abs(p.v[1]) < 1e-9


def test_rdja_motor_torque_saturates_at_tau_m_max() -> None:
    a, b = rdja(), rdja()
    a.step(H, np.array([5.0, -5.0]))
    b.step(H, a.tau_m_max * np.array([1.0, -1.0]))
    assert np.allclose(a.x, b.x) and np.allclose(a.tau_Am, a.N * a.tau_m_max * np.array([1.0, -1.0]))


def test_rdja_hard_stop_pushes_back_without_eating_the_energy() -> None:
    p = rdja()
    m = p.model
    M2 = 1.0 / np.linalg.inv(m.M_A)[1, 1]                          # actuator 2's inertia with actuator 1 free
    v0 = 1.2 * m.stroke * np.sqrt(m.K_r / M2)                      # free swing: 1.2 x the stroke
    v_hit = np.sqrt(v0**2 - m.K_r / M2 * m.stroke**2)              # speed at the stop
    p.x = np.array([0.0, 0.0, 0.0, v0])

    def energy() -> float:
        return float(0.5 * p.v @ m.M_A @ p.v + 0.5 * m.K_r * p.q[1] ** 2)

    e0 = energy()
    peak = 0.0
    while p.v[1] >= 0.0:                                           # out to the stop and back
        p.step(H, np.zeros(2))
        peak = max(peak, float(p.q[1]))
    while p.q[1] > m.stroke:
        p.step(H, np.zeros(2))
    # A stiff contact: the penetration of an undamped K_stop spring hit at v_hit, v_hit sqrt(M2 / K_stop).
    assert m.stroke < peak < m.stroke + 1.2 * v_hit * np.sqrt(M2 / p.stop_stiffness)
    assert 0.5 * e0 < energy() < e0                                # damped contact, not a clamp


def test_rdja_ground_truth_fields() -> None:
    p = rdja()
    p.x = np.array([0.3, 0.05, 2.0, -1.0])
    p.step(H, np.array([0.1, 0.05]))
    pos, vel, eff = p.ground_truth()
    m = p.model
    assert pos[2] == pytest.approx(m.J @ pos[:2]) and vel[2] == pytest.approx(m.J @ vel[:2])
    assert pos[3] == pos[1] and eff[3] == pytest.approx(-m.K_r * pos[1])
    assert eff[:2] == pytest.approx(m.N * np.array([0.1, 0.05]))


def test_arm_starts_at_rest_and_brakes_hold() -> None:
    p = arm()
    sim = load_hardware("salvucci2013").sim
    assert isinstance(sim, ArmSimSpec)
    assert np.allclose(p.theta, sim.theta0)
    assert np.allclose(p.T, 0.0, atol=1e-9)                        # the initial motor angles balance the springs
    m0 = p.m.copy()
    for _ in range(500):
        p.step(H, np.zeros(3), [True, True, True])
    assert np.allclose(p.m, m0) and np.allclose(p.theta, sim.theta0, atol=1e-9)
    assert np.allclose(p.tau_motor, 0.0)


def slack_rule(p: ArmPlant, f: np.ndarray) -> np.ndarray:
    """eq. 16-18 with a quadratic spring below its rising branch at its least force (the plant's law)."""
    dl = p.Dz @ p.z
    out = f.copy()
    slack = np.r_[False, dl[1:] < -p.p.k1 / (2.0 * p.p.k2)]
    out[slack] = p.p.k0 - p.p.k1**2 / (4.0 * p.p.k2)
    return out


def test_arm_springs_match_eq_19_and_the_motor_loads() -> None:
    p = arm()
    rng = np.random.default_rng(3)
    worst = 0.0
    for _ in range(400):                                           # motors driven hard: fast elongations
        p.step(H, rng.normal(0.0, 1.0, 3))
        f_full = slack_rule(p, spring_forces_1m2b(p.p, p.theta, p.m))
        worst = max(worst, float(np.max(np.abs(p.spring_forces() - f_full))))
    assert np.max(np.abs(p.zd[2:])) > 5.0                          # rad/s: the test did move the motors
    assert worst < 1e-9                                            # the plant's forces are eq. 16-18's (N)
    # The forces give T of eq. 19 and the motor loads r_m f.
    p = arm()
    for _ in range(40):
        p.step(H, np.array([0.5, -0.5, 0.5]))
    assert np.all((p.Dz @ p.z)[1:] > -p.p.k1 / (2.0 * p.p.k2))     # on the rising branch: eq. 17-18 as they are
    f = p.spring_forces()
    assert np.allclose(-p.Dz.T[:2] @ f, joint_torque_1m2b(p.p, p.theta, p.m))
    assert np.allclose(p.Dz.T[2:] @ f, motor_loads_1m2b(p.p, p.theta, p.m))


def test_arm_external_force_through_the_jacobian() -> None:
    a, b = arm(), arm()
    F = np.array([3.0, -2.0])
    a.set_external(np.array([*F, 0.0]), np.zeros(3))
    held = [True, True, True]
    a.step(H, np.zeros(3), held)
    b.step(H, np.zeros(3), held)
    expected = a.arm.forward_dynamics(b.theta, np.zeros(2), jacobian(a.p, b.theta).T @ F)
    assert np.allclose((a.zd[:2] - b.zd[:2]) / H, expected, rtol=1e-6)
    with pytest.raises(ValueError, match="finite"):
        a.set_external(np.array([np.nan, 0.0, 0.0]), np.zeros(3))


def test_steps_longer_than_the_plants_substep_are_refused() -> None:
    """0.1 ms for the RDJ-DA, 0.2 ms for the arm (ARM_SUBSTEP)."""
    for p, h, limit in ((rdja(), 2e-4, r"\(0, 0.0001\]"), (arm(), 3e-4, r"\(0, 0.0002\]")):
        with pytest.raises(ValueError, match=limit):
            p.step(h, np.zeros(len(p.motor_angles())))
        p.step(p.substep, np.zeros(len(p.motor_angles())))        # its own substep is accepted


def test_arm_slack_springs_hold_their_least_force_and_the_free_arm_stays_finite() -> None:
    """Unpowered, unbraked motors: the springs' pull (r_m f = 0.5 N m at 5 N) spins them until the bi-articular
    springs go slack. On the parabola's falling branch the pull would then grow as dl² (a negative rate):
    the arm ran to NaN within 3 s. Below the rising branch the force is the least force k0 - k1²/(4 k2)."""
    p = arm()
    least = p.p.k0 - p.p.k1**2 / (4.0 * p.p.k2)                  # 1.9 N (Table I)
    assert least == pytest.approx(1.9)
    for _ in range(30000):                                         # 3 s
        p.step(H, np.zeros(3))
    assert np.all(np.isfinite(p.z)) and np.all(np.isfinite(p.zd))
    dl = p.Dz @ p.z                                                 # elongations (eq. 13-15)
    slack = dl[1:] < -p.p.k1 / (2.0 * p.p.k2)
    assert slack.any(), f"elongations {dl} m: the test meant to make a spring slack"
    assert np.allclose(p.spring_forces()[1:][slack], least)
    assert np.max(np.abs(p.zd)) < 0.5 * 10.0 / 1e-3                 # motors below tau / b_m of the springs' pull


def test_arm_stays_finite_under_saturated_servo_jumps() -> None:
    """Set-point jumps of 0.3 rad every 0.2 s through the drives' servo (kp 200, ki 2000, kd 0.9, 10 N m):
    a bounded input. With the falling branch the arm diverged within 0.05 s."""
    p = arm()
    g = load_hardware("salvucci2013").sim
    assert isinstance(g, ArmSimSpec)
    rng = np.random.default_rng(0)
    integral, sp = np.zeros(3), p.motor_angles()
    for k in range(10000):                                         # 1 s
        if k % 2000 == 0:
            sp = p.motor_angles() + rng.uniform(-0.3, 0.3, 3)
        e = sp - p.motor_angles()
        tau = np.clip(g.kp * e + g.ki * integral - g.kd * p.motor_velocities(), -10.0, 10.0)
        integral += e * H
        p.step(H, tau)
    assert np.all(np.isfinite(p.z)) and np.max(np.abs(p.zd)) < 100.0, f"z {p.z}, z' {p.zd}"


def test_a_diverging_arm_state_raises_a_simulation_fault_and_keeps_the_state() -> None:
    p = arm()
    p.zd = np.array([0.0, 0.5 * ARM_SPEED_BOUND, 0.0, 0.0, 0.0])
    p.set_external(np.array([1e12, 0.0, 0.0]), np.zeros(3))      # absurd, but finite: it would blow up
    z, zd, t = p.z.copy(), p.zd.copy(), p.t
    with pytest.raises(SimulationError, match="diverged"):
        for _ in range(10):
            p.step(H, np.zeros(3))
    assert np.all(np.isfinite(p.z)) and np.all(np.isfinite(p.zd))
    assert p.t >= t and (p.t > t or (np.array_equal(p.z, z) and np.array_equal(p.zd, zd)))


def _arm_servo_step(h: float, seconds: float = 1.0) -> np.ndarray:
    """The arm under the drives' position loop (the CSP law and gains of salvucci2013's sim section) after
    motor set-point steps of 0.2, -0.2, 0.1 rad, with 3 N, -2 N on the end effector: z and z' every 1 ms."""
    hw = load_hardware("salvucci2013")
    assert isinstance(hw.sim, ArmSimSpec)
    kp, ki, kd = hw.sim.kp, hw.sim.ki, hw.sim.kd
    p = make_plant(hw)
    assert isinstance(p, ArmPlant)
    ref = p.motor_angles() + np.array([0.2, -0.2, 0.1])
    integral = np.zeros(3)
    p.set_external(np.array([3.0, -2.0]), np.zeros(3))
    per_ms = round(1e-3 / h)
    out = []
    for k in range(round(seconds / h)):
        theta, omega = p.shaft_state()
        e = ref - np.array(theta)
        tau = kp * e + ki * integral - kd * np.array(omega)
        integral += e * h
        p.step(h, tau.tolist())
        if (k + 1) % per_ms == 0:
            out.append(np.concatenate([p.z, p.zd]))
    return np.array(out)


def test_the_arm_substep_follows_a_four_times_finer_integration() -> None:
    """ARM_SUBSTEP (0.2 ms, the drives' position loop at 5 kHz) against 0.05 ms steps through a servo
    transient of 0.2 rad peaking at 27 rad/s: positions within 3 mrad (1.5 % of the step), speeds within
    0.3 rad/s (about 1 % of the peak). Semi-implicit Euler is first order: 0.1 ms halves both."""
    fine, coarse = _arm_servo_step(5e-5), _arm_servo_step(ArmPlant.substep)
    dz = np.abs(coarse[:, :5] - fine[:, :5]).max()
    dzd = np.abs(coarse[:, 5:] - fine[:, 5:]).max()
    peak = np.abs(fine[:, 5:]).max()
    print(f"substep {ArmPlant.substep * 1e3:g} ms: |dz| <= {dz * 1e3:.2f} mrad, |dz'| <= {dzd:.3f} rad/s "
          f"(peak {peak:.1f} rad/s)")
    assert ArmPlant.substep == pytest.approx(2e-4)
    assert peak > 20.0                              # a real transient
    assert dz < 3e-3 and dzd < 0.3
