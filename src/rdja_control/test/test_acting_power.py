"""The motor power limit (eq. 47) over the SYNC period a command acts in (rdja_control.rdja.acting_power in
CommandLimits and ImpedanceStep), against the exact motion of eq. 40-41 under the commands (ZOH substeps).

nagai2011: P_max = 50 W per motor, tau_m,max = 0.692 N m (41.52 N m on actuator 1, N1 = 60): 50 W at full
torque is 72 rad/s of motor speed, and full torque moves motor 1's speed by about 460 rad/s in a 1 ms period.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt
import pytest

from rdja_control.rdja.acting_power import ActingPower
from rdja_control.rdja.command_limits import CommandLimits
from rdja_control.rdja.controller_step import Command, ImpedanceStep, Reference
from rdja_control.rdja.estimator_step import JointEstimate
from rdja_control.rdja.prediction import StatePredictor
from rdja_control.rdja.ramp import GainTargets
from rdja_description.params import load_rdja
from rdja_description.rdja.dynamics import discretize, state_space
from rdja_description.rdja.model import RdjaModel

MODEL = RdjaModel.from_params(load_rdja("nagai2011"))
T = 1e-3
P_MAX = 50.0
N1 = 60.0
Vec = npt.NDArray[np.float64]


def acting_peak_power(x0: Vec, inflight: Vec, command: Vec, tau_E: float = 0.0, n: int = 100) -> Vec:
    """The largest motoring power of each motor (W) while ``command`` acts: the exact ZOH of eq. 40-41 from
    the sampled state x0 = [q_A1, q_A2e, q_A1', q_A2'] over one period under ``inflight``, then one under
    ``command`` (actuator-side torques, N m), looked at every 1/n of the period."""
    Phi, Gamma = discretize(*state_space(MODEL), T / n)
    x = np.array(x0, dtype=float)
    for _ in range(n):
        x = Phi @ x + Gamma @ np.array([*inflight, tau_E])
    peak = np.maximum(command * x[2:], 0.0)
    for _ in range(n):
        x = Phi @ x + Gamma @ np.array([*command, tau_E])
        peak = np.maximum(peak, command * x[2:])
    return peak


def estimate(ns: int, q_A1_dot: float, q: float = 0.0) -> JointEstimate:
    """Actuator 1 at q_A1' (rad/s) at output angle q (rad), the spring relaxed and at rest, no load."""
    q1_dot = MODEL.J1 * q_A1_dot
    return JointEstimate(stamp_ns=ns, q=q, q1=q, q2=0.0, q_A2e=0.0, q_dot=q1_dot, q1_dot=q1_dot, q2_dot=0.0,
                         q_A2_dot=0.0, tau_E=0.0, tau_1=0.0, tau_2=0.0, tau_A2k=0.0)


def step(e: JointEstimate, inflight: Vec) -> Command:
    """The impedance step's command (Kd = 50 N m/rad, delay compensation) for one estimate with the reference
    1.5 rad ahead of the output and ``inflight`` (N m) held by the drives meanwhile."""
    st = ImpedanceStep(MODEL, GainTargets(50.0, 0.7, 0.7), predictor=StatePredictor(MODEL, T, 1.5))
    st.set_reference(Reference(e.q + 1.5))
    cmd = st.step(e, inflight=inflight)
    assert isinstance(cmd, Command), cmd
    return cmd


def test_a_reversal_under_full_braking_gets_no_full_motoring_torque() -> None:
    """Motor 1 at +98 rad/s with -0.692 N m in flight (braking at the torque limit) and the law asking for
    the opposite torque (the reference 1.5 rad ahead): predicted 1.5 periods ahead under the braking
    command the motor has reversed, so a clip at that speed counted +0.692 N m as braking and sent it:
    0.692 x 98 = 67.8 W at the sample it answers, beyond 50 W (the wall-clock sweep's power_1 figure).
    Judged over the period it acts in, the command is cut to 50 W at the sample's speed, and the motion it
    makes stays within 50 W while it acts."""
    v_k = 98.0 / N1                                          # actuator side, rad/s
    inflight = np.array([-MODEL.tau_A_max[0], 0.0])
    cmd = step(estimate(1_000_000, v_k), inflight)
    assert isinstance(cmd, Command) and "torque/power" in cmd.hit
    assert cmd.tau_Am[0] > 0.0                                # still pulling towards the reference
    assert cmd.tau_Am[0] * v_k <= P_MAX * (1 + 1e-9), f"{cmd.tau_Am[0] * v_k:.1f} W at the sample's speed"
    peak = acting_peak_power(np.array([0.0, 0.0, v_k, 0.0]), inflight, cmd.tau_Am)
    assert np.all(peak <= P_MAX * (1 + 1e-3)), peak


def test_the_speed_grows_during_the_period_the_torque_acts() -> None:
    """Motor 1 at 60 rad/s, nothing in flight, the law asking for more than the torque limit: 0.692 N m is
    50 W at 72 rad/s, so a clip at the sample's (or the predicted) speed passed it, but under it the motor
    ends its period near 445 rad/s, 308 W. Judged at the end of the period with its own acceleration, the
    command keeps the power within 50 W while it acts."""
    v_k = 60.0 / N1
    cmd = step(estimate(1_000_000, v_k), np.zeros(2))
    assert isinstance(cmd, Command) and cmd.tau_Am[0] > 0.0
    unlimited = acting_peak_power(np.array([0.0, 0.0, v_k, 0.0]), np.zeros(2), np.array([MODEL.tau_A_max[0], 0.0]))
    assert unlimited[0] > 300.0
    peak = acting_peak_power(np.array([0.0, 0.0, v_k, 0.0]), np.zeros(2), cmd.tau_Am)
    assert np.all(peak <= P_MAX * (1 + 1e-3)), peak


def test_from_rest_the_torque_is_the_one_that_ends_its_period_at_50_W() -> None:
    """At rest, unloaded, full torque would end the period at 461 rad/s and 319 W: the bound is the root of
    tau (g tau) = P_max, sqrt(P_max / g) = 0.27 N m of motor torque, and its period ends at 50 W."""
    limits = CommandLimits(MODEL, period=T)
    tau1, tau2, hit = limits.apply(MODEL.tau_A_max[0], 0.0, 0.0, 0.0, 0.0, (0.0, 0.0, 0.0, 0.0, 0.0, 0.0))
    assert hit == ("torque/power",) and tau2 == 0.0
    full = acting_peak_power(np.zeros(4), np.zeros(2), np.array([MODEL.tau_A_max[0], 0.0]))
    assert full[0] > 300.0
    assert 0.2 < tau1 / N1 < 0.35
    peak = acting_peak_power(np.zeros(4), np.zeros(2), np.array([tau1, tau2]))
    assert peak[0] == pytest.approx(P_MAX, rel=2e-3)


def test_a_held_load_and_braking_at_speed_pass_unchanged() -> None:
    """50 N m on the output held at rest (motor 1 at 16.67 N m, 0.278 N m of motor torque, above the 0.27 N m
    of the unloaded start: the load's acceleration is counted), and -0.692 N m braking motor 1 at
    1000 rad/s (still 540 rad/s the same way at the end of its period): neither is cut."""
    limits = CommandLimits(MODEL, period=T)
    tau_E = 50.0
    q_A2e = MODEL.J2 * tau_E / MODEL.K_r                      # the springs take actuator 2's share
    hold = (-MODEL.J1 * tau_E, MODEL.K_r * q_A2e - MODEL.J2 * tau_E)
    tau1, tau2, hit = limits.apply(*hold, 0.0, 0.0, q_A2e, (q_A2e, 0.0, 0.0, *hold, tau_E))
    assert hit == () and (tau1, tau2) == pytest.approx(hold)
    v = 1000.0 / N1
    brake = -MODEL.tau_A_max[0]
    tau1, _, hit = limits.apply(brake, 0.0, v, 0.0, 0.0, (0.0, v, 0.0, brake, 0.0, 0.0))
    assert hit == () and tau1 == brake
    # ... while braking at full torque from 98 rad/s reverses the motor within the period: cut
    v = 98.0 / N1
    tau1, _, hit = limits.apply(brake, 0.0, v, 0.0, 0.0, (0.0, v, 0.0, 0.0, 0.0, 0.0))
    assert hit == ("torque/power",) and brake < tau1 < 0.0
    assert np.all(acting_peak_power(np.array([0.0, 0.0, v, 0.0]), np.zeros(2), np.array([tau1, 0.0]))
                  <= P_MAX * (1 + 1e-3))


def test_speeds_are_the_exact_motion_and_bad_input_is_refused() -> None:
    ap = ActingPower(MODEL, T)
    x0 = np.array([0.0, 0.01, 2.0, -1.0])
    u, tau, tau_E = np.array([3.0, -2.0]), np.array([-5.0, 4.0]), 7.0
    Phi, Gamma = discretize(*state_space(MODEL), T)
    x1 = Phi @ x0 + Gamma @ np.array([*u, tau_E])
    x2 = Phi @ x1 + Gamma @ np.array([*tau, tau_E])
    (q_A2e, w1, w2), _ = ap.speeds(0.01, 2.0, -1.0, 3.0, -2.0, tau_E)
    assert (q_A2e, w1, w2) == pytest.approx(x1[1:], rel=1e-12)
    assert ap.end_speeds(0.01, 2.0, -1.0, 3.0, -2.0, tau_E, -5.0, 4.0) == pytest.approx(x2[2:], rel=1e-12)
    with pytest.raises(ValueError):
        ActingPower(MODEL, 0.0)
    with pytest.raises(ValueError):
        CommandLimits(MODEL, period=T).apply(1.0, 1.0, 0.0, 0.0, 0.0, (0.0, math.nan, 0.0, 0.0, 0.0, 0.0))
