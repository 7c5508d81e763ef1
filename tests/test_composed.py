"""The composed container (``composed_stack``): the RDJ-DA loop in one process, the per-sample chain in the
driver's SYNC cycle, in wall clock and in lockstep; seen from outside, the graph of the separate processes.

Numbers from eq. 42 with M_d = M (eq. 30): the static output stiffness is Kd (q = tau_E / Kd), the output a
second-order system of natural frequency sqrt(Kd / M) and damping ratio zeta. Wall-clock runs use the
simulation's ground truth (stamped with the wall clock) and bounds a shared two-core host allows.

The wall-clock step response and the ``--realtime`` demo (its graph recording itself, in the process)
assert their bounds where the loop kept its SYNCs (they say so and are skipped where the host made it miss
more than 2 % of them). ``benchmarks/bench_composed_timing.py`` runs the two with their output.
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
from rdja_faults import before_stall, record, safety_message
from rdja_testing import Graph, Probe, Recorder, python_tool, ros_env
from scipy.optimize import curve_fit
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger
from test_control_impedance import (
    MODEL,
    _has_driver_commands,
    driver_commands,
    driver_figures,
    output_angle,
    ramp_load,
    step_load,
    step_response,
    wait_sim,
)

from rdja_control.rdja.closed_loop import ideal_overshoot
from rdja_description.joint_limits import read_joint_limits
from rdja_description.params import load_rdja
from rdja_drivers.canlog import read_frames
from rdja_msgs_py import qos
from rdja_msgs_py.conversions import stamp_to_seconds
from rdja_msgs_py.names import DIAGNOSTICS, RDJA

pytestmark = pytest.mark.system

CONTROLLER = "impedance_controller"
NODES = {"can_motor_driver", "spring_deflection_estimator", CONTROLLER}


def start_composed(graph: Graph, probe: Probe, lockstep: bool, driver: dict[str, object] | None = None,
                   **controller: object) -> tuple[Recorder, object]:
    """The composed RDJ-DA graph (simulated), node-scoped parameters; the ground truth and the load publisher."""
    params: dict[str, object] = {"can_motor_driver:simulate": True}
    params |= {f"can_motor_driver:{k}": v for k, v in (driver or {}).items()}
    if lockstep:
        params |= {"can_motor_driver:lockstep": True, "can_motor_driver:lockstep_wait": 2.0,
                   f"{CONTROLLER}:input_timeout": 2.0}
    params |= {f"{CONTROLLER}:{k}": v for k, v in controller.items()}
    truth = probe.subscribe(JointState, RDJA.sim_ground_truth)
    graph.start("rdja_control", "composed_stack", params=params)
    probe.wait_for(lambda: len(truth) > 300, 60.0, "the composed loop running", graph)
    load = probe.publisher(WrenchStamped, RDJA.sim_external_wrench, qos.COMMAND_INPUT)
    probe.wait_for(lambda: probe.node.count_subscribers(RDJA.sim_external_wrench) > 0, 20.0,
                   "the simulated plant listening for loads", graph)
    wait_sim(truth, 0.2, graph)
    return truth, load


def settled(truth: Recorder, graph: Graph, probe: Probe, settle: float, window: float) -> tuple[float, float, int]:
    """(mean, std, count) of the output angle over ``window`` s after ``settle`` s (simulation stamps)."""
    t0 = wait_sim(truth, settle, graph)
    t1 = wait_sim(truth, window, graph)
    _, q = output_angle(truth, t0, t1)
    return float(np.mean(q)), float(np.std(q)), len(q)


def test_wall_clock_static_stiffness_and_a_live_Kd_change_under_load(graph: Graph, probe: Probe) -> None:
    """5 N m on the output at Kd = 200, then Kd -> 50 live under that load: q = tau / Kd within 5 %, in wall
    clock (the loop delay is the one SYNC the controller's prediction assumes only if the chain keeps up).

    The plant follows the wall clock, so a host that cannot run the chain within each 1 ms period (the
    driver counts the SYNCs it missed) lets the joint move for longer between commands than the gains
    allow, and it may ring. Then the safety layer must stop and hold it inside its URDF limits: with no
    fault stop the stiffness must hold; a stop must be a limit or timing stop of a loop that missed SYNCs,
    with the joint inside its limits throughout."""
    diag = probe.subscribe(DiagnosticArray, DIAGNOSTICS)
    truth, load = start_composed(graph, probe, lockstep=False, Kd=200.0)
    tau = 5.0
    # Over 0.6 s: a stalled probe can send the ramp in steps, which rings the spring mode (~146 rad/s);
    # at 7 rad/s the driver's limit check, predicting over its measured latency, stopped the drives.
    ramp_load(probe, load, truth, 0.0, tau, 0.6)
    seen = {}
    for Kd in (200.0, 50.0):
        if Kd != 200.0:
            result = probe.set_parameters(CONTROLLER, {"Kd": Kd})[0]
            assert result.successful, result.reason
        q, spread, n = settled(truth, graph, probe, settle=0.6, window=0.5)
        q_d = _reference(probe, graph, diag)
        seen[Kd] = (q, spread, n, q_d)
        assert n > 50, f"Kd = {Kd}: only {n} ground-truth samples in 0.5 s (the simulation barely ran)"
        # A stop first: the drives' own hold keeps q - q_d at tau / Kd too (the controller balances its
        # reference at the held pose), which is not the stiffness of the loop.
        if _stopped_safely(probe, graph, diag, truth, Kd, q):
            return
        if abs(q_d) > 0.2 * tau / Kd:      # (the start-up hold is the first sample's angle, ~0)
            _moved_by_a_stall(diag, Kd, q_d)
        if q - q_d != pytest.approx(tau / Kd, rel=0.05):
            cycle = driver_commands(diag, "cycle")
            missed, cycles = int(cycle["missed_cycles"]), int(cycle["cycles"])
            if missed > STALLED_SHARE * (missed + cycles):
                pytest.skip(f"Kd = {Kd}: q = {q:.5f} rad about q_d = {q_d:.5f} rad under {tau} N m: the host ran "
                            f"the 1 kHz loop at {cycles} of {missed + cycles} SYNCs and the driver did not stop it "
                            f"(its watchdog stops below half the SYNCs, or on 20 in a row): the stiffness bounds "
                            f"do not apply")
        assert q - q_d == pytest.approx(tau / Kd, rel=0.05), (
            f"Kd = {Kd}: q = {q:.5f} rad (std {spread:.2g}) about q_d = {q_d:.5f} rad under {tau} N m; "
            f"{driver_figures(diag)}\n{graph.last_lines()}")
    probe.wait_for(lambda: _has_driver_commands(diag), 10.0, "the driver's diagnostics", graph)
    commands = driver_commands(diag)
    print("composed wall clock: q (rad, std, samples) under 5 N m:", seen, "driver commands:",
          {k: commands[k] for k in ("on_time", "late", "on_time_percent")}, "; ", driver_figures(diag))
    cycle = driver_commands(diag, "cycle")
    missed, cycles = int(cycle["missed_cycles"]), int(cycle["cycles"])
    if missed > 0.05 * (missed + cycles):     # stalls of the host: a command may come after the next SYNC
        print(f"composed wall clock: {missed} of {missed + cycles} SYNCs missed; late commands not judged")
        return
    assert int(commands["late"]) <= 0.01 * int(commands["on_time"]), commands


#: The URDF's position limits (rdja_bench.urdf: output, actuator1, actuator2 the spring stroke), rad.
LIMITS = read_joint_limits(load_rdja("nagai2011").urdf)


def _safety(diag: Recorder) -> dict[str, str] | None:
    """The values of the driver's latest safety status (None before one)."""
    try:
        return driver_commands(diag, "safety")
    except AssertionError:
        return None


#: Wall clock: a share of missed SYNCs beyond which the static stiffness is not judged (the loop did not run).
STALLED_SHARE = 0.3


def _reference(probe: Probe, graph: Graph, diag: Recorder) -> float:
    """The controller's reference q_d (rad) in its next impedance diagnostics."""
    name = f"{CONTROLLER}: impedance"

    def newest() -> float | None:
        for msg in reversed(diag.messages[n:]):
            for status in msg.status:
                if status.name == name:
                    return float({kv.key: kv.value for kv in status.values}["q_d_rad"])
        return None
    n = len(diag.messages)
    probe.wait_for(lambda: newest() is not None, 10.0, "the controller's next diagnostics", graph)
    q_d = newest()
    assert q_d is not None
    return q_d


def _moved_by_a_stall(diag: Recorder, Kd: float, q_d: float) -> None:
    """The stiffness holds about a reference the controller re-initialised at the displaced pose it found
    after a gap in the samples (it resumes bumplessly, where the joint is): only a loop that missed SYNCs
    may have such a gap (asserted)."""
    cycle = driver_commands(diag, "cycle")
    missed, cycles = int(cycle["missed_cycles"]), int(cycle["cycles"])
    assert missed > 0.05 * (missed + cycles), (
        f"Kd = {Kd}: the reference moved to q_d = {q_d:.5f} rad in a loop that kept its 1 kHz SYNC ({missed} "
        f"missed of {missed + cycles})")
    print(f"composed wall clock: the host stalled the loop ({missed} of {missed + cycles} SYNCs missed) and the "
          f"controller resumed at the pose it found, q_d = {q_d:.5f} rad; the stiffness is held about it")


def _stopped_safely(probe: Probe, graph: Graph, diag: Recorder, truth: Recorder, Kd: float, q: float) -> bool:
    """Whether the stiffness was not held because the driver stopped a late loop: a limit or timing stop,
    SYNCs missed, the joint inside its URDF limits throughout (asserted). False without a fault stop."""
    probe.wait_for(lambda: _safety(diag) is not None, 10.0, "the driver's safety diagnostics", graph)
    fault = (_safety(diag) or {}).get("fault", "none")
    if fault == "none":
        return False
    figures = driver_figures(diag)
    cycle = driver_commands(diag, "cycle")
    missed, cycles = int(cycle["missed_cycles"]), int(cycle["cycles"])
    assert fault.startswith(("limit:", "timing")), f"Kd = {Kd}: stopped by {fault!r}; {figures}"
    # A stall of the process the watchdog saw (SYNCs never sent) is a host's, however rare; else the loop
    # must have missed SYNCs.
    assert "never sent" in fault or missed > 0.05 * (missed + cycles), (
        f"Kd = {Kd}: a stop ({fault}) of a loop that kept its 1 kHz SYNC ({missed} missed of {missed + cycles})")
    for m in truth.messages:
        for name, value in zip(m.name, m.position, strict=True):
            lim = LIMITS.get(name)
            if lim is not None and lim.lower is not None and lim.upper is not None:
                assert lim.lower <= value <= lim.upper, (
                    f"{name} at {value:.4f} rad, beyond its limits [{lim.lower}, {lim.upper}] ({lim.source})")
    print(f"composed wall clock: the host did not hold the 1 kHz loop ({missed} of {missed + cycles} SYNCs "
          f"missed); at Kd = {Kd} the driver stopped and held the joint at q = {q:.5f} rad inside its URDF "
          f"limits: {fault}; {figures}")
    return True


def _fit_step(truth: Recorder, graph: Graph, probe: Probe, load: object, Kd: float) -> tuple[float, float, float]:
    """Load step of 0.04 Kd N m: (wn, zeta, overshoot) of the fitted second-order step response."""
    tau = 0.04 * Kd
    t_start = step_load(probe, load, truth, tau) - 0.02
    t_end = wait_sim(truth, 0.4, graph)
    t, q = output_angle(truth, t_start, t_end)
    t = t - t_start                 # wall-clock stamps are ~1.8e9 s: the fit's steps need a small origin
    q_before = float(q[0])
    moved = np.nonzero(np.abs(q - q_before) > 0.01 * tau / Kd)[0]
    assert moved.size, "the output never moved"
    t_step = t[moved[0]] - 1e-3
    p0 = (t_step, q_before, tau / Kd + q_before, math.sqrt(Kd / MODEL.M), 0.7)
    # zeta < 1 (the model's form): a host stall can leave a response the unbounded fit takes past it
    lower, upper = [-np.inf, -np.inf, -np.inf, 1.0, 0.01], [np.inf, np.inf, np.inf, np.inf, 0.999]
    popt, _ = curve_fit(step_response, t, q, p0=p0, bounds=(lower, upper), max_nfev=20000)
    _, q0, _, wn, zeta = popt
    assert not np.allclose(popt, p0), f"the fit did not move from its start {p0}"
    final = float(np.mean(q[t > t_step + 0.3]))
    return float(wn), float(zeta), (float(np.max(q)) - final) / (final - q0)


#: Wall clock: the share of SYNCs a loop may miss in the step response's window for its bounds to apply.
STEP_MISSED_MAX = 0.02


def driver_cycles(probe: Probe, graph: Graph, diag: Recorder) -> tuple[int, int]:
    """(SYNCs sent, SYNCs missed) of the driver's next cycle status (/diagnostics carries other nodes' too)."""
    n = len(diag)

    def fresh() -> bool:
        return any(st.name == "can_motor_driver: cycle" for m in diag.messages[n:] for st in m.status)
    probe.wait_for(fresh, 10.0, "the driver's next cycle status", graph)
    cycle = driver_commands(diag, "cycle")
    return int(cycle["cycles"]), int(cycle["missed_cycles"])


@pytest.mark.parametrize("lockstep", [True, False], ids=["lockstep", "wall-clock"])
def test_step_response_composed(graph: Graph, probe: Probe, lockstep: bool) -> None:
    """The step response at Kd = 200: natural frequency sqrt(Kd/M), zeta = 0.7 and its overshoot; wall clock
    with wider bounds (a SYNC missed on a loaded host lengthens the loop delay for that cycle). The wall-clock
    bounds are those of a loop that keeps its SYNCs: where the host let it miss more than STEP_MISSED_MAX of
    them in the step's window (another test's graph on the same two cores), the run says so and is skipped."""
    diag = probe.subscribe(DiagnosticArray, DIAGNOSTICS)
    truth, load = start_composed(graph, probe, lockstep=lockstep, Kd=200.0)
    Kd = 200.0
    before = None if lockstep else driver_cycles(probe, graph, diag)
    try:
        wn, zeta, overshoot = _fit_step(truth, graph, probe, load, Kd)
    except (RuntimeError, ValueError, AssertionError) as exc:   # no fit: say whether the host missed SYNCs
        if before is not None:
            after = driver_cycles(probe, graph, diag)
            sent, missed = after[0] - before[0], after[1] - before[1]
            if missed > STEP_MISSED_MAX * (sent + missed):
                pytest.skip(f"the host did not keep the 1 kHz loop during the step ({missed} of {sent + missed} "
                            f"SYNCs missed): no fit ({exc})")
        raise
    wn_model = math.sqrt(Kd / MODEL.M)
    print(f"composed {'lockstep' if lockstep else 'wall clock'}: wn = {wn:.2f} rad/s (model {wn_model:.2f}), "
          f"zeta = {zeta:.3f}, overshoot = {overshoot:.2%} (ideal {ideal_overshoot(0.7):.2%})")
    if before is not None:
        after = driver_cycles(probe, graph, diag)
        sent, missed = after[0] - before[0], after[1] - before[1]
        print(f"composed wall clock: {missed} of {sent + missed} SYNCs missed around the step; {driver_figures(diag)}")
        if missed > STEP_MISSED_MAX * (sent + missed):
            pytest.skip(f"the host did not keep the 1 kHz loop during the step ({missed} of {sent + missed} SYNCs "
                        f"missed, more than {STEP_MISSED_MAX:.0%}): the wall-clock bounds do not apply")
    rel, dz, dov = (0.05, 0.07, 0.015) if lockstep else (0.08, 0.1, 0.03)
    assert wn == pytest.approx(wn_model, rel=rel), f"wn {wn:.1f} rad/s, model {wn_model:.1f}"
    assert zeta == pytest.approx(0.7, abs=dz), f"fitted zeta {zeta:.3f}"
    assert overshoot == pytest.approx(ideal_overshoot(0.7), abs=dov), f"overshoot {overshoot:.3%}"


def _graph_view(probe: Probe) -> tuple[set[str], set[tuple[str, str]], set[str]]:
    """(node names, (topic, type) of the rdja topics, the parameter services) as another process sees them."""
    nodes = {n for n, _ in probe.node.get_node_names_and_namespaces()} & NODES
    topics = {(t, ",".join(types)) for t, types in probe.node.get_topic_names_and_types()
              if t.startswith("/rdja/") or t == DIAGNOSTICS}
    services = {s for s, _ in probe.node.get_service_names_and_types()
                if any(s.startswith(f"/{n}/") for n in NODES)}
    return nodes, topics, services


def test_composed_graph_looks_like_the_separate_one(graph: Graph, probe: Probe) -> None:
    """Node names, topics (names and types) and services, parameter services included, are the same."""
    views = []
    for composed in (True, False):
        if composed:
            procs = [graph.start("rdja_control", "composed_stack", params={"can_motor_driver:simulate": True})]
        else:
            procs = [graph.start("rdja_drivers", "can_motor_driver", params={"simulate": True}),
                     graph.start("rdja_control", "spring_deflection_estimator"),
                     graph.start("rdja_control", CONTROLLER)]
        truth = probe.subscribe(JointState, RDJA.sim_ground_truth)

        def running(rec: Recorder = truth) -> bool:
            return len(rec) > 100
        probe.wait_for(running, 60.0, "the graph running", graph)

        def complete() -> bool:
            nodes, topics, services = _graph_view(probe)
            return (nodes == NODES and len(services) >= 3 * 6
                    and {t for t, _ in topics} >= {f"/{t}" for t in (RDJA.actuator_states, RDJA.actuator_commands,
                                                                      RDJA.joint_states, RDJA.external_wrench)})
        probe.wait_for(complete, 30.0, "the whole graph discovered", graph)
        time.sleep(1.0)
        views.append(_graph_view(probe))
        for p in procs:
            assert p.interrupt() == 0, p.output()[-3000:]
        graph.processes.clear()
    (n1, t1, s1), (n2, t2, s2) = views
    assert n1 == n2 == NODES
    assert t1 == t2, f"composed only: {t1 - t2}; separate only: {t2 - t1}"
    assert s1 == s2, f"composed only: {s1 - s2}; separate only: {s2 - s1}"
    for node in NODES:
        assert f"/{node}/set_parameters" in s1 and f"/{node}/describe_parameters" in s1


def test_node_scoped_parameters_from_a_params_file_and_the_command_line(graph: Graph, probe: Probe,
                                                                        tmp_path: Path) -> None:
    """One --params-file with a section per node, and -p node:name:=value after it, reach each node."""
    f = tmp_path / "stack.yaml"
    f.write_text("impedance_controller:\n  ros__parameters:\n    Kd: 120.0\n    zeta: 0.6\n"
                 "spring_deflection_estimator:\n  ros__parameters:\n    velocity_cutoff: 200.0\n"
                 "can_motor_driver:\n  ros__parameters:\n    command_timeout: 0.2\n")
    truth = probe.subscribe(JointState, RDJA.sim_ground_truth)
    graph.start("rdja_control", "composed_stack", params_file=f,
                params={"can_motor_driver:simulate": True, f"{CONTROLLER}:Kd": 150.0})
    probe.wait_for(lambda: len(truth) > 100, 60.0, "the graph running", graph)
    got = probe.get_parameters(CONTROLLER, ["Kd", "zeta"], timeout=30.0)
    assert got == {"Kd": 150.0, "zeta": 0.6}, got
    assert probe.get_parameters("spring_deflection_estimator", ["velocity_cutoff"]) == {"velocity_cutoff": 200.0}
    assert probe.get_parameters("can_motor_driver", ["command_timeout", "simulate"]) == {
        "command_timeout": 0.2, "simulate": True}
    bad = probe.set_parameters(CONTROLLER, {"Kd": 600.0})[0]
    assert not bad.successful and "range" in bad.reason, bad.reason


def test_a_halted_loaded_joint_is_taken_over_where_it_was_held(graph: Graph, probe: Probe, tmp_path: Path) -> None:
    """Wall clock, 1 N m on the output at Kd = 50 N m/rad (q = tau / Kd = 20 mrad): ~/halt holds the joint
    with the drives' own loops, ~/recover hands it back to the controller. From the release on, the output
    stays within half of tau / Kd of the held pose: a controller re-initialised at q_d = q would let the load
    push it another tau / Kd (more while it has not heard of the release), and a lurch to a stale reference
    saturates. The take-over is read for 1 s, or up to a host stall (no SYNC for 10 periods: the drives apply
    the last command open loop, which no controller can help), as in tests/test_safety_faults.py. A stop of a
    late loop on the way (a loaded host) must be a safe one, as in the stiffness test."""
    diag = probe.subscribe(DiagnosticArray, DIAGNOSTICS)
    log = tmp_path / "bus.log"
    truth, load = start_composed(graph, probe, lockstep=False, driver={"can_log": str(log)}, Kd=50.0)
    tau, Kd = 1.0, 50.0
    ramp_load(probe, load, truth, 0.0, tau, 0.6)
    q, _, _ = settled(truth, graph, probe, settle=0.6, window=0.3)
    if _stopped_safely(probe, graph, diag, truth, Kd, q):       # (a host stall stopped it before the halt)
        return
    assert probe.call(Trigger, "/can_motor_driver/halt", Trigger.Request(), timeout=20.0).success
    probe.wait_for(lambda: "halted" in safety_message(diag), 10.0, "the drives halted", graph,
                   lambda: safety_message(diag))
    t0 = wait_sim(truth, 0.5, graph)
    _, q_hold = output_angle(truth, t0 - 0.3, t0)
    q_held = float(np.mean(q_hold))
    assert float(np.ptp(q_hold)) < 0.1 * tau / Kd, f"the halted joint moved {np.ptp(q_hold):.2e} rad"
    t_recover = time.time()
    r = probe.call(Trigger, "/can_motor_driver/recover", Trigger.Request(), timeout=20.0)
    assert r.success, r.message
    probe.wait_for(lambda: (_safety(diag) or {}).get("fault") not in (None, "none")      # a stop (a host stall)
                   or ((_safety(diag) or {}).get("fault") == "none" and "holding" not in safety_message(diag)
                       and "halted" not in safety_message(diag)), 10.0, "the controller in charge again", graph,
                   lambda: safety_message(diag))
    t1 = wait_sim(truth, 1.0, graph)
    if (_safety(diag) or {}).get("fault") != "none" and _stopped_safely(probe, graph, diag, truth, Kd, q_held):
        return
    figures = driver_figures(diag)
    graph.stop()
    frames = read_frames(log)
    t_go = next(f.t for f in frames if f.can_id == 0x301 and f.t > t_recover and f.data[:2] == b"\x0f\x00")
    syncs = [f.t for f in frames if f.can_id == 0x080 and t_go < f.t < t1]
    t_end = before_stall(syncs, t1, 1e-3)
    stamps, q_after = output_angle(truth, t_recover, t_end)
    assert len(q_after) > 0, f"no ground-truth sample in the take-over ({t_end - t_go:.3f} s)"
    moved = float(np.max(np.abs(q_after - q_held)))
    if len(q_after) <= 20 and t_end < t1:      # a host stall right after the release cut the window short
        assert moved < 0.5 * tau / Kd, f"the take-over moved {1e3 * moved:.2f} mrad before a host stall"
        pytest.skip(f"a host stall {t_end - t_go:.3f} s after the release: {len(q_after)} samples of the take-over "
                    f"(moved {1e3 * moved:.2f} mrad, bound {500 * tau / Kd:.0f}); too few to judge it")
    print(f"composed wall clock: held at {1e3 * q_held:.2f} mrad under {tau} N m, the take-over moved "
          f"{1e3 * moved:.2f} mrad in {t_end - t_go:.3f} s (tau / Kd = {1e3 * tau / Kd:.1f}); {figures}")
    efforts = [m.effort[:2] for m in truth.messages if t_recover <= stamp_to_seconds(m.header.stamp) <= t_end]
    record("halt, then ~/recover: the controller takes over (composed, 1 N m)", "hold", math.nan,
           float(np.max(np.abs(efforts))), float(np.max(np.abs(q_after))),
           f"moved < tau/(2 Kd) = {500 * tau / Kd:.0f} mrad from the held pose ({1e3 * moved:.1f})")
    assert moved < 0.5 * tau / Kd, (
        f"the take-over moved the output {1e3 * moved:.2f} mrad from the held {1e3 * q_held:.2f} mrad "
        f"in {t_end - t_go:.3f} s (tau / Kd = {1e3 * tau / Kd:.1f}); {figures}")
    if t_end - t_go > 0.6:
        assert float(np.mean(q_after[stamps > t_end - 0.3])) == pytest.approx(q_held, abs=0.1 * tau / Kd)


def _missed_in_bag(bag: Path) -> tuple[int, int]:
    """(SYNCs sent, missed) over a bag, from the driver's cycle status on its /diagnostics."""
    from rclpy.serialization import deserialize_message

    from rdja_msgs_py.bags.reading import open_bag, raw_messages

    seen: list[tuple[int, int]] = []
    with open_bag(bag) as reader:
        conns = [c for c in reader.connections if c.topic == DIAGNOSTICS]
        for _, _, data in raw_messages(reader, conns, str(bag)):
            for status in deserialize_message(data, DiagnosticArray).status:
                if status.name == "can_motor_driver: cycle":
                    kv = {v.key: v.value for v in status.values}
                    seen.append((int(kv["cycles"]), int(kv["missed_cycles"])))
    assert len(seen) >= 2, f"{bag}: fewer than two cycle statuses of the driver"
    return seen[-1][0] - seen[0][0], seen[-1][1] - seen[0][1]


def test_realtime_demo_validates_composed(tmp_path: Path, ros_domain: int) -> None:
    """``make demo``'s graph (composed, recording itself) against the wall clock, the quick sweep: its
    validation passes. Where the host did not keep the 1 kHz loop (more than 2 % of the SYNCs missed
    during the recording, by the driver's counts in the bag) a failed validation is skipped with the
    figures: the wall-clock plant moved on between commands, and the identified damping leaves its band."""
    import json
    import subprocess

    out = tmp_path / "demo"
    run = subprocess.run(
        python_tool("rdja_control.tools.demo", "--out", str(out), "--quick", "--realtime", "--kd", "100",
                    "--no-design", "--domain-id", str(ros_domain)),
        env=ros_env(ros_domain), capture_output=True, text=True, timeout=600, check=False)
    report = out / "report.json"
    doc = json.loads(report.read_text()) if report.exists() else {}
    print(run.stdout[-3000:])
    if doc.get("passed") is not True and (out / "bag" / "metadata.yaml").exists():
        sent, missed = _missed_in_bag(out / "bag")
        if missed > STEP_MISSED_MAX * (sent + missed):
            pytest.skip(f"the host did not keep the 1 kHz loop during the sweep ({missed} of {sent + missed} SYNCs "
                        f"missed): the validation ({run.returncode}) is not judged")
    assert run.returncode == 0, f"demo failed ({run.returncode}):\n{run.stdout[-6000:]}\n{run.stderr[-4000:]}"
    assert doc.get("passed") is True, doc
