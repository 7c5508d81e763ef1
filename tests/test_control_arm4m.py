"""The 4m arm's graph (``--mechanism arm4m``: can_motor_driver ``hardware:=salvucci2013_4m``, four simulated
CSP drives on a 2 ms SYNC, the estimator ``mechanism:=arm4m``, ``arm_4m_controller``) composed and as separate
processes: it starts, takes an equilibrium and a co-contraction change, and holds an equilibrium load.

Physics ([1m2b] eq. 1-12, 28): a small end-effector force F deflects the end effector by K⁻¹ F; the co-contraction
scales each pair's joint stiffness and leaves the equilibrium where it is (section V); under the equilibrium
load F the controller's set-points give the springs the joint torques -Jᵀ F at the pose (each pair's slacker
spring at the co-contraction force), so the same force on the plant leaves the end effector where it was.
The controller damps the arm through its equilibrium (``damping_time``), so it comes to rest within seconds.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest
from geometry_msgs.msg import PointStamped, WrenchStamped
from rclpy.publisher import Publisher
from rdja_testing import Graph, Probe, Recorder, executable, sim_time, wait_sim
from sensor_msgs.msg import JointState

from rdja_control.arm.analysis import equilibrium_stiffness
from rdja_description.arm.kinematics import forward_kinematics, inverse_kinematics
from rdja_description.params import load_arm
from rdja_msgs_py import qos
from rdja_msgs_py.conversions import point_stamped, stamp_from_ns, stamp_to_seconds, wrench_stamped
from rdja_msgs_py.names import ARM4M, ARM4M_ACTUATORS, ARM_JOINTS, BASE_FRAME

# Light (lockstep graphs, no wall-clock deadline): make test runs it beside the other system tests.
pytestmark = [pytest.mark.system, pytest.mark.background]

P = load_arm("salvucci2013_4m")
CONTROLLER = "arm_4m_controller"
START = np.array([1.0, 1.0])            # the simulated arm starts at theta = (0, 90 deg), at rest


def end_effector(truth: Recorder, seconds: float) -> np.ndarray:
    """Mean end-effector position (m) over the next ``seconds`` of simulated time (the plant's true joints)."""
    t0 = sim_time(truth)
    t1 = wait_sim(truth, seconds)
    xy = [forward_kinematics(P, [m.position[list(m.name).index(j)] for j in ARM_JOINTS]) for m in truth.messages
          if t0 < stamp_to_seconds(m.header.stamp) <= t1]
    assert len(xy) >= 20, f"only {len(xy)} ground-truth samples in {seconds} s"
    return np.mean(xy, axis=0)


def ramp(truth: Recorder, probe: Probe, pubs: list[Publisher], force: np.ndarray, seconds: float) -> None:
    """The force ``force`` (N) along a smoothstep over ``seconds`` of simulated time on every publisher, stamped
    ahead of the arm's time by 0.1 s (the plant and, on the equilibrium load, the controller act from the stamp)."""
    t0 = sim_time(truth)
    while True:
        now = sim_time(truth)
        u = min(1.0, (now - t0) / seconds)
        f = force * u * u * (3.0 - 2.0 * u)
        msg = wrench_stamped(stamp_from_ns(round((now + 0.1) * 1e9)), BASE_FRAME, force=(float(f[0]), float(f[1]), 0.0))
        for pub in pubs:
            pub.publish(msg)
        if u >= 1.0:
            return
        time.sleep(0.01)


def _exercise(probe: Probe, graph: Graph, truth: Recorder) -> str:
    """The checks both graphs pass; a line of figures."""
    commands = probe.subscribe(JointState, ARM4M.actuator_commands)
    probe.wait_for(lambda: len(commands) > 100 and len(truth) > 100, 60.0, "the 4m arm graph running", graph)
    assert list(commands.last().name) == list(ARM4M_ACTUATORS) and len(commands.last().position) == 4
    assert probe.get_parameters(CONTROLLER, ["co_contraction"]) == {"co_contraction": 5.0}
    force = probe.publisher(WrenchStamped, ARM4M.sim_external_wrench, qos.SCHEDULED_INPUT)
    load = probe.publisher(WrenchStamped, ARM4M.equilibrium_load, qos.SCHEDULED_INPUT)
    target = probe.publisher(PointStamped, ARM4M.equilibrium, qos.COMMAND_INPUT)
    for pub in (force, load, target):
        probe.wait_matched(pub, 20.0, graph)
    x0 = end_effector(truth, 0.3)
    assert np.linalg.norm(x0 - START) < 2e-3                 # held where it started

    # The equilibrium: the end effector goes there and comes to rest (damped through the equilibrium).
    goal = np.array([1.2, 0.8])
    # (stamp 0: now, on the controller's clock, simulated time where it follows /clock)
    target.publish(point_stamped(stamp_from_ns(0), BASE_FRAME, (float(goal[0]), float(goal[1]), 0.0)))
    wait_sim(truth, 3.0)
    rest = end_effector(truth, 0.5)
    assert np.linalg.norm(rest - goal) < 1e-3, f"the end effector rests at {rest}, not within 1 mm of {goal}"

    # The stiffness at 5 N: the deflection under F is K⁻¹ F (eq. 28).
    theta = inverse_kinematics(P, goal)
    F = np.array([0.3, 0.0])

    def deflection(at: np.ndarray, f_cc: float) -> tuple[np.ndarray, np.ndarray]:
        """The deflection from ``at`` under F (m), and eq. 28's at f_cc; the force taken away again."""
        ramp(truth, probe, [force], F, 1.5)
        wait_sim(truth, 1.0)
        moved = end_effector(truth, 0.5) - at
        model = np.linalg.solve(equilibrium_stiffness(P, theta, "4m", f_cc), F)
        assert np.linalg.norm(moved - model) < 0.05 * np.linalg.norm(model), f"{moved} m, model {model} m"
        ramp(truth, probe, [force], np.zeros(2), 1.0)
        return moved, model

    soft, predicted = deflection(rest, 5.0)

    # A stiffer co-contraction keeps the equilibrium (section V) and shrinks the deflection as eq. 28 says.
    assert probe.set_parameters(CONTROLLER, {"co_contraction": 60.0})[0].successful
    wait_sim(truth, 2.0)
    rest60 = end_effector(truth, 0.5)
    assert np.linalg.norm(rest60 - rest) < 1e-3, f"the equilibrium moved by {rest60 - rest} m"
    stiff, predicted60 = deflection(rest60, 60.0)
    for bad in (4.0, 120.0, float("nan")):
        assert not probe.set_parameters(CONTROLLER, {"co_contraction": bad})[0].successful

    # The equilibrium load: 3 N on the plant and as the load, and the end effector stays (it moved by
    # K⁻¹ F = several cm without the load at 5 N).
    assert probe.set_parameters(CONTROLLER, {"co_contraction": 5.0})[0].successful
    wait_sim(truth, 2.0)
    rest5 = end_effector(truth, 0.5)
    L = np.array([0.0, -3.0])
    ramp(truth, probe, [force, load], L, 2.0)
    wait_sim(truth, 1.0)
    held = end_effector(truth, 0.5) - rest5
    unheld = np.linalg.solve(equilibrium_stiffness(P, theta, "4m", 5.0), L)
    assert np.linalg.norm(held) < 2e-3 < 0.05 * np.linalg.norm(unheld), f"moved {held} m under the load"
    ramp(truth, probe, [force, load], np.zeros(2), 1.5)
    return (f"rest {np.linalg.norm(rest - goal) * 1e3:.2f} mm from the goal; deflection {soft} m (model "
            f"{predicted}) at 5 N, {stiff} m (model {predicted60}) at 60 N; equilibrium moved "
            f"{np.linalg.norm(rest60 - rest) * 1e3:.2f} mm; {held * 1e3} mm under the 3 N load "
            f"({np.linalg.norm(unheld) * 1e3:.0f} mm without it)")


def test_the_composed_4m_graph_takes_an_equilibrium_a_stiffness_and_a_load(graph: Graph, probe: Probe) -> None:
    truth = probe.subscribe(JointState, ARM4M.sim_ground_truth)
    graph.start("rdja_control", "composed_stack", args=["--mechanism", "arm4m"],
                params={"can_motor_driver:simulate": True, "can_motor_driver:lockstep": True,
                        "can_motor_driver:lockstep_wait": 2.0, "can_motor_driver:lockstep_rate": 1.0,
                        f"{CONTROLLER}:damping_time": 0.2})
    print(_exercise(probe, graph, truth))


def test_the_separate_4m_stack_takes_an_equilibrium_a_stiffness_and_a_load(graph: Graph, probe: Probe,
                                                                          tmp_path: Path) -> None:
    truth = probe.subscribe(JointState, ARM4M.sim_ground_truth)
    graph.run("stack", [str(executable("rdja_control", "stack")), "--separate", "--mechanism", "arm4m", "--sim",
                        "--lockstep", "--log-dir", str(tmp_path / "logs"),
                        "-p", "can_motor_driver:lockstep_wait:=2.0", "-p", "can_motor_driver:lockstep_rate:=1.0",
                        "-p", f"{CONTROLLER}:damping_time:=0.2"])
    print(_exercise(probe, graph, truth))
