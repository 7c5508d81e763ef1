"""The impedance step's safety rules (rdja_control.rdja.command_guard in ImpedanceStep), ROS-free: bumpless
resume after a stamp gap, after the input timeout and after a resume request; the saturation bound.

Numbers from eq. 42 with nagai2011 at Kd = 50 N m/rad: a joint found 1 rad from an old reference would be
commanded Kd 1 rad = 50 N m at the output (motor 2 saturates at 16.6 N m on the actuator side);
re-initialised there at rest, at the balanced reference q_d = q - tau_E / Kd, the command is the torque
that holds the load, about |tau_E| = 1 N m.
"""

from __future__ import annotations

import numpy as np
import pytest

from rdja_control.rdja.command_guard import SaturationWatch, resume_reason
from rdja_control.rdja.controller_step import RETURN_SPEED, Command, ImpedanceStep, Reference
from rdja_control.rdja.estimator_step import JointEstimate
from rdja_control.rdja.prediction import StatePredictor
from rdja_control.rdja.ramp import GainTargets
from rdja_control.step import Drop
from rdja_description.params import load_rdja
from rdja_description.rdja.model import RdjaModel

MODEL = RdjaModel.from_params(load_rdja("nagai2011"))
TAU_A_MAX = MODEL.tau_A_max                     # 41.52, 16.61 N m (eq. 46)
MS = 1_000_000                                  # ns


def make(max_gap: float = 0.1, saturation_timeout: float = 0.5, predict: bool = True) -> ImpedanceStep:
    return ImpedanceStep(MODEL, GainTargets(50.0, 0.7, 0.7),
                         predictor=StatePredictor(MODEL, 1e-3, 1.5) if predict else None,
                         max_gap=max_gap, saturation_timeout=saturation_timeout)


def estimate(ns: int, q: float, tau_E: float = 0.0) -> JointEstimate:
    """At rest at output angle q (rad), all of it on actuator 1, the spring relaxed."""
    return JointEstimate(stamp_ns=ns, q=q, q1=q, q2=0.0, q_A2e=0.0, q_dot=0.0, q1_dot=0.0, q2_dot=0.0,
                         q_A2_dot=0.0, tau_E=tau_E, tau_1=0.0, tau_2=0.0, tau_A2k=0.0)


def run(st: ImpedanceStep, ns0: int, n: int, q: float, tau_E: float = 0.0) -> list[Command | Drop]:
    return [st.step(estimate(ns0 + k * MS, q, tau_E)) for k in range(n)]


def fraction(c: Command | Drop) -> float:
    assert isinstance(c, Command), c
    return float(np.max(np.abs(c.tau_Am / TAU_A_MAX)))


def test_a_stamp_gap_resumes_from_the_current_pose_without_a_lurch() -> None:
    st = make(max_gap=0.1)
    T0 = 1_000_000 * MS
    assert all(isinstance(c, Command) for c in run(st, T0, 50, 0.0, 1.0))
    # The stream stops for 1 s; the joint is found 1 rad away, at rest, under the same 1 N m.
    after = run(st, T0 + 1050 * MS, 30, 1.0, 1.0)
    ref = st.reference
    # balanced: the equilibrium of Kd under the 1 N m found is where the joint is (q_d = q - tau_E / Kd);
    # 30 ms into a return of about 3 s the set-point has moved by well under a mrad
    assert ref is not None and ref.q_d == pytest.approx(1.0 - 1.0 / 50.0, abs=1e-3) and "returning" in ref.source
    assert st.resumes == 1
    peak = max(fraction(c) for c in after)
    # The law at rest there: the torque that holds the load, ~|J| tau_E = 1 N m, a few % of the limits.
    assert peak < 0.1, f"peak |tau_Am| / tau_A,max = {peak:.3f} after the gap"
    # Without the gap the same jump is answered from the old reference: Kd 1 rad = 50 N m, saturated.
    other = make(max_gap=0.1)
    run(other, T0, 50, 0.0, 1.0)
    assert fraction(other.step(estimate(T0 + 50 * MS, 1.0, 1.0))) > 0.99 and other.resumes == 0


def test_after_a_gap_the_set_point_returns_to_the_users_at_a_bounded_rate() -> None:
    """The user's set-point 0.2 rad under 1 N m; a 1 s stall leaves the joint 0.8 rad away. The step resumes
    at the balanced pose and takes the set-point back to 0.2 rad along a smoothstep of peak rate
    RETURN_SPEED (1.5 x 0.8 rad / 0.5 rad/s = 2.4 s), the joint following at rest: every command small, the
    user's reference in force at the end. A reference given on the way ends the return at once."""
    st = make(max_gap=0.1)
    T0 = 2_000_000 * MS
    user = Reference(0.2)
    st.set_reference(user)
    run(st, T0, 50, 0.2 + 1.0 / 50.0, 1.0)
    t, rates, peak = T0 + 1050 * MS, [], 0.0
    q = 1.0
    for _ in range(2600):
        c = st.step(estimate(t, q, 1.0))
        ref = st.reference
        assert ref is not None
        rates.append(ref.q_d_dot)
        peak = max(peak, fraction(c))
        q = ref.q_d + 1.0 / 50.0                        # the joint follows, balanced under its load
        t += MS
    assert st.reference is user and st.resumes == 1
    assert max(abs(r) for r in rates) == pytest.approx(RETURN_SPEED, rel=0.01)
    assert peak < 0.2, f"peak |tau_Am| / tau_A,max = {peak:.3f} on the way back"
    # again, and a new reference on the way ends the return
    run(st, t + 1000 * MS, 10, 1.0, 1.0)
    ref = st.reference
    assert ref is not None and "returning to 0.2" in ref.source
    mine = Reference(0.9)
    st.set_reference(mine)
    st.step(estimate(t + 1010 * MS, 1.0, 1.0))
    assert st.reference is mine


def test_a_hold_of_the_driver_keeps_the_held_pose_instead_of_returning() -> None:
    """A stop is not a stall: after the driver held the drives the step keeps the held pose (balanced)."""
    st = make(max_gap=0.1)
    T0 = 3_000_000 * MS
    st.set_reference(Reference(0.0))
    run(st, T0, 50, 1.0 / 50.0, 1.0)
    st.driver_holds("fault stop: timing watchdog")
    run(st, T0 + 1050 * MS, 20, 0.5, 1.0)               # after a gap, during the hold
    st.driver_holds("")
    run(st, T0 + 1070 * MS, 500, 0.5, 1.0)
    ref = st.reference
    assert ref is not None and ref.q_d == pytest.approx(0.5 - 1.0 / 50.0) and "returning" not in ref.source


def test_the_input_timeout_resumes_and_a_reference_set_during_the_stop_or_a_still_joint_keeps_it() -> None:
    st = make(max_gap=0.1)
    T0 = 5_000 * MS
    st.set_reference(Reference(0.0))
    run(st, T0, 20, 0.0)
    st.zero_command()                                   # the input timeout fired
    first = st.step(estimate(T0 + 20 * MS, 0.3))        # contiguous stamps: the timeout alone triggers
    assert st.resumes == 1 and st.reference is not None and st.reference.q_d == 0.3 and fraction(first) < 1e-6
    st.zero_command()
    st.set_reference(Reference(0.35))                   # the user's set-point for the resumed control
    st.step(estimate(T0 + 21 * MS, 0.3))
    assert st.resumes == 2 and st.reference is not None and st.reference.q_d == 0.35
    # A host stall: the timeout fires but the joint is where it was (within resume_tolerance): q_d stays.
    st.zero_command()
    st.step(estimate(T0 + 22 * MS, 0.305))
    assert st.resumes == 3 and st.reference is not None and st.reference.q_d == 0.35


def test_saturation_beyond_its_bound_zeroes_stops_and_a_resume_restarts_bumplessly() -> None:
    # A joint held fast while the estimates say "at rest, no load" is no motion of eq. 40-41 (under the
    # saturated command the model has motor 1 at 460 rad/s within a period), so the step runs without the
    # model's prediction here: the law meets the torque limit alone (the power over the period a command
    # acts in is test_acting_power's).
    st = make(saturation_timeout=0.05, predict=False)
    T0 = 7_000 * MS
    run(st, T0, 5, 0.0)
    st.set_reference(Reference(2.0))                    # Kd 2 rad = 100 N m at the output: saturated
    out = run(st, T0 + 5 * MS, 100, 0.0)                # the joint held fast (blocked)
    commands = [c for c in out if isinstance(c, Command)]
    assert sum(fraction(c) > 0.99 for c in commands[:-1]) >= 50
    last = commands[-1]
    assert last.stopped and np.all(last.tau_Am == 0.0), last
    assert len(commands) <= 53, f"{len(commands)} commands: it went on past the bound (0.05 s = 50 samples)"
    assert "saturation_timeout 0.05 s" in st.stopped
    assert all(isinstance(c, Drop) for c in run(st, T0 + 105 * MS, 10, 0.0))   # silent
    st.request_resume()
    again = st.step(estimate(T0 + 115 * MS, 0.0))
    assert fraction(again) < 1e-6 and not st.stopped
    assert st.reference is not None and st.reference.q_d == 0.0


def test_guard_pieces() -> None:
    w = SaturationWatch(0.1)
    assert not w.exceeded(0.0, True) and not w.exceeded(0.1, True) and w.exceeded(0.1001, True)
    assert not w.exceeded(0.2, False) and not w.exceeded(0.25, True)    # a break restarts the count
    with pytest.raises(ValueError):
        SaturationWatch(0.0)
    assert resume_reason(None, 1.0, 0.1, False) is None
    assert resume_reason(1.0, 1.05, 0.1, False) is None
    assert "gap of 0.200 s" in (resume_reason(1.0, 1.2, 0.1, False) or "")
    assert resume_reason(1.0, 1.001, 0.1, True) == "the input timeout"


def test_a_driver_hold_re_initialises_from_the_held_pose_so_the_resume_has_no_lurch() -> None:
    """The driver holds the drives (a watchdog stop) while the joint, pushed by 1 N m before the stop, sits
    0.5 rad from the reference: re-initialised at every held sample at the balanced held pose (q_d = 0.5 -
    1 / Kd), the first command the driver applies again holds the load there (about 1 N m), not Kd 0.5 rad =
    25 N m towards the old reference; a reference given during the hold is kept."""
    st = make()
    st.set_reference(Reference(0.0))
    run(st, 0, 50, 0.0, tau_E=1.0)
    st.driver_holds("fault stop: timing watchdog")
    run(st, 50 * MS, 200, 0.5, tau_E=1.0)              # samples go on while the drives hold
    assert st.reference is not None and st.reference.q_d == pytest.approx(0.5 - 1.0 / 50.0)
    st.driver_holds("")
    first = st.step(estimate(250 * MS, 0.5, 1.0))
    assert isinstance(first, Command) and not first.hit
    assert np.max(np.abs(first.tau_Am)) < 3.0, first.tau_Am
    # without the hold the same sample would be commanded towards q_d = 0.5 rad away
    lurch = make()
    lurch.set_reference(Reference(0.0))
    cmd = run(lurch, 0, 50, 0.5, tau_E=1.0)[-1]
    assert isinstance(cmd, Command) and np.max(np.abs(cmd.tau_Am)) > 10.0
    # a reference set during a hold stays
    st.driver_holds("holding: waiting for a fresh command")
    run(st, 251 * MS, 5, 0.5, tau_E=1.0)
    st.set_reference(Reference(0.4, source="rdja/reference"))
    run(st, 256 * MS, 5, 0.5, tau_E=1.0)
    assert st.reference is not None and st.reference.q_d == 0.4
    assert st.driver_holds_seen == 2
