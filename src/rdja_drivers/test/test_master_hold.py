"""A hold that works on any drive: on emulated drives whose Quick stop active applies zero torque once the
ramp has stopped the motor (CiA 402 leaves it to the vendor), the master's CSP hold (0x6060 = 8 at the
measured 0x6064, the drive's own position loop) holds a joint loaded with 5 N m at the output through the
start-up hold, ~/halt, the stop reaction and the take-over, where the quick-stop hold lets it fall; the
take-over back to CST is bumpless. Lockstep: the same on any host."""

from __future__ import annotations

import math

import numpy as np
import pytest
from rdja_master_rig import RDJA, Rig, T, rdja_with

from rdja_description.params import load_rdja
from rdja_description.rdja.model import RdjaModel
from rdja_drivers.cia402 import DriveState
from rdja_drivers.eds import resolve_eds
from rdja_drivers.master import Sample
from rdja_drivers.master.hold import Phase
from rdja_drivers.safety.joint_limits import limits_of
from rdja_drivers.sim.drive_frames import HOLD_BANDWIDTH, rdja_hold_gains
from rdja_drivers.sim.plant import RdjaPlant, make_plant
from rdja_drivers.sim.profile import MINIMAL_EDS, DriveProfile

TAU = 5.0                                        # N m on the output
ZERO_TORQUE = DriveProfile(quick_stop="zero_torque")
MODEL = RdjaModel.from_params(load_rdja("nagai2011"))
J = (float(MODEL.J[0]), float(MODEL.J[1]))


def _hold_bound() -> tuple[float, float]:
    """(the output's deflection under TAU held by both drives' position loops, rad; the bound a hold must stay
    within, rad). The static deflection: each actuator's share J_i TAU on its loop's stiffness kp N_i^2
    (actuator 2 with the springs K_r beside it), to the output through J_i again. The bound adds the fall
    of the output at zero torque for the two SYNCs between the quick stop and the CSP hold (TAU / M over
    2 T) and what that speed carries into the hold loop (over 1 / its bandwidth), and 25 % for the loop's
    overshoot (damping ratio 0.7)."""
    plant = make_plant(RDJA)
    assert isinstance(plant, RdjaPlant)
    gains = rdja_hold_gains(plant)
    K = [g.kp * float(N) ** 2 for g, N in zip(gains, plant.N, strict=True)]
    static = TAU * (J[0] ** 2 / K[0] + J[1] ** 2 / (K[1] + float(MODEL.K_r)))
    a, gap = TAU / float(MODEL.M), 2 * T
    return static, 1.25 * static + 0.5 * a * gap**2 + a * gap / (2.0 * math.pi * HOLD_BANDWIDTH)


STATIC, BOUND = _hold_bound()


def deviation(r: Rig, t0: float, q0: float) -> float:
    """The largest |output - q0| from simulated time ``t0`` on, rad."""
    return float(np.max(np.abs(np.array(r.output_since(t0)) - q0)))


def now_and_output(r: Rig) -> tuple[float, float]:
    t, pos, _, _ = r.truth.rows[-1]
    return t, pos[2]


@pytest.mark.parametrize("hold", ["csp", "quick_stop"])
def test_the_start_up_hold_holds_a_loaded_joint_on_a_zero_torque_quick_stop_drive(hold: str) -> None:
    """Enabled with no controller yet (the start-up hold), then 5 N m on the output: the CSP hold deflects it
    by about the hold loops' static deflection and brings it back (their integrators); the quick-stop hold of
    such a drive (its Quick stop active applies zero torque) lets it run into its limits."""
    assert 3e-3 < STATIC < 5e-3 and BOUND < 10e-3     # (4.2 mrad; the bound 9.4 mrad)
    with Rig(rdja_with((ZERO_TORQUE, ZERO_TORQUE), hold=hold)) as r:
        r.m.configure()
        r.m.enable()
        r.run(0.05)
        assert r.m.status().safety.startup
        t0, q0 = now_and_output(r)
        r.sim.set_external((0.0, 0.0, 0.0), (0.0, 0.0, TAU))
        r.run(0.5)
        dev = deviation(r, t0, q0)
        if hold == "quick_stop":
            assert dev > 0.1, dev                     # it falls
            return
        assert dev < BOUND, (dev, BOUND)
        assert dev > 0.5 * STATIC                     # (the load did act: the hold's own stiffness took it)
        assert abs(r.output_since(t0)[-1] - q0) < 0.1 * STATIC     # and its integrator brought it back
        assert r.m.hold.phase == [Phase.HELD, Phase.HELD] and all(d.mode == 8 for d in r.sim.drives)
        assert all(d.state is DriveState.OPERATION_ENABLED for d in r.sim.drives)
        st = r.m.status()
        assert all(d.at_target and d.hold.startswith("csp: held") for d in st.drives), st.drives


class Controller:
    """A PD at the actuators about their first sample, with the load's static torques fed forward (tau_A =
    -J TAU, the springs relaxed there); it stops answering while ``answering`` is False. It records its
    commands, and at each sample the emulated drives' mode (0x6061) and applied torque (actuator side)."""

    def __init__(self, r: Rig) -> None:
        self.r = r
        self.answering = True
        self.ref: tuple[float, ...] | None = None
        self.rows: list[tuple[float, tuple[float, ...], tuple[int, ...], tuple[float, ...]]] = []

    def __call__(self, s: Sample) -> list[float] | None:
        if self.ref is None:
            self.ref = tuple(s.position)
        drives = self.r.sim.drives
        applied = tuple(d.torque * float(N) for d, N in zip(drives, (60.0, 24.0), strict=True))
        cmd = [-J[i] * TAU - 200.0 * (s.position[i] - self.ref[i]) - 1.5 * s.velocity[i] for i in range(2)]
        self.rows.append((s.stamp, tuple(cmd) if self.answering else (), tuple(d.mode for d in drives), applied))
        return cmd if self.answering else None


def test_halt_the_stop_reaction_and_the_take_over_hold_a_loaded_joint_and_the_take_over_is_bumpless() -> None:
    """A controller holds the 5 N m; ~/halt, then the take-over after ~/recover, then the controller falls
    silent (the timing watchdog's stop, with the hold reaction): each hold keeps the output within the
    bound of where it was, and the take-over back to CST hands the drive the controller's first command
    with no zero-torque moment in between."""
    hw = rdja_with((ZERO_TORQUE, ZERO_TORQUE), hold="csp")
    with Rig(hw) as r:
        c = Controller(r)
        r.controller = c
        r.sim.set_external((0.0, 0.0, 0.0), (0.0, 0.0, TAU))
        r.m.configure()
        r.m.enable()
        r.run(0.4)
        assert not r.m.fault and all(d.mode == 10 for d in r.sim.drives)     # following the controller, CST
        # ~/halt
        t0, q0 = now_and_output(r)
        r.m.halt()
        r.run(0.4)
        assert deviation(r, t0, q0) < BOUND, deviation(r, t0, q0)
        assert r.m.hold.phase == [Phase.HELD, Phase.HELD] and all(d.mode == 8 for d in r.sim.drives)
        # ~/recover: held until the controller's fresh command takes over, back in CST
        t1, q1 = now_and_output(r)
        r.m.recover()
        r.run(0.3)
        assert all(d.mode == 10 for d in r.sim.drives) and r.m.hold.phase == [Phase.NONE, Phase.NONE]
        assert deviation(r, t1, q1) < BOUND, deviation(r, t1, q1)
        rows = [row for row in c.rows if row[0] >= t1]
        k = next(i for i, row in enumerate(rows) if row[2] == (10, 10))     # the first sample back in CST
        assert k > 0 and rows[k - 1][2] == (8, 8)
        for i in range(2):
            # the load never let go (no zero torque between the hold and the controller's torque) ...
            assert min(abs(row[3][i]) for row in rows[:k + 20]) > 0.5 * J[i] * TAU, [row[3] for row in rows[:k + 20]]
            # ... and the drive then applies a command the controller sent just before (one 0x6071 unit)
            unit = RDJA.drives[i].torque_unit
            sent = [row[1][i] for row in rows[max(0, k - 3):k + 1] if row[1]]
            assert min(abs(rows[k][3][i] - v) for v in sent) <= 1.5 * unit, (rows[k][3], sent)
        # the controller falls silent: the watchdog's stop, the hold reaction
        t2, q2 = now_and_output(r)
        c.answering = False
        r.wait(lambda: r.m.fault, 10.0, "the watchdog's stop")
        r.run(0.4)
        assert "timing watchdog" in r.m.fault
        assert deviation(r, t2, q2) < BOUND, deviation(r, t2, q2)
        assert r.m.hold.phase == [Phase.HELD, Phase.HELD]


def test_a_drive_without_software_position_limits_is_kept_inside_its_limits_by_the_master() -> None:
    """Torque mode on drives without 0x607D (the minimal dictionary; CiA 402 defines it for the position
    modes only) and with the zero-torque quick stop: 2 N m open loop drives actuator 1 towards its URDF limit
    (2 pi rad); the master cuts the torque at the soft limit, predicts the hard one and stops with the hold
    reaction (CSP at the measured position), which keeps it there, inside the hard limit."""
    minimal = DriveProfile(dictionary="minimal", quick_stop="zero_torque")
    hw = rdja_with((minimal, minimal), hold="csp", eds=resolve_eds(MINIMAL_EDS))
    upper = next(ch.limit.upper for ch in limits_of(hw) if ch.limit.name == "actuator1")
    assert upper is not None
    with Rig(hw, controller=lambda s: (2.0, 0.0)) as r:
        r.m.configure()
        r.m.enable()
        assert any("no software position limits" in w for w in r.texts("warn"))
        r.wait(lambda: r.m.fault, 30.0, "the limit's stop")
        r.run(1.0)
        assert r.m.fault.startswith("limit: actuator1 position"), r.m.fault
        q1 = [pos[0] for _, pos, _, _ in list(r.truth.rows)]
        assert max(q1) < upper, (max(q1), upper)
        assert r.m.hold.phase == [Phase.HELD, Phase.HELD]
        assert max(q1[-300:]) - min(q1[-300:]) < 1e-3                 # held there
        print(f"actuator 1 stopped at {max(q1):.3f} rad, inside its limit {upper:g} rad, held in CSP")
