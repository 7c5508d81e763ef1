"""The 1m2b arm's URDF limits hold its links, composed (``composed_stack --mechanism arm`` with the simulated
drives and arm, as tests/test_control_arm.py starts it) in wall clock, as a user runs it; times are the
samples' stamps.

The links hang on springs: a moving equilibrium drags them after it and they swing past it when it stops.
The controller refuses equilibria whose swing (the overshoot margin of rdja_description.arm.overshoot,
eq. 4) could leave the URDF range; a target it takes swings within the margin it states; a push that folds
the arm past a limit is stopped, held by the motors through the springs (the link hold), ends on the
mechanical end stop and is reported; ``~/recover`` then brings the arm back to its equilibrium. What a
loaded host changes (a late SYNC, a watchdog stop) is not what these assert: the physics and the reports.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PointStamped, WrenchStamped
from rdja_testing import Graph, NodeProcess, Probe, Recorder, sim_time, wait_sim
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from rdja_description.arm.kinematics import inverse_kinematics
from rdja_description.arm.urdf import ArmModel
from rdja_description.joint_limits import position_limits
from rdja_description.params import load_arm
from rdja_drivers.hardware import ArmSimSpec, load_hardware
from rdja_msgs_py import qos
from rdja_msgs_py.conversions import point_stamped, stamp_to_seconds, wrench_stamped
from rdja_msgs_py.names import ARM, ARM_JOINTS, BASE_FRAME, DIAGNOSTICS

pytestmark = pytest.mark.system

P = load_arm("salvucci2013")


def _arm_sim() -> ArmSimSpec:
    sim = load_hardware("salvucci2013").sim
    assert isinstance(sim, ArmSimSpec)
    return sim


SIM = _arm_sim()
CONTROLLER = "arm_1m2b_controller"
LOWER, UPPER = (np.array(x) for x in position_limits(P.urdf, ARM_JOINTS))
START = np.array([0.0, math.pi / 2])          # the simulated arm starts at theta = (0, 90 deg), at rest
#: sqrt(M22 / k), s: a link hitting an end stop at v presses it in by v sqrt(M22 / k) at most
#: (undamped, joint 1 held: the stop's damping and joint 1's share only press it in less).
INTO_STOP_PER_SPEED = math.sqrt(float(ArmModel(P.urdf).mass_matrix(START)[1, 1]) / SIM.end_stop_stiffness)
PARAMS = {"can_motor_driver:simulate": True}


def joints(truth: Recorder, t0: float = -math.inf) -> tuple[np.ndarray, np.ndarray]:
    """The stamps (n,) s and the joint angles (n, 2) rad of the ground truth since t0."""
    t, th = [], []
    for m in truth.messages:
        ts = stamp_to_seconds(m.header.stamp)
        if ts > t0:
            names = list(m.name)
            t.append(ts)
            th.append([m.position[names.index(j)] for j in ARM_JOINTS])
    return np.array(t), np.array(th).reshape(-1, 2)


def controller_values(diag: Recorder) -> dict[str, str]:
    """The key/values of the controller's latest status on /diagnostics."""
    for m in reversed(diag.messages):
        for st in m.status:
            if st.name.startswith(CONTROLLER):
                return {kv.key: kv.value for kv in st.values} | {"message": st.message}
    return {}


def vector(text: str) -> np.ndarray:
    return np.array([float(x) for x in text.strip("[]").split(",")])


def start_arm(graph: Graph, probe: Probe) -> tuple[NodeProcess, Recorder, Recorder]:
    truth = probe.subscribe(JointState, ARM.sim_ground_truth)
    diag = probe.subscribe(DiagnosticArray, DIAGNOSTICS)
    stack = graph.start("rdja_control", "composed_stack", args=["--mechanism", "arm"], params=PARAMS)
    commands = probe.subscribe(JointState, ARM.actuator_commands)
    probe.wait_for(lambda: len(commands) > 100 and len(truth) > 100 and bool(controller_values(diag)), 60.0,
                   "the arm graph running", graph)
    return stack, truth, diag


def test_targets_near_the_fold_are_refused_and_a_far_one_swings_within_its_stated_margin(graph: Graph,
                                                                                         probe: Probe) -> None:
    """(0.3, 0), (0.1, 0), (0.02, 0) m, 17, 6 and 1 deg from the fold, from (0, 90 deg) at 5 N and 2 rad/s:
    each refused with the joint, the angle and the margin (taken, they swing joint 2 to 3.45-3.80 rad
    against its 3.1416 limit), the arm never moves, no limit stop, no end stop; (0.6, 0) m is refused at
    2 rad/s (3.93 rad) and taken at 0.5 rad/s, where it swings within the margin the controller states."""
    stack, truth, diag = start_arm(graph, probe)
    target = probe.publisher(PointStamped, ARM.equilibrium, qos.COMMAND_INPUT)
    probe.wait_matched(target, 20.0, graph)
    t_start = sim_time(truth)
    for k, xy in enumerate(((0.3, 0.0), (0.1, 0.0), (0.02, 0.0), (0.6, 0.0)), start=1):
        target.publish(point_stamped(probe.now(), BASE_FRAME, (xy[0], xy[1], 0.0)))
        def refused(k: int = k) -> bool:
            return int(controller_values(diag).get("refused_targets", "0")) >= k
        probe.wait_for(refused, 20.0, f"{xy} refused", graph, lambda: controller_values(diag))
        assert "joint2 may swing" in stack.output() and "overshoot margin" in stack.output()
    wait_sim(truth, 0.5)
    _, th = joints(truth, t_start)
    assert np.max(np.abs(th - START)) < 2e-3, f"a refused target moved the arm: {np.abs(th - START).max(axis=0)}"
    assert "fault stop: limit" not in stack.output() and "end stop" not in stack.output()

    assert probe.set_parameters(CONTROLLER, {"max_motor_speed": 0.5})[0].successful
    goal = inverse_kinematics(P, (0.6, 0.0))
    target.publish(point_stamped(probe.now(), BASE_FRAME, (0.6, 0.0, 0.0)))
    t_goal = sim_time(truth)

    def stated() -> bool:
        v = controller_values(diag)
        return "overshoot_margin_rad" in v and np.allclose(vector(v.get("theta_target_rad", "[0, 0]")), goal)
    probe.wait_for(stated, 20.0, "the (0.6, 0) m target taken, with its margin", graph, lambda: controller_values(diag))
    values = controller_values(diag)
    margin, high = vector(values["overshoot_margin_rad"]), vector(values["reach_high_rad"])
    assert high[1] < UPPER[1]
    wait_sim(truth, 2.6 + 4.0, graph)              # the ramp (1.27 rad at 0.5 rad/s), then its swing
    _, th = joints(truth, t_goal)
    swing = np.maximum(th.max(axis=0) - np.maximum(START, goal), np.minimum(START, goal) - th.min(axis=0))
    print(f"(0.6, 0) m at 0.5 rad/s: swing {swing.round(3)} rad, stated margin {margin.round(3)} rad, joint 2 "
          f"peaks at {th[:, 1].max():.3f} rad")
    assert np.all(swing <= margin), f"swing {swing} rad beyond the stated margin {margin} rad"
    assert th[:, 1].max() < UPPER[1] and swing[1] > 0.1 * margin[1]
    assert "fault stop: limit" not in stack.output() and "end stop" not in stack.output()


def test_a_push_past_the_limit_ends_on_the_end_stop_reported_and_recover_brings_the_arm_back(graph: Graph,
                                                                                              probe: Probe) -> None:
    """20 N at the end effector, 150 deg (folding joint 2 out through 0), at 5 N co-contraction: with the
    motors held and no end stop the arm goes to -0.54 rad (limit 0). Here the limit stop fires and the
    motors hold the links through the springs, but the push is stronger than the motors: joint 2's fold
    ends on its end stop 0.05 rad beyond the limit (pressed in by no more than its impact stores), which the
    driver reports naming the joint and the angle; released, the hold pulls the arm back into its range;
    after ~/recover the controller takes it back to its equilibrium (0, 90 deg)."""
    stack, truth, _ = start_arm(graph, probe)
    force = probe.publisher(WrenchStamped, ARM.sim_external_wrench, qos.COMMAND_INPUT)
    probe.wait_matched(force, 20.0, graph)
    push = 20.0 * np.array([math.cos(math.radians(150.0)), math.sin(math.radians(150.0))])
    t_push = sim_time(truth)
    force.publish(wrench_stamped(probe.now(), BASE_FRAME, force=(float(push[0]), float(push[1]), 0.0)))
    wait_sim(truth, 3.0, graph)
    t, th = joints(truth, t_push)
    log = stack.output()
    hits = [line for line in log.splitlines() if "joint2 hit its end stop at" in line]
    speed = max([abs(float(h.split("moving at ")[1].split()[0])) for h in hits] or [0.0])
    stop = LOWER[1] - SIM.end_stop_margin
    assert th[:, 1].min() >= stop - speed * INTO_STOP_PER_SPEED, (
        f"joint 2 at {th[:, 1].min():.4f} rad, its end stop at {stop} rad, hit at {speed} rad/s")
    assert hits and all("ERROR" in h and "at -0.05" in h for h in hits), hits
    assert "fault stop: " in log and "the motors hold the links at theta" in log     # (a limit; or the
    # watchdog, should a loaded host stall the loop first: the same hold)

    t_release = sim_time(truth)
    force.publish(wrench_stamped(probe.now(), BASE_FRAME, force=(0.0, 0.0, 0.0)))
    wait_sim(truth, 3.0, graph)
    t, th = joints(truth, t_release)
    assert np.all(th[t > t_release + 1.5] >= LOWER) and np.all(th[t > t_release + 1.5] <= UPPER), (
        f"the released arm outside its range: {th[-1]}")
    assert "joint2 left its end stop: deepest" in stack.output()

    t_recover = sim_time(truth)

    def home() -> bool:
        return bool(np.max(np.abs(joints(truth, sim_time(truth) - 0.2)[1] - START)) < 0.02)

    def driver_stops() -> list[str]:       # the driver's own lines (the controller's quote them in parentheses)
        return [line.split("]: fault stop: ")[1] for line in stack.output().splitlines() if "]: fault stop: " in line]

    def back_or_stopped(stops: int) -> Callable[[], bool]:
        return lambda: home() or len(driver_stops()) > stops

    for _ in range(3):      # a host that stalls the loop on the way back stops it (the watchdog): recover again
        stops = len(driver_stops())
        reply = probe.call(Trigger, "/can_motor_driver/recover", Trigger.Request(), timeout=30.0)
        assert reply.success, reply.message
        probe.wait_for(back_or_stopped(stops), 120.0, "the arm back at (0, 90 deg)",
                       graph, lambda: joints(truth)[1][-1])
        if len(driver_stops()) == stops:
            break
        cause = driver_stops()[-1]
        assert cause.startswith("timing watchdog"), f"stopped on the way back: {cause}"
        print(f"the host stalled the loop on the way back ({cause}): ~/recover again")
    else:
        raise AssertionError("the host stopped the way back three times")
    t, th = joints(truth, t_recover)
    assert np.all(th >= LOWER) and np.all(th <= UPPER), "the move back left the range"
    print(f"push: joint 2 down to {joints(truth, t_push)[1][:, 1].min():.4f} rad (stop {stop} rad); back at "
          f"{th[-1].round(4)} rad {t[-1] - t_recover:.1f} s after ~/recover")
