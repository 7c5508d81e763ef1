"""Replay regression of impedance_controller against the recorded session in tests/data/.

tests/data/impedance_regression holds 2.2 s of the simulated nagai2011 joint's closed loop at 1 kHz (a
rosbag2 bag written by ``rdja-bag record``: the estimator's ``rdja/joint_states`` and ``rdja/external_wrench``,
the controller's ``rdja/actuator_commands`` and parameters) with two external-torque steps on the simulated
link, a reference step to 0.05 rad and a live Kd change from 50 to 150 N m/rad, the last two placed at the
samples they acted from (``session.yaml``). The estimator's output, replayed sample by sample into a fresh
``impedance_controller`` process started with the recorded parameters, must give the recorded commands
within 1e-9 N m at every sample: any change of the control law (eq. 42, the delay compensation, the limits,
the gain ramp) fails this test. The same session replays in-process through the controller's step
object (:mod:`rdja_control.tools.replay_steps`, no DDS) to the recorded commands to the last bits (bit for bit
on a CPU with the recording's OpenBLAS kernels, within 1e-12 N m on others). When the law
changes on purpose, re-record the session with ``python -m rdja_control.tools.record_regression`` (see its
help) and commit tests/data/impedance_regression.
"""

from __future__ import annotations

import shutil
from dataclasses import replace
from pathlib import Path

import pytest
import yaml
from rdja_testing import Graph

from rdja_control.tools.regression import Feeder, compare, controller_parameters, load_session
from rdja_control.tools.replay_steps import replay_steps, step_from_parameters
from rdja_msgs_py.bags.reading import BagError

SESSION = Path(__file__).parent / "data" / "impedance_regression"


def test_the_recorded_session_replays_to_the_last_bits_through_the_step_in_process() -> None:
    """No DDS: the recorded samples parsed as the node parses them, stepped through a fresh ImpedanceStep
    with the events at their samples, give the recorded commands to the last bits: exactly on a CPU whose
    OpenBLAS kernels are those of the recording (SkylakeX), within 1e-12 N m on another. OpenBLAS picks its
    kernels by CPU: on AMD EPYC (Zen kernels) the law's coefficients M_A J~^-1 diag(1/M1d, 1/M_d), a LAPACK
    inverse and BLAS products, differ in their last bits, and 48 of the 2217 commands by 1-8 ulp (1.8e-15
    N m at most). The bound is a thousand times tighter than the DDS replay's 1e-9 N m; a change of the
    law moves commands by far more."""
    session = load_session(SESSION)
    replayed = replay_steps(session)
    result = compare(session, replayed)
    assert result.compared == len(session.samples) == 2217
    assert result.ok, result.describe(session)
    assert result.max_difference <= 1e-12


def test_the_in_process_replay_sees_the_events_and_a_changed_gain() -> None:
    """Without its events the replay departs from the recording at the reference's sample; with zeta1 off by
    one part in 1e6 it departs at once: the in-process check is as sharp as the DDS one."""
    session = load_session(SESSION)
    result = compare(session, replay_steps(replace(session, events=())))
    assert result.first_mismatch == session.index_of(session.events[0].stamp_ns)
    params = dict(session.parameters)
    params["zeta1"] = params["zeta1"] * (1.0 + 1e-6)
    short = replace(session, samples=session.samples[:300], events=())
    off = compare(short, replay_steps(short, step_from_parameters(params)))
    assert off.compared == 300 and off.first_mismatch is not None and off.first_mismatch < 300
    assert off.max_difference > session.tolerance


@pytest.mark.system
def test_the_recorded_session_replays_to_the_recorded_commands(graph: Graph, ros_domain: int) -> None:
    session = load_session(SESSION)
    assert len(session.samples) > 2000
    assert [e.kind for e in session.events] == ["reference", "parameter"]
    assert session.tolerance == 1e-9
    params = controller_parameters(session)
    assert params["Kd"] == 50.0 and params["alpha"] == pytest.approx(2.0 / 3.0)
    graph.start("rdja_control", "impedance_controller", params=params)
    with Feeder(ros_domain) as feeder:
        feeder.wait_connected(alive=graph.check_alive)
        replayed = feeder.replay(session, alive=graph.check_alive)
    result = compare(session, replayed)
    assert result.compared == len(session.samples)
    assert result.ok, result.describe(session)
    # the commands are not trivially equal: the session moves the motors
    efforts = [abs(e) for c in session.commands.values() for e in c]
    assert max(efforts) > 1.0


@pytest.mark.system
def test_a_slightly_different_law_does_not_replay(graph: Graph, ros_domain: int) -> None:
    """The same replay with zeta1 off by one part in 1e6 (a change no plot would show) fails the check."""
    full = load_session(SESSION)
    session = replace(full, samples=full.samples[:300], events=())
    params = controller_parameters(session)
    params["zeta1"] = params["zeta1"] * (1.0 + 1e-6)
    graph.start("rdja_control", "impedance_controller", params=params)
    with Feeder(ros_domain) as feeder:
        feeder.wait_connected(alive=graph.check_alive)
        replayed = feeder.replay(session, alive=graph.check_alive)
    result = compare(session, replayed)
    assert result.compared == 300
    assert not result.ok
    assert result.first_mismatch is not None and result.first_mismatch < 300
    assert result.max_difference > session.tolerance


def _copy(tmp_path: Path) -> Path:
    out = tmp_path / "session"
    shutil.copytree(SESSION, out)
    return out


def _edit(session_dir: Path, **changes: object) -> None:
    path = session_dir / "session.yaml"
    doc = yaml.safe_load(path.read_text())
    doc.update(changes)
    path.write_text(yaml.safe_dump(doc))


def test_session_file_must_agree_with_the_bag(tmp_path: Path) -> None:
    """No graph needed: a session whose events are not what the bag recorded, or that names no sample or
    bag, is refused with the reason."""
    s = _copy(tmp_path)
    session = load_session(s)
    ref, kd = session.events
    _edit(s, events=[{**ref.to_dict(), "position": 0.06}, kd.to_dict()])
    with pytest.raises(BagError, match=r"reference events \[\(0.06, 0.0\)\] are not the bag's"):
        load_session(s)
    _edit(s, events=[ref.to_dict(), {**kd.to_dict(), "value": 200.0}])
    with pytest.raises(BagError, match=r"parameter events .* are not the changes the bag recorded"):
        load_session(s)
    _edit(s, events=[{**ref.to_dict(), "stamp_ns": ref.stamp_ns + 1}, kd.to_dict()])
    with pytest.raises(BagError, match="is at no replayed sample"):
        load_session(s)
    _edit(s, events=[{"kind": "torque", "stamp_ns": 1}])
    with pytest.raises(BagError, match="unknown kind 'torque'"):
        load_session(s)
    _edit(s, bag="nowhere", events=[])
    with pytest.raises(BagError, match="no such bag"):
        load_session(s)


def test_comparison_pairs_by_stamp_and_reports_the_first_difference() -> None:
    session = load_session(SESSION)
    exact = dict(session.commands)
    assert compare(session, exact).ok
    k = 1000
    stamp = session.samples[k].stamp_ns
    off = dict(exact)
    off[stamp] = (exact[stamp][0] + 2e-9, exact[stamp][1])
    result = compare(session, off)
    assert not result.ok and result.first_mismatch == k
    assert result.max_difference == pytest.approx(2e-9, rel=1e-3)
    del off[stamp]
    assert compare(session, off).missing == (stamp,)
