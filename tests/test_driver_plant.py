"""can_motor_driver with simulate:=true as a process: commands reach the simulated plant through real
CAN frames and the physics answers as eq. 40-41 and the arm's servo-driven motors say; lockstep time."""

from __future__ import annotations

import threading
import time
from pathlib import Path

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import WrenchStamped
from rdja_testing import Graph, Probe, Recorder, sim_time, wait_sim
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from rdja_description.arm.inverse import motor_angles_1m2b
from rdja_description.params import load_arm, load_rdja
from rdja_description.rdja.dynamics import discretize, state_space
from rdja_description.rdja.model import RdjaModel
from rdja_drivers.busload import bus_load
from rdja_drivers.canlog import read_frames
from rdja_msgs_py.conversions import (
    joint_state,
    read_joint_state,
    seconds_to_stamp,
    stamp_to_seconds,
    wrench_stamped,
)
from rdja_msgs_py.names import ARM, ARM_ACTUATORS, ARM_JOINTS, CLOCK, DIAGNOSTICS, OUTPUT_FRAME, RDJA, RDJA_ACTUATORS
from rdja_msgs_py.qos import COMMAND_INPUT, SCHEDULED_INPUT

pytestmark = pytest.mark.system

MODEL = RdjaModel.from_params(load_rdja("nagai2011"))
TRUTH_NAMES = ["actuator1", "actuator2", "output", "spring"]


def start_driver(graph: Graph, probe: Probe, pub: object, **params: object) -> None:
    """The simulated driver, started once ``pub`` (the test's publisher to it) has matched it."""
    graph.start("rdja_drivers", "can_motor_driver", params={"simulate": True, **params})
    probe.wait_matched(pub, 30.0, graph)


def eq_40_41_under(truth: Recorder, model: RdjaModel, tau_E: float) -> list[tuple[float, np.ndarray, np.ndarray]]:
    """(dt s, measured q_A' rad/s, eq. 40-41's q_A') of the ground-truth samples 20-60 ms after the first one
    under the external torque ``tau_E`` (N m), the plant propagated exactly from that one under u = [0, 0,
    tau_E] by ``model`` (the drives limp)."""
    samples = [read_joint_state(m, TRUTH_NAMES, require=("position", "velocity", "effort")) for m in truth.messages]
    pushed = [s for s in samples if s.effort is not None and s.effort[2] == tau_E]
    A, B = state_space(model)
    first = pushed[0]
    assert first.position is not None and first.velocity is not None
    x0 = np.array([first.position[0], first.position[1], first.velocity[0], first.velocity[1]])
    out = []
    for s in pushed[1:]:
        dt = s.stamp - first.stamp
        if 0.02 < dt < 0.06 and s.velocity is not None:
            Phi, Gamma = discretize(A, B, dt)
            out.append((dt, s.velocity[:2], (Phi @ x0 + Gamma @ np.array([0.0, 0.0, tau_E]))[2:]))
    return out


def test_torque_command_accelerates_the_joint_by_M_A_inverse(graph: Graph, probe: Probe) -> None:
    """Lockstep, the test answering every state (a controller at the SYNC rate): zero torque until the
    lockstep keeps step with the answers, then the torque for 60 ms of simulated time, then zero."""
    truth = probe.subscribe(JointState, RDJA.sim_ground_truth)
    pub = probe.publisher(JointState, RDJA.actuator_commands)
    # Torques that accelerate actuator 1 at a and leave actuator 2 (the spring) at rest: tau = M_A [a, 0].
    a = 300.0                                             # rad/s^2
    tau = MODEL.M_A @ np.array([a, 0.0])                   # N m, actuator side
    go = threading.Event()
    t_on: list[float] = []                                # simulated s of the first state answered

    def answer(msg: JointState) -> None:
        effort = [0.0, 0.0]
        if go.is_set():
            t = stamp_to_seconds(msg.header.stamp)
            if not t_on:
                t_on.append(t)
            if t < t_on[0] + 0.06:
                effort = tau.tolist()
        pub.publish(joint_state(msg.header.stamp, RDJA_ACTUATORS, effort=effort))

    probe.node.create_subscription(JointState, RDJA.actuator_states, answer, 5)
    start_driver(graph, probe, pub, lockstep=True, lockstep_wait=0.5)
    probe.wait_for(lambda: len(truth) > 200, 20.0, "ground truth", graph)
    assert list(truth.last().name) == TRUTH_NAMES
    go.set()
    probe.wait_for(lambda: bool(t_on), 10.0, "the first state answered", graph)
    wait_sim(truth, 0.3, graph)
    samples = [read_joint_state(m, TRUTH_NAMES, require=("position", "velocity", "effort"))
               for m in truth.messages if stamp_to_seconds(m.header.stamp) >= t_on[0] - 0.2]
    # Samples while the commanded torque acts: within half a 0x6071 unit (0.346 mN m x N), unless cut by
    # the power limit (|tau_A q_A'| <= 50 W, eq. 47) the driver applies as the speed grows.
    unit = np.array([60.0, 24.0]) * 0.346e-3
    applied = [s for s in samples if s.effort is not None and np.all(np.abs(s.effort[:2] - tau) <= 0.51 * unit)]
    assert len(applied) >= 10, f"{len(applied)} samples with the commanded torque applied"
    t = np.array([s.stamp for s in applied])
    v = np.array([s.velocity for s in applied if s.velocity is not None])
    keep = (t > t[0] + 0.003) & (t < t[-1] - 0.003)
    acc1 = np.polyfit(t[keep], v[keep, 0], 1)[0]
    acc2 = np.polyfit(t[keep], v[keep, 1], 1)[0]
    print(f"q_A1'' = {acc1:.2f} rad/s^2 (expected {a}), q_A2'' = {acc2:.3f} rad/s^2 over {len(applied)} samples")
    assert acc1 == pytest.approx(a, rel=0.02)
    assert abs(acc2) < 0.02 * a
    # The output follows q = J q_A (eq. 2) and the spring torque is -K_r q_A2 (eq. 39).
    s = applied[-1]
    assert s.position is not None and s.effort is not None
    assert s.position[2] == pytest.approx(float(MODEL.J @ s.position[:2]), abs=1e-12)
    assert s.effort[3] == pytest.approx(-MODEL.K_r * s.position[1], abs=1e-9)


def test_external_torque_on_the_output_moves_the_joint_as_eq_40_41(graph: Graph, probe: Probe) -> None:
    # Lockstep (with no controller the SYNCs run freely): simulated time, so a stall of the host cannot
    # leave the 20-60 ms window below without ground truth. stop_reaction limp: zero torque until a first
    # command (hold, the default, would hold the joint where it starts).
    truth = probe.subscribe(JointState, RDJA.sim_ground_truth)
    pub = probe.publisher(WrenchStamped, RDJA.sim_external_wrench, COMMAND_INPUT)
    start_driver(graph, probe, pub, lockstep=True, stop_reaction="limp")
    probe.wait_for(lambda: len(truth) > 200, 20.0, "ground truth", graph)
    tau_E = 2.0                                            # N m about the output joint
    pub.publish(wrench_stamped(probe.now(), OUTPUT_FRAME, torque=(0.0, 0.0, tau_E)))
    probe.wait_for(lambda: truth.last().effort[2] == tau_E, 10.0, "the external torque on the plant", graph)
    t0 = time.monotonic()
    probe.wait_for(lambda: len(truth.since(t0)) > 60, 10.0, "ground truth under the torque", graph)
    # The drives apply zero torque (no commands, limp): from the first pushed sample on, the plant is the linear
    # eq. 40-41 under u = [0, 0, tau_E]; propagate it exactly and compare 50 ms later.
    checked = 0
    for dt, measured, x in eq_40_41_under(truth, MODEL, tau_E):
        scale = np.abs(x).max()
        assert np.allclose(measured, x, atol=0.02 * scale), (dt, measured, x)
        checked += 1
    assert checked >= 5
    pub.publish(wrench_stamped(probe.now(), OUTPUT_FRAME))


def test_arm_motors_follow_position_setpoints(graph: Graph, probe: Probe, tmp_path: Path) -> None:
    """Lockstep, the test answering every state with the set-points (a controller at the SYNC rate): the
    arm's plant steps at 10 kHz in Python, which a loaded host cannot always keep up with in wall-clock
    time (the simulation then falls behind the bus and the set-points act seconds late)."""
    log = tmp_path / "arm.log"
    states = probe.subscribe(JointState, ARM.actuator_states)
    joints = probe.subscribe(JointState, ARM.joint_states)
    truth = probe.subscribe(JointState, ARM.sim_ground_truth)
    pub = probe.publisher(JointState, ARM.actuator_commands)
    p = load_arm("salvucci2013")
    theta0 = np.array([0.0, np.pi / 2])                   # sim.theta0 of the hardware file
    # A new equilibrium 0.1 rad away at 20 N of co-contraction: the motors must go to its set-points.
    theta1 = theta0 + np.array([0.1, -0.1])
    target = motor_angles_1m2b(p, theta1, 20.0)
    commanding: list[float] = []                          # stamps (simulated s) of the states answered

    def answer(msg: JointState) -> None:
        if commanding:
            commanding.append(stamp_to_seconds(msg.header.stamp))
            pub.publish(joint_state(msg.header.stamp, ARM_ACTUATORS, position=target.tolist()))

    probe.node.create_subscription(JointState, ARM.actuator_states, answer, 5)
    start_driver(graph, probe, pub, hardware="salvucci2013", can_log=str(log), lockstep=True, lockstep_wait=0.5)
    probe.wait_for(lambda: len(states) > 100 and len(joints) > 100, 20.0, "arm states", graph)
    j0 = read_joint_state(joints.last(), ARM_JOINTS).position
    assert j0 is not None and np.allclose(j0, theta0, atol=1e-4), f"joints {j0} at the start, expected {theta0}"
    commanding.append(sim_time(states))
    t_cmd = commanding[0]
    wait_sim(states, 1.6, graph, "1.6 s of simulated time under the set-points")
    late_msgs = [x for x in states.messages if t_cmd + 1.0 <= stamp_to_seconds(x.header.stamp) <= t_cmd + 1.6]
    late = np.array([read_joint_state(x, ARM_ACTUATORS).position for x in late_msgs])
    m = read_joint_state(late_msgs[-1], ARM_ACTUATORS, require=("position", "velocity", "effort"))
    th = read_joint_state(joints.last(), ARM_JOINTS).position
    assert m.position is not None and m.effort is not None and len(late) >= 500, f"{len(late)} states"
    mean_err = np.abs(late.mean(axis=0) - target)
    print(f"motor angles {m.position} for set-points {target} (mean error {mean_err}); torques {m.effort} N m; "
          f"{len(commanding)} states answered")
    # The servo (kp = 200 N m/rad, integral action) follows the set-points; while the arm rings the spring
    # loads move the motors by a few mrad (a load change of ~1.6 N m / kp), around the set-point.
    assert np.all(mean_err < 2e-3)
    assert np.all(np.abs(late - target) < 2e-2)
    assert np.all(np.abs(m.effort) <= p.tau_motor_max + 1e-9)
    # The arm moved towards the new equilibrium (it rings slowly: the joints are lightly damped).
    assert th is not None and np.dot(th - theta0, theta1 - theta0) > 0.0
    # The joint encoders read the true joint angles (19-bit encoders, sampled on SYNC): compare each joint
    # sample with the ground truth of the same SYNC.
    gt = truth.messages
    gt_t = np.array([stamp_to_seconds(x.header.stamp) for x in gt])
    pairs = []
    for js in joints.messages[-500:]:
        t = stamp_to_seconds(js.header.stamp)
        i = int(np.argmin(np.abs(gt_t - t)))
        if abs(gt_t[i] - t) < 2e-4:          # the plant's time trails the SYNC by less than one 0.1 ms step
            pairs.append((js, gt[i]))
    assert len(pairs) >= 20, f"{len(pairs)} joint samples paired with ground truth"
    err = np.array([np.max(np.abs(np.array(a.position) - np.array(b.position[:2]))) for a, b in pairs])
    print(f"joint encoder against ground truth over {len(pairs)} SYNCs: median error {np.median(err):.2e} rad, "
          f"max {err.max():.2e} rad")
    assert np.median(err) < 5e-5                  # a count is 1.2e-5 rad; the plant trails the SYNC < 0.1 ms
    assert np.quantile(err, 0.95) < 5e-4
    assert next(p for p in graph.processes if p.name == "can_motor_driver").interrupt() == 0
    # The bus load of the cycles at their 1 ms period (lockstep cycles come at the pace of the answers, so
    # the frames' wall-clock times do not tell it): the bits between two SYNCs k periods apart over k ms.
    frames = read_frames(log)
    sy = [f.t for f in frames if f.can_id == 0x080]
    k0, k1 = len(sy) // 4, len(sy) - 10
    sel = [(f.t, len(f.data), f.extended) for f in frames if sy[k0] <= f.t < sy[k1]]
    load = bus_load(sel, 1_000_000, duration=(k1 - k0) * 1e-3)
    print(f"arm bus load {load} ({k1 - k0} SYNC periods)")
    assert 0.70 <= load.load <= 0.80              # 764 bit per 1 ms cycle by the hardware file's PDO sizing


def test_lockstep_runs_on_sync_periods_and_publishes_clock(graph: Graph, probe: Probe) -> None:
    clock = probe.subscribe(Clock, CLOCK)
    truth = probe.subscribe(JointState, RDJA.sim_ground_truth)
    pub = probe.publisher(JointState, RDJA.actuator_commands)
    stamps: list[float] = []

    def answer(msg: JointState) -> None:       # a controller that answers every state at once
        stamps.append(stamp_to_seconds(msg.header.stamp))
        pub.publish(joint_state(msg.header.stamp, RDJA_ACTUATORS, effort=(0.0, 0.0)))

    probe.node.create_subscription(JointState, RDJA.actuator_states, answer, 5)
    start_driver(graph, probe, pub, lockstep=True, lockstep_wait=0.05)
    probe.wait_for(lambda: len(stamps) > 300, 30.0, "lockstep states", graph)
    w0, n0 = time.monotonic(), len(stamps)
    probe.wait_for(lambda: len(stamps) >= n0 + 1000, 60.0, "1000 more lockstep states", graph,
                   lambda: f"{len(stamps) - n0} states")
    wall = time.monotonic() - w0
    st = np.array(stamps[5:])
    steps = np.round(np.diff(st) / 1e-3)
    # Stamps are SYNC periods of simulated time: k x 1 ms exactly, in order.
    assert np.allclose(st / 1e-3, np.round(st / 1e-3), atol=1e-6)
    assert np.all(steps >= 1)
    assert np.mean(steps == 1) > 0.95
    sim_rate = (len(stamps) - n0) * 1e-3 / wall
    print(f"lockstep: {sim_rate:.2f} s of simulated time per s with a controller answering each state")
    # /clock carries the same time, and the ground truth is stamped with it.
    ck = np.array([stamp_to_seconds(c.clock) for c in clock.messages])
    assert ck.size > 300 and np.all(np.diff(ck) > 0)
    assert abs(ck[-1] - st[-1]) < 0.05
    gt = np.array([stamp_to_seconds(m.header.stamp) for m in truth.messages])
    assert np.allclose(gt / 1e-3, np.round(gt / 1e-3), atol=1e-6)


def test_commands_are_counted_on_time_or_late_by_the_sample_they_answer(graph: Graph, probe: Probe) -> None:
    """A controller one SYNC behind (it answers the sample before the newest): every applied command is
    late and the driver warns; answering the newest sample, every one is on time and the warning goes."""
    diag = probe.subscribe(DiagnosticArray, DIAGNOSTICS)
    pub = probe.publisher(JointState, RDJA.actuator_commands)
    stamps: list[object] = []
    lag = [1]

    def answer(msg: JointState) -> None:
        stamps.append(msg.header.stamp)
        if len(stamps) > lag[0]:
            pub.publish(joint_state(stamps[-1 - lag[0]], RDJA_ACTUATORS, effort=(0.0, 0.0)))

    probe.node.create_subscription(JointState, RDJA.actuator_states, answer, 5)
    start_driver(graph, probe, pub, lockstep=True, lockstep_wait=0.5, diagnostic_period=0.1)

    def commands_status(after: float) -> DiagnosticStatus | None:
        found = None
        for msg in diag.since(after):
            for st in msg.status:
                if st.name == "can_motor_driver: commands":
                    found = st
        return found

    def counts(st: DiagnosticStatus) -> tuple[int, int]:
        values = {kv.key: kv.value for kv in st.values}
        return int(values["on_time"]), int(values["late"])

    t0 = time.monotonic()
    probe.wait_for(lambda: (st := commands_status(t0)) is not None and counts(st)[1] > 300, 30.0,
                   "late commands counted", graph)
    st = commands_status(t0)
    assert st is not None
    on_time, late = counts(st)
    assert on_time <= 0.01 * late, f"{on_time} on time, {late} late"
    assert st.level == DiagnosticStatus.WARN and "on time" in st.message, st.message

    lag[0] = 0
    # The switch has reached the driver once it counts commands on time again (the late answers in
    # flight were published before, so they are counted before).
    t_switch = time.monotonic()
    probe.wait_for(lambda: (s := commands_status(t_switch)) is not None and counts(s)[0] > on_time, 10.0,
                   "commands counted on time after the switch", graph, lambda: commands_status(t_switch))
    t1 = time.monotonic()
    probe.wait_for(lambda: commands_status(t1) is not None, 10.0, "diagnostics after the switch", graph)
    st1 = commands_status(t1)
    assert st1 is not None
    on_time1, late1 = counts(st1)
    probe.wait_for(lambda: (s := commands_status(t1)) is not None and counts(s)[0] - on_time1 > 300, 30.0,
                   "on-time commands counted", graph)
    t2 = time.monotonic()
    probe.wait_for(lambda: (s := commands_status(t2)) is not None and s.level == DiagnosticStatus.OK, 10.0,
                   "the warning to go", graph)
    st = commands_status(t2)
    assert st is not None
    on_time2, late2 = counts(st)
    assert late2 - late1 <= 0.02 * (on_time2 - on_time1), f"{on_time2 - on_time1} on time, {late2 - late1} late"
    print(f"one SYNC behind: {on_time} on time, {late} late; answering the newest: {on_time2 - on_time1} on time, "
          f"{late2 - late1} late")


def test_lockstep_applies_a_wrench_stamped_ahead_from_its_stamp(graph: Graph, probe: Probe) -> None:
    """In lockstep, a wrench stamped ahead of the simulated time is a schedule: the plant applies it from
    the SYNC period starting at its stamp, exactly, whenever the message came; a wall-clock stamp acts on
    arrival."""
    truth = probe.subscribe(JointState, RDJA.sim_ground_truth)
    pub = probe.publisher(JointState, RDJA.actuator_commands)

    def answer(msg: JointState) -> None:       # a controller that answers every state at once
        pub.publish(joint_state(msg.header.stamp, RDJA_ACTUATORS, effort=(0.0, 0.0)))

    probe.node.create_subscription(JointState, RDJA.actuator_states, answer, 5)
    start_driver(graph, probe, pub, lockstep=True, lockstep_wait=0.05)
    load = probe.publisher(WrenchStamped, RDJA.sim_external_wrench, SCHEDULED_INPUT)   # a queue: both arrive
    probe.wait_matched(load, 30.0, graph)
    probe.wait_for(lambda: len(truth) > 100, 30.0, "the simulated plant", graph)

    def applied() -> dict[int, float]:        # ms of simulated time -> external torque applied up to then
        return {round(stamp_to_seconds(m.header.stamp) * 1e3): m.effort[TRUTH_NAMES.index("output")]
                for m in truth.messages}

    k_now = max(applied())
    k_on, k_off = k_now + 300, k_now + 320    # 0.3 s and 0.32 s ahead: sent at once, both wait
    load.publish(wrench_stamped(seconds_to_stamp(k_on * 1e-3), OUTPUT_FRAME, torque=(0.0, 0.0, 0.05)))
    load.publish(wrench_stamped(seconds_to_stamp(k_off * 1e-3), OUTPUT_FRAME, torque=(0.0, 0.0, 0.0)))
    probe.wait_for(lambda: max(applied()) > k_off + 20, 30.0, "the simulation past both stamps", graph)
    tau = applied()
    window = range(k_on - 20, k_off + 20)
    assert all(k in tau for k in window), "ground truth samples missing"
    on = [k for k in window if tau[k] != 0.0]
    # The torque stamped t acts over the period from t: the sample at t + 1 ms is the first to carry it.
    assert on == list(range(k_on + 1, k_off + 1)), f"applied over {on[0]}..{on[-1]} ms, scheduled {k_on}..{k_off}"
    assert all(tau[k] == 0.05 for k in on)
    # A stamp of the wall clock (not the simulation's) acts on arrival.
    load.publish(wrench_stamped(probe.now(), OUTPUT_FRAME, torque=(0.0, 0.0, 0.02)))
    probe.wait_for(lambda: truth.last().effort[TRUTH_NAMES.index("output")] == 0.02, 10.0,
                   "the wall-clock-stamped wrench applied", graph)
