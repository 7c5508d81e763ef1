"""The 1m2b arm composed (``composed_stack --mechanism arm``): simulated drives and arm (can_motor_driver
``hardware:=salvucci2013`` ``simulate:=true`` in lockstep: the plant advances one SYNC per set-point and
waits for it, so the physics do not depend on how busy the machine is; times are the stamps, simulated
time), the estimator ``mechanism:=arm`` and arm_1m2b_controller (one set-point per drive sample), every
topic and parameter service as in the separate graph (tests/test_inputs_qos.py and test_control_stack.py
run the arm's nodes as separate processes).

Physics ([1m2b] eq. 13-28): with the motors at the set-points of an equilibrium, a small end-effector
force F deflects the end effector by K⁻¹ F, K = J⁻ᵀ Kj J⁻¹ the Cartesian stiffness; the co-contraction
scales Kj and leaves the equilibrium where it is (section V). The simulated arm is lightly damped (its
soft SEA mode rings for seconds), so forces are applied along slow smoothsteps and positions averaged.
"""

from __future__ import annotations

import time

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PointStamped, WrenchStamped
from rclpy.publisher import Publisher
from rdja_testing import Graph, Probe, Recorder, sim_time, wait_sim
from scipy.optimize import curve_fit
from sensor_msgs.msg import JointState

from rdja_description.arm.inverse import equilibrium_setpoints
from rdja_description.arm.kinematics import forward_kinematics, jacobian
from rdja_description.arm.stiffness import cartesian_stiffness
from rdja_description.arm.torque import joint_stiffness_1m2b
from rdja_description.params import load_arm
from rdja_msgs_py import qos
from rdja_msgs_py.conversions import point_stamped, stamp_to_seconds, wrench_stamped
from rdja_msgs_py.names import ARM, ARM_JOINTS, BASE_FRAME, DIAGNOSTICS

# Light (a lockstep graph, no wall-clock deadline): make test runs it beside the other system tests.
pytestmark = [pytest.mark.system, pytest.mark.background]

P = load_arm("salvucci2013")
CONTROLLER = "arm_1m2b_controller"
START = np.array([1.0, 1.0])     # the simulated arm starts at theta = (0, 90 deg), at rest
F_SOFT = 0.5                     # N, the probing force along x at 5 N co-contraction (22 mm)
F_STIFF = 2.0                    # N, the same at 60 N (21 mm)


def end_effector(truth: Recorder, seconds: float) -> np.ndarray:
    """Mean end-effector position (m) over the next ``seconds`` of simulated time."""
    t0 = sim_time(truth)
    t1 = wait_sim(truth, seconds)
    xy = []
    for m in truth.messages:
        if t0 < stamp_to_seconds(m.header.stamp) <= t1:
            names = list(m.name)
            xy.append(forward_kinematics(P, [m.position[names.index(j)] for j in ARM_JOINTS]))
    assert len(xy) >= 20, f"only {len(xy)} ground-truth samples in {seconds} s"
    return np.mean(xy, axis=0)


def ramp_force(truth: Recorder, probe: Probe, pub: Publisher, start: float, end: float, seconds: float) -> None:
    """Force along x from ``start`` to ``end`` N along a smoothstep over ``seconds`` of simulated time."""
    t0 = sim_time(truth)
    while True:
        u = min(1.0, (sim_time(truth) - t0) / seconds)
        f = start + (end - start) * u * u * (3.0 - 2.0 * u)
        pub.publish(wrench_stamped(probe.now(), BASE_FRAME, force=(f, 0.0, 0.0)))
        if u >= 1.0:
            return
        time.sleep(0.01)


def _ringing(t: np.ndarray, c: float, s1: float, w1: float, a1: float, b1: float, s2: float, w2: float,
             a2: float, b2: float) -> np.ndarray:
    return (c + np.exp(-s1 * t) * (a1 * np.cos(w1 * t) + b1 * np.sin(w1 * t))
            + np.exp(-s2 * t) * (a2 * np.cos(w2 * t) + b2 * np.sin(w2 * t)))


def rest_position(truth: Recorder, t0: float, t1: float) -> np.ndarray:
    """Where the end effector comes to rest: per axis, the offset of two decaying oscillations fitted to its
    path between t0 and t1 (s, simulated time)."""
    t, xy = [], []
    for m in truth.messages:
        ts = stamp_to_seconds(m.header.stamp)
        if t0 <= ts <= t1:
            names = list(m.name)
            t.append(ts - t0)
            xy.append(forward_kinematics(P, [m.position[names.index(j)] for j in ARM_JOINTS]))
    tt, path = np.array(t), np.array(xy)
    rest = []
    for axis in (0, 1):
        y = path[:, axis]
        a0 = float(y[0] - y.mean())
        low = [-np.inf, 0.0, 0.5, -1.0, -1.0, 0.0, 0.5, -1.0, -1.0]     # decaying, 0.5...30 rad/s, < 1 m
        high = [np.inf, 10.0, 30.0, 1.0, 1.0, 10.0, 30.0, 1.0, 1.0]
        popt, _ = curve_fit(_ringing, tt, y, p0=(float(y.mean()), 0.4, 3.0, a0 / 2, 0.0, 1.0, 9.0, a0 / 2, 0.0),
                            bounds=(low, high), maxfev=50000)
        rest.append(popt[0])
    return np.array(rest)


def left_at(truth: Recorder, t0: float, origin: np.ndarray, distance: float) -> float | None:
    """The first ground-truth stamp after t0 (s, simulated time) with the end effector more than ``distance``
    m from ``origin`` (None: not yet)."""
    for m in truth.messages:
        ts = stamp_to_seconds(m.header.stamp)
        if ts > t0:
            names = list(m.name)
            xy = forward_kinematics(P, [m.position[names.index(j)] for j in ARM_JOINTS])
            if np.linalg.norm(xy - origin) > distance:
                return ts
    return None


def compliance(xy: np.ndarray, f_cc: float) -> np.ndarray:
    """K⁻¹ (m/N) of the 1m2b arm at the equilibrium xy with co-contraction f_cc (eq. 22-28)."""
    theta, motors = equilibrium_setpoints(P, xy, f_cc)
    K = cartesian_stiffness(joint_stiffness_1m2b(P, theta, motors), jacobian(P, theta))
    return np.linalg.inv(K)


def test_equilibrium_and_stiffness_are_set_independently(graph: Graph, probe: Probe) -> None:
    truth = probe.subscribe(JointState, ARM.sim_ground_truth)
    wrench = probe.subscribe(WrenchStamped, ARM.end_effector_wrench)
    diag = probe.subscribe(DiagnosticArray, DIAGNOSTICS)
    # Lockstep at most real time: the test's inputs (the forces, the co-contraction, the equilibrium) come on
    # the wall clock and its windows are read in simulated time. Uncapped, on a quiet host the plant ran
    # several times faster than the test's process, the equilibrium acted a varying time after t_goal, and
    # the fitted rest missed the goal by 2.7-54 mm in 5 runs of 9 (0.25-0.26 mm in 5 of 5 capped).
    graph.start("rdja_control", "composed_stack", args=["--mechanism", "arm"],
                params={"can_motor_driver:simulate": True, "can_motor_driver:lockstep": True,
                        "can_motor_driver:lockstep_wait": 2.0, "can_motor_driver:lockstep_rate": 1.0})
    commands = probe.subscribe(JointState, ARM.actuator_commands)
    probe.wait_for(lambda: len(commands) > 100 and len(truth) > 100 and len(wrench) > 100, 40.0,
                   "the arm graph running", graph)
    force = probe.publisher(WrenchStamped, ARM.sim_external_wrench, qos.COMMAND_INPUT)
    target = probe.publisher(PointStamped, ARM.equilibrium, qos.COMMAND_INPUT)
    probe.wait_matched(force, 20.0, graph)
    probe.wait_matched(target, 20.0, graph)

    # Held where it started, until an equilibrium arrives.
    x0 = end_effector(truth, 0.3)
    assert np.linalg.norm(x0 - START) < 2e-3

    # Stiffness at 5 N co-contraction: the deflection under F is K⁻¹ F (eq. 28).
    F = np.array([F_SOFT, 0.0])
    ramp_force(truth, probe, force, 0.0, F_SOFT, 1.0)
    t_window = wait_sim(truth, 0.3)
    x_soft = end_effector(truth, 1.0)
    predicted_soft = compliance(START, 5.0) @ F
    assert np.linalg.norm((x_soft - x0) - predicted_soft) < 0.1 * np.linalg.norm(predicted_soft), (
        f"deflection {x_soft - x0} m, model {predicted_soft} m")
    # The estimator's end-effector force J⁻ᵀ T balances the applied force in statics.
    f_est = np.mean([[m.wrench.force.x, m.wrench.force.y] for m in wrench.messages
                     if stamp_to_seconds(m.header.stamp) > t_window], axis=0)
    assert np.linalg.norm(f_est + F) < 0.1 * F_SOFT, f"estimated end-effector force {f_est} N for {F} N applied"
    ramp_force(truth, probe, force, F_SOFT, 0.0, 1.0)

    # A stiffer co-contraction: the equilibrium stays, the deflection shrinks as K⁻¹ F predicts.
    assert probe.set_parameters(CONTROLLER, {"co_contraction": 60.0})[0].successful
    wait_sim(truth, 1.0)                 # the flexor and extensor pre-tension the pair (rate limited)
    x0_stiff = end_effector(truth, 1.0)
    assert np.linalg.norm(x0_stiff - x0) < 2e-3, f"the equilibrium moved by {x0_stiff - x0} m"
    F = np.array([F_STIFF, 0.0])
    ramp_force(truth, probe, force, 0.0, F_STIFF, 1.0)
    wait_sim(truth, 0.3)
    x_stiff = end_effector(truth, 1.0)
    predicted_stiff = compliance(START, 60.0) @ F
    assert np.linalg.norm((x_stiff - x0_stiff) - predicted_stiff) < 0.1 * np.linalg.norm(predicted_stiff), (
        f"deflection {x_stiff - x0_stiff} m, model {predicted_stiff} m")
    # The stiffness itself, F / deflection along x: 22 N/m at 5 N, 96 N/m at 60 N.
    k_soft, k_stiff = F_SOFT / (x_soft - x0)[0], F_STIFF / (x_stiff - x0_stiff)[0]
    assert k_stiff > 3.0 * k_soft
    ramp_force(truth, probe, force, F_STIFF, 0.0, 0.5)

    # The controller's prediction for 60 N: |FSmin| = min(r1 tau_max / r_m, r2 (tau_max / r_m - f_cc)) / L
    # = min(10, 4) N (Appendix A with the pair's torque left at this co-contraction), and K of eq. 28.
    def predicted(key: str) -> str | None:
        for m in reversed(diag.messages):
            for st in m.status:
                values = {kv.key: kv.value for kv in st.values}
                if st.name.startswith(CONTROLLER) and values.get("co_contraction_N") == "60" and key in values:
                    return values[key]
        return None
    probe.wait_for(lambda: predicted("fsmin_N") is not None, 5.0, "the 60 N prediction in the diagnostics", graph)
    assert float(predicted("fsmin_N") or "nan") == pytest.approx(4.0, rel=1e-6)
    K_diag = np.array([float(x) for x in (predicted("cartesian_stiffness_N_m") or "").strip("[]").split(",")])
    # (the target is the pose measured at start-up, within an encoder count of START)
    np.testing.assert_allclose(K_diag.reshape(2, 2), np.linalg.inv(compliance(START, 60.0)), rtol=1e-3, atol=0.05)

    # Refused: out of reach and out of range; the last valid values stay.
    held = list(commands.last().position)      # the set-points of the equilibrium held at 60 N
    n_held = len(commands)
    target.publish(point_stamped(probe.now(), BASE_FRAME, (3.0, 0.0, 0.0)))
    for bad in (4.0, 120.0, float("nan")):
        result = probe.set_parameters(CONTROLLER, {"co_contraction": bad})[0]
        assert not result.successful and result.reason
    assert probe.get_parameters(CONTROLLER, ["co_contraction"])["co_contraction"] == 60.0

    def refused() -> bool:
        return any(s.name.startswith(CONTROLLER) and "refused" in s.message for m in diag.messages for s in m.status)
    probe.wait_for(refused, 5.0, "the unreachable target refused in the diagnostics", graph)
    # Within the README's theta2 margin (1 deg) of the stretched-out singularity: theta2 = 0.36 deg.
    target.publish(point_stamped(probe.now(), BASE_FRAME, (1.99999, 0.0, 0.0)))

    def near_singular_refused() -> bool:
        return any(s.name.startswith(CONTROLLER) and "refused" in s.message and "singularity margin 1 deg" in s.message
                   for m in diag.messages for s in m.status)
    probe.wait_for(near_singular_refused, 5.0, "the near-singular target refused in the diagnostics", graph)
    x_kept = end_effector(truth, 0.3)
    after = [list(m.position) for m in commands.messages[n_held:]]
    assert len(after) > 100 and all(p == held for p in after), (
        f"the refused targets changed the set-points: {held} -> {next(p for p in after if p != held)}")
    # The arm stayed: the force just removed leaves it ringing by a few mm (modes near 3 and 9 rad/s, 2.2 mm
    # once on a loaded host); a target acted on moves it by centimetres within 0.3 s (2 rad/s per motor).
    assert np.linalg.norm(x_kept - START) < 5e-3, f"the refused target moved the arm to {x_kept}"

    # Moving the equilibrium moves the end effector there. The arm rings about its new rest for seconds
    # (modes near 3 and 9 rad/s, lightly damped), so where it comes to rest is fitted from 2.5 s of it.
    # Back at 5 N, where its slow mode is the SEA's alone and the fit well conditioned.
    goal = np.array([1.1, 1.0])
    assert probe.set_parameters(CONTROLLER, {"co_contraction": 5.0})[0].successful
    target.publish(point_stamped(probe.now(), BASE_FRAME, (goal[0], goal[1], 0.0)))
    t_sent = sim_time(truth)
    # The window starts from the move itself, not from the publish: the equilibrium reaches the controller some
    # wall-clock time later, in which the lockstep arm's time goes on (longer on a loaded host).
    probe.wait_for(lambda: left_at(truth, t_sent, x_kept, 0.01) is not None, 20.0,
                   "the end effector on its way to the goal", graph)
    t_goal = left_at(truth, t_sent, x_kept, 0.01) or t_sent
    print(f"the end effector left the pose {t_goal - t_sent:.3f} s of the arm's time after the goal was sent")
    t_end = wait_sim(truth, t_goal + 3.0 - sim_time(truth))
    xy = rest_position(truth, t_goal + 0.5, t_end)
    assert np.linalg.norm(xy - goal) < 2e-3, f"end effector comes to rest at {xy}, not within 2 mm of {goal}"
    print(f"deflection under {F_SOFT} N at 5 N co-contraction {x_soft - x0} m (model {predicted_soft}), under "
          f"{F_STIFF} N at 60 N {x_stiff - x0_stiff} m (model {predicted_stiff}): Kxx {k_soft:.1f} and "
          f"{k_stiff:.1f} N/m; equilibrium moved by {np.linalg.norm(x0_stiff - x0) * 1e3:.2f} mm "
          f"with the co-contraction; comes to rest {np.linalg.norm(xy - goal) * 1e3:.2f} mm from {goal}")
