"""The simulated 1m2b arm's links on their springs: the overshoot margin bounds their swing, the link hold
stops them, the end stops take what no motor can.

The rig is the simulation's own plant and CiA 402 drive emulators (:class:`SimulatedHardware`, lockstep,
its servo gains and the hardware file's joint friction), stepped one 1 ms SYNC at a time with position
set-points shaped as the master shapes them (:func:`~rdja_drivers.limits.limit_setpoint`), the joints read
as the 19-bit encoders give them. Set-point moves are the arm controller's: every motor at most 2 rad/s on
the straight line (:func:`rdja_control.arm.setpoint_step.rate_limited`, written out here: the drivers
package does not import the controller's).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable

import numpy as np
import numpy.typing as npt
import pytest
from rdja_sim_arm import arm_in_csp

from rdja_description.arm.inverse import motor_angles_1m2b
from rdja_description.arm.kinematics import inverse_kinematics
from rdja_description.arm.overshoot import OvershootModel
from rdja_description.arm.urdf import ArmModel
from rdja_description.params import ArmParams
from rdja_drivers.cia402 import DriveState
from rdja_drivers.hardware import ArmSimSpec, load_hardware
from rdja_drivers.limits import limit_setpoint
from rdja_drivers.safety.joint_limits import LimitMonitor, limits_of
from rdja_drivers.safety.link_hold import LinkHold, link_hold_of
from rdja_drivers.sim.plant import ArmPlant
from rdja_drivers.sim.simulated_hardware import SimulatedHardware

Vec = npt.NDArray[np.float64]

HW = load_hardware("salvucci2013")
assert isinstance(HW.params, ArmParams)
P: ArmParams = HW.params
T = 1e-3
SPEED = 2.0                    # rad/s, the controller's default max_motor_speed
LOWER, UPPER = np.array([-3.1416, 0.0]), np.array([3.1416, 3.1416])     # arm_2link.urdf
START = np.array([0.0, math.pi / 2])                                      # the hardware file's theta0


class ArmRig:
    """The simulated arm stepped one SYNC at a time under motor position set-points (see the module)."""

    def __init__(self) -> None:
        self.sim, self.plant = arm_in_csp(HW, "rig", T)
        self.sent = self.plant.m.tolist()
        self.sent_v = [0.0, 0.0, 0.0]
        self.t = 0.0
        self.joints = self._encoders()
        self.speeds = [0.0, 0.0]

    def _encoders(self) -> list[float]:
        return [e.to_angle(e.to_counts(float(x))) for e, x in zip(HW.joint_encoders, self.plant.theta, strict=True)]

    def sync(self, setpoints: Vec) -> None:
        """One SYNC: the set-points (alpha1, phi12, epsilon12, rad) through the master's profile, latched,
        the plant one period on; then the joint encoders read (angles, and speeds by differences)."""
        for i, (d, spec) in enumerate(zip(self.sim.drives, HW.drives, strict=True)):
            self.sent[i], self.sent_v[i], _ = limit_setpoint(spec, float(setpoints[i]), self.sent[i], T, 0.95,
                                                             self.sent_v[i])
            d.device.motion.target_position = spec.to_counts(self.sent[i])
        self.sim._handle_sync(self.t)
        self.sim.advance(T)
        self.t += T
        before, self.joints = self.joints, self._encoders()
        self.speeds = [(b - a) / T for a, b in zip(before, self.joints, strict=True)]


def end_stop_bound(limit: float) -> float:
    """How far joint 2 may get past its URDF limit ``limit`` (rad): to its end stop, and into it by what hitting
    it at the URDF's 6 rad/s stores in the contact at most, 6 sqrt(M22 / k) (undamped, joint 1 held)."""
    sim = HW.sim
    assert isinstance(sim, ArmSimSpec)
    M22 = float(ArmModel(P.urdf).mass_matrix(START)[1, 1])
    return limit + math.copysign(sim.end_stop_margin + 6.0 * math.sqrt(M22 / sim.end_stop_stiffness), limit - 1.0)


def controller_move(rig: ArmRig, m1: Vec, seconds: float) -> Vec:
    """The controller's move of the set-points to m1 at SPEED for ``seconds``: the joint angles (n, 2) rad."""
    sp = np.array(rig.sent)
    out = []
    for _ in range(round(seconds / T)):
        delta = m1 - sp
        largest = float(np.max(np.abs(delta)))
        sp = m1.copy() if largest <= SPEED * T else sp + delta * (SPEED * T / largest)
        rig.sync(sp)
        out.append(rig.plant.theta)
    return np.array(out)


@pytest.fixture(scope="module")
def model() -> OvershootModel:
    return OvershootModel(P, ArmModel(P.urdf))


@pytest.mark.parametrize(("start", "goal", "f_cc"), [
    (START, (0.3, 0.0), 5.0),          # the fold: refused by the controller, bounded all the same
    (START, (0.6, 0.0), 5.0),
    (START, (1.5, 0.5), 5.0),
    (START, (0.5, 1.2), 30.0),
    (START, (-0.5, 1.0), 5.0),
    (START, (1.9, 0.0), 100.0),
    ((-0.9, 2.2), (0.6, 0.0), 5.0),    # a short move near the limit
])
def test_the_overshoot_margin_bounds_the_simulated_arm(model: OvershootModel, start: tuple[float, float],
                                                        goal: tuple[float, float], f_cc: float) -> None:
    """Eq. 4 of rdja_description.arm.overshoot: from rest, every joint stays inside the reach of the move
    (the hull of its equilibrium path widened by the margin) for the whole swing, and the margin is no
    empty bound: the swing takes up a good part of it."""
    rig = ArmRig()
    theta0 = np.array(start, dtype=float)
    rig.plant.z = np.concatenate([theta0, motor_angles_1m2b(P, theta0, f_cc)])
    rig.sent = rig.plant.m.tolist()
    theta1 = inverse_kinematics(P, goal)
    m0, m1 = rig.plant.m, motor_angles_1m2b(P, theta1, f_cc)
    reach = model.reach(m0, m1, SPEED)
    path = controller_move(rig, m1, reach.ramp_time + 2.5)
    low, high = path.min(axis=0), path.max(axis=0)
    hull_lo, hull_hi = np.minimum(theta0, theta1), np.maximum(theta0, theta1)
    swing = np.maximum(high - hull_hi, hull_lo - low)
    print(f"{start} -> {goal} at {f_cc:g} N: swing {swing.round(3)} rad, margin {np.round(reach.margin, 3)} rad")
    assert np.all(low >= np.array(reach.low)) and np.all(high <= np.array(reach.high)), (
        f"path over [{low}, {high}] rad, reach [{reach.low}, {reach.high}] rad")
    assert np.max(swing / np.array(reach.margin)) > 0.3


def test_the_margin_is_the_linear_models_bound() -> None:
    """A zero move has no margin; a long one grows with the rate limit (2 |c| / omega), a short one is its
    own length at most (|c| T_r); the measured state's free swing adds its amplitude (eq. 2-4)."""
    model = OvershootModel(P, ArmModel(P.urdf))
    m0 = motor_angles_1m2b(P, START, 5.0)
    assert model.reach(m0, m0, SPEED).margin == (0.0, 0.0)
    far = motor_angles_1m2b(P, inverse_kinematics(P, (0.6, 0.0)), 5.0)
    slow, fast = model.reach(m0, far, 0.2), model.reach(m0, far, 0.4)
    assert np.allclose(np.array(fast.margin), 2.0 * np.array(slow.margin), rtol=1e-6)     # the 2 |c| / omega regime
    near = motor_angles_1m2b(P, START + np.array([0.0, 0.01]), 5.0)
    short = model.reach(m0, near, SPEED)
    assert short.margin[1] <= 0.0101 and short.high[1] <= START[1] + 0.0201
    moving = model.reach(m0, m0, SPEED, theta=START, theta_dot=(0.0, 0.5))
    md = model.modes(START, m0)
    free = np.abs(md.Phi.T @ md.M @ [0.0, 0.5]) / md.omega             # (2): eta' / omega from rest at u0
    assert moving.margin[1] == pytest.approx(float(np.abs(md.Phi[1]) @ free))
    with pytest.raises(ValueError, match="max_speed"):
        model.reach(m0, far, 0.0)


def stop_when_predicted(rig: ArmRig, m1: Vec, seconds: float) -> int | None:
    """The controller's move until the driver's limit check would stop it (a joint past its URDF limit within
    the 12 ms reaction, joint speed beyond 6 rad/s): the SYNC of the stop, or None."""
    sp = np.array(rig.sent)
    for k in range(round(seconds / T)):
        ahead = np.array(rig.joints) + np.array(rig.speeds) * 0.012
        if np.any(ahead > UPPER) or np.any(ahead < LOWER) or np.any(np.abs(rig.speeds) > 6.0):
            return k
        delta = m1 - sp
        largest = float(np.max(np.abs(delta)))
        sp = m1.copy() if largest <= SPEED * T else sp + delta * (SPEED * T / largest)
        rig.sync(sp)
    return None


def hold_for(rig: ArmRig, hold: LinkHold | None, seconds: float) -> Vec:
    """The stop reaction for ``seconds``: the link hold's set-points every SYNC, or (None) the motors held
    where they are (a drive's quick stop). The joint angles (n, 2) rad."""
    held = np.array(rig.plant.m)
    out = []
    for _ in range(round(seconds / T)):
        rig.sync(np.array(hold.setpoints(rig.joints, rig.speeds)) if hold is not None else held)
        out.append(rig.plant.theta)
    return np.array(out)


@pytest.fixture(scope="module")
def link_hold() -> LinkHold:
    hold = link_hold_of(HW, LimitMonitor(limits_of(HW)), T)
    assert hold is not None
    return hold


def test_the_link_hold_stops_the_links_where_the_motors_alone_let_them_ring(link_hold: LinkHold) -> None:
    """The move to (0.3, 0) m (17 deg from the fold, which the controller now refuses) stopped as the limit
    check sees joint 2 heading past its limit: no reaction keeps that swing off the end stop (the springs
    brake joint 2 with 9.8 N m at most), which takes it within its compliance; then holding the motors lets
    the links swing on about the old equilibrium for seconds, while the link hold brings them to rest at
    the stop's pose clamped into the soft limits."""
    results = {}
    for reaction in ("motors", "links"):
        rig = ArmRig()
        m1 = motor_angles_1m2b(P, inverse_kinematics(P, (0.3, 0.0)), 5.0)
        k = stop_when_predicted(rig, m1, 3.0)
        assert k is not None, "the move was never stopped"
        hold = None
        if reaction == "links":
            link_hold.engage(rig.joints)
            hold = link_hold
        path = hold_for(rig, hold, 3.0)
        results[reaction] = (path[:, 1].max(), np.ptp(path[-1000:], axis=0), path[-1])
        print(f"{reaction}: stopped at {rig.t - 3.0:.3f} s, joint 2 peaks at {path[:, 1].max():.3f} rad, rests at "
              f"{path[-1].round(3)} rad, moves {np.ptp(path[-1000:], axis=0).round(4)} rad in the last second")
    peak_m, ring_m, _ = results["motors"]
    peak_l, ring_l, rest_l = results["links"]
    sim = HW.sim
    assert isinstance(sim, ArmSimSpec)
    assert peak_m < end_stop_bound(UPPER[1]) and peak_l < end_stop_bound(UPPER[1])
    assert np.all(ring_l < 0.01) and np.max(ring_m) > 0.1          # at rest within 2 s; ringing on
    soft_hi = UPPER[1] - 0.05 * (UPPER[1] - LOWER[1])
    assert rest_l[1] == pytest.approx(soft_hi, abs=0.01)           # held at the clamped pose, inside the range


def test_the_hold_setpoints_hold_the_clamped_pose_and_damp_each_mode(link_hold: LinkHold) -> None:
    """At rest the set-points are the inverse problem at the held pose and the hold co-contraction (half the
    motors' torque: 50 N); a joint beyond its soft limit is held at it; moving, the equilibrium moves
    against the speed by G theta', and K G is a damper of ratio zeta in every mode."""
    theta = (0.4, 3.3)
    text = link_hold.engage(theta)
    assert link_hold.f_hold == 50.0 and "50 N" in text
    held = (0.4, 3.1416 * 0.95)
    assert link_hold.theta_h == pytest.approx(held)
    at_rest = link_hold.setpoints(theta, (0.0, 0.0))
    np.testing.assert_allclose(at_rest, motor_angles_1m2b(P, held, 50.0), atol=1e-12)
    m = motor_angles_1m2b(P, held, 50.0)
    md = link_hold.model.modes(held, m)
    G = np.array(link_hold._G)
    from rdja_description.arm.torque import joint_stiffness_1m2b
    B = joint_stiffness_1m2b(P, held, m) @ G
    modal = md.Phi.T @ B @ md.Phi                                   # Phi^T B Phi = diag(2 zeta omega)
    np.testing.assert_allclose(modal, np.diag(2.0 * link_hold.zeta * md.omega), atol=1e-9)
    for _ in range(200):                                            # the speed filter settles
        moving = link_hold.setpoints(theta, (0.0, 0.2))
    eq = np.array(held) - G @ [0.0, 0.2]
    np.testing.assert_allclose(moving, motor_angles_1m2b(P, eq, 50.0), atol=1e-6)
    for _ in range(200):                                            # never an equilibrium beyond the range
        fast = link_hold.setpoints(theta, (0.0, -50.0))
    np.testing.assert_allclose(fast, motor_angles_1m2b(P, (float(np.clip(held[0] - G[0, 1] * -50.0, -3.1416,
                                                                                3.1416)), 3.1416), 50.0),
                               atol=1e-6)
    assert link_hold_of(load_hardware("nagai2011"), LimitMonitor(limits_of(load_hardware("nagai2011"))), T) is None


def test_a_push_past_the_limit_ends_on_the_end_stop_and_is_reported() -> None:
    """20 N at the end effector (150 deg: it folds joint 2 out through 0) at 5 N co-contraction: without end
    stops the arm went to -0.54 rad; the stop 0.05 rad beyond the limit holds it there, pressed in by what
    the push and the springs put on it over the contact stiffness; the hit and its end are reported once
    each, naming the joint and the angles."""
    rig = ArmRig()
    sim = HW.sim
    assert isinstance(sim, ArmSimSpec)
    push = 20.0 * np.array([math.cos(math.radians(150.0)), math.sin(math.radians(150.0))])
    rig.plant.set_external(push, np.zeros(3))
    held = np.array(rig.plant.m)
    path = hold_for(rig, None, 3.0)                                 # the motors held where they are
    stop = LOWER[1] - sim.end_stop_margin
    events = rig.plant.events()
    assert path[:, 1].min() > end_stop_bound(LOWER[1]), path[:, 1].min()
    assert path[-1, 1] == pytest.approx(stop, abs=30.0 / sim.end_stop_stiffness)     # resting on the stop
    assert len(events) == 1 and "joint2 hit its end stop" in events[0] and "URDF limit 0 rad" in events[0]
    rig.plant.set_external(np.zeros(2), np.zeros(3))
    for _ in range(1000):
        rig.sync(held)
    events = rig.plant.events()
    assert len(events) == 1 and "joint2 left its end stop: deepest" in events[0], events
    assert rig.plant.theta[1] > LOWER[1]                             # the springs pull it back into its range


def test_a_limit_stop_of_the_arm_holds_its_links_through_the_master_until_recovered() -> None:
    """The master against the simulated arm (lockstep, virtual bus): a push (20 N at 150 deg) folds joint 2
    out past its lower limit; the limit stop keeps the three drives enabled in CSP and sends them the link
    hold's set-points (the log says what it holds), the arm comes to rest at the pose of the stop clamped
    into the soft limits, on the motor angles of that pose at 50 N; ~/recover then holds them by the drives'
    own quick stop until a fresh command. A drive fault takes the fault reaction instead."""
    from rdja_drivers.master import BusConfig, Cia402Master

    channel = "test-arm-link-hold"
    sim = SimulatedHardware(HW, channel, T, lockstep=True)
    sim.start()
    events: list[tuple[str, str]] = []
    m = Cia402Master(HW, BusConfig("virtual", channel), lockstep=True, lockstep_wait=0.001,
                     on_event=lambda *e: events.append(e))
    plant = sim.plant
    assert isinstance(plant, ArmPlant)
    try:
        m.configure()
        m.enable()
        wait_for(lambda: m.now > 0.2, "the arm running")
        push = 20.0 * np.array([math.cos(math.radians(150.0)), math.sin(math.radians(150.0))])
        sim.set_external(np.array([*push, 0.0]), np.zeros(3))
        wait_for(lambda: bool(m.fault), "the limit stop")
        assert "limit: joint2" in m.fault
        stop = next(text for level, text in events if level == "error" and text.startswith("fault stop"))
        assert "the motors hold the links at theta" in stop and "co-contraction 50 N" in stop
        assert m.states.link_hold is not None and m.states.link_hold.engaged
        t_stop = m.now
        sim.set_external(np.zeros(3), np.zeros(3))
        wait_for(lambda: m.now > t_stop + 2.5, "2.5 s of the hold")
        assert all(d.state is DriveState.OPERATION_ENABLED for d in m.drives)
        theta_h = m.states.link_hold.theta_h
        assert LOWER[1] + 0.05 * math.pi <= theta_h[1] + 1e-4 and plant.theta[1] >= LOWER[1]
        np.testing.assert_allclose(plant.theta, theta_h, atol=0.02)
        np.testing.assert_allclose(plant.m, motor_angles_1m2b(P, theta_h, 50.0), atol=0.02)
        m.recover()
        assert not m.fault and all(d.state is DriveState.QUICK_STOP_ACTIVE for d in m.drives)
        m.set_command(plant.m.tolist())                 # a fresh command where the motors are takes over
        wait_for(lambda: all(d.state is DriveState.OPERATION_ENABLED for d in m.drives), "the take-over")
        sim.inject_fault("flexor")
        wait_for(lambda: bool(m.fault), "the drive fault stop")
        assert not m.states.link_hold.engaged                  # a drive fault: the fault reaction (limp), no link hold
        wait_for(lambda: all(d.state is not DriveState.OPERATION_ENABLED for d in m.drives), "the drives off")
    finally:
        m.shutdown()
        sim.stop()


def wait_for(pred: Callable[[], bool], what: str, timeout: float = 60.0) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if pred():
            return
        time.sleep(0.005)
    raise AssertionError(f"timed out waiting for {what}")


def test_the_end_stops_push_back_only_beyond_them_and_report_each_contact_once() -> None:
    """The contact law: zero inside the range, -k (x - stop) - c v beyond it, never a pull outwards; each
    contact is one hit and one end report, a bounce within LEAVE_TIME the same contact."""
    from rdja_drivers.sim.end_stops import LEAVE_TIME, JointEndStops, contact_torque

    assert contact_torque(0.5, 3.0, 0.0, 1.0, 1e4, 50.0) == 0.0
    assert contact_torque(1.01, 0.0, 0.0, 1.0, 1e4, 50.0) == pytest.approx(-100.0)
    assert contact_torque(1.01, -3.0, 0.0, 1.0, 1e4, 50.0) == 0.0          # leaving fast: no pull
    assert contact_torque(-0.01, -1.0, 0.0, 1.0, 1e4, 50.0) == pytest.approx(150.0)
    stops = JointEndStops(("joint1", "joint2"), (-3.1416, 0.0), (3.1416, 3.1416), 0.05, 1e4, 50.0)
    assert np.allclose(stops.stops, ((-3.1916, 3.1916), (-0.05, 3.1916)), rtol=0, atol=1e-12)
    assert stops.torques(0.0, (0.0, -0.06), (0.0, -1.0)) == pytest.approx([0.0, 150.0])
    stops.torques(0.01, (0.0, -0.07), (0.0, -0.5))
    hit, = stops.events(0.01)
    assert "joint2 hit its end stop at -0.0600 rad" in hit and "URDF limit 0 rad" in hit
    stops.torques(0.1, (0.0, -0.055), (0.0, 0.5))                          # a bounce: the same contact
    assert stops.events(0.1 + LEAVE_TIME / 2) == [] and stops.in_contact() == ["joint2"]
    end, = stops.events(0.1 + LEAVE_TIME)
    assert "deepest -0.0700 rad (0.0700 rad beyond its URDF limit 0 rad)" in end and "over 0.10 s" in end
    assert stops.events(1.0) == [] and stops.in_contact() == [] and stops.hits == 1
    with pytest.raises(ValueError, match="stiffness > 0"):
        JointEndStops(("joint1",), (0.0,), (1.0,), 0.05, 0.0, 1.0)
