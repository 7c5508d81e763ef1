"""The RDJ-DA closed loop as separate processes: simulated drives on a virtual CAN bus (can_motor_driver
``simulate:=true``), spring_deflection_estimator and impedance_controller, all with their defaults.

Numbers from the physics of eq. 42 with M_d = M (eq. 30): the static output stiffness is Kd (q = tau_E /
Kd), the output a second-order system of natural frequency sqrt(Kd / M) and damping ratio zeta.
"""

from __future__ import annotations

import math
import time

import numpy as np
import numpy.typing as npt
import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import WrenchStamped
from rdja_testing import Graph, Probe, Recorder, sim_time, wait_sim
from scipy.optimize import curve_fit
from sensor_msgs.msg import JointState

from rdja_control.rdja.closed_loop import ideal_overshoot
from rdja_control.rdja.impedance import ImpedanceGains, ImpedanceLaw
from rdja_description.params import load_rdja
from rdja_description.rdja.model import RdjaModel
from rdja_msgs_py import qos
from rdja_msgs_py.conversions import joint_state, read_joint_state, stamp_to_seconds, wrench_stamped
from rdja_msgs_py.names import DIAGNOSTICS, OUTPUT_FRAME, RDJA, RDJA_ACTUATORS, RDJA_JOINTS

pytestmark = pytest.mark.system

MODEL = RdjaModel.from_params(load_rdja("nagai2011"))
CONTROLLER = "impedance_controller"
#: Output deflection the static tests load the joint to, rad (well inside the spring stroke at every Kd).
DEFLECTION = 0.05



def _effort(msg: JointState) -> npt.NDArray[np.float64]:
    """The actuator torques of a command, N m (required: the reader refuses a command without them)."""
    effort = read_joint_state(msg, RDJA_ACTUATORS, require=("effort",)).effort
    assert effort is not None
    return effort

def start_loop(graph: Graph, probe: Probe, **controller: object) -> tuple[Recorder, object]:
    """Driver (simulated, in lockstep), estimator and controller; the ground-truth recorder and the load
    publisher. Lockstep advances the plant one SYNC per command and waits (up to 2 s, as long as the
    controller's input timeout) for it, so the physics do not depend on how busy the machine is; times
    below are the stamps (simulated time). (The nodes could follow /clock with use_sim_time, which
    ``rdja-stack --lockstep`` does; wall-clock timeouts of 2 s spare them its 1 kHz callbacks here.)"""
    truth = probe.subscribe(JointState, RDJA.sim_ground_truth)
    graph.start("rdja_drivers", "can_motor_driver", params={"simulate": True, "lockstep": True, "lockstep_wait": 2.0})
    graph.start("rdja_control", "spring_deflection_estimator")
    graph.start("rdja_control", CONTROLLER, params={"input_timeout": 2.0, **controller})
    commands = probe.subscribe(JointState, RDJA.actuator_commands)
    diag = probe.subscribe(DiagnosticArray, DIAGNOSTICS)
    probe.wait_for(lambda: len(commands) > 200 and len(truth) > 200, 40.0, "the closed loop running", graph)
    # The controller's commands reach the driver once DDS has matched them (later on a loaded host): until
    # then the drives hold the start-up pose, and the loop is not closed.
    probe.wait_for(lambda: driver_follows(diag), 40.0, "the driver following the controller's commands", graph,
                   lambda: driver_figures(diag))
    load = probe.publisher(WrenchStamped, RDJA.sim_external_wrench, qos.COMMAND_INPUT)
    probe.wait_matched(load, 20.0, graph)
    wait_sim(truth, 0.1, graph)
    return truth, load


def apply_load(probe: Probe, load: object, tau: float) -> None:
    load.publish(wrench_stamped(probe.now(), OUTPUT_FRAME, torque=(0.0, 0.0, tau)))  # type: ignore[attr-defined]


def ramp_load(probe: Probe, load: object, truth: Recorder, start: float, end: float, duration: float) -> None:
    """Move the load from ``start`` to ``end`` N m along a smoothstep over ``duration`` s of simulated time."""
    t0 = sim_time(truth)
    while True:
        u = min(1.0, (sim_time(truth) - t0) / duration)
        apply_load(probe, load, start + (end - start) * u * u * (3.0 - 2.0 * u))
        if u >= 1.0:
            break
        time.sleep(0.002)
    # The last value is the load from now on once the plant applies it: on a loaded host the wrench can
    # reach the driver after the ramp's time.
    send_until_applied(probe, load, truth, end)


def step_load(probe: Probe, load: object, truth: Recorder, tau: float) -> float:
    """A load step to ``tau`` N m, sent until the plant applies it; the stamp of the first sample under it,
    s (on a loaded host the wrench can come many samples late)."""
    apply_load(probe, load, tau)
    send_until_applied(probe, load, truth, tau)
    t_applied = math.inf
    for m in reversed(truth.messages):
        if output_load(m) != tau:
            break
        t_applied = stamp_to_seconds(m.header.stamp)
    return t_applied


def send_until_applied(probe: Probe, load: object, truth: Recorder, tau: float, timeout: float = 20.0) -> None:
    """Send the load ``tau`` N m every 10 ms until the ground truth's output effort shows it."""
    deadline = time.monotonic() + timeout
    while output_load(truth.last()) != tau:
        assert time.monotonic() < deadline, (
            f"the load {tau} N m never reached the plant (last {output_load(truth.last())})")
        time.sleep(0.01)
        apply_load(probe, load, tau)


def output_load(m: JointState) -> float:
    """The external torque on the output in a ground-truth sample, N m."""
    return float(m.effort[list(m.name).index("output")])


def output_angle(truth: Recorder, t_from: float, t_to: float = math.inf) -> tuple[np.ndarray, np.ndarray]:
    """(stamps s, q rad) of the true output angle with stamps in [t_from, t_to]."""
    t, q = [], []
    for m in truth.messages:
        ts = stamp_to_seconds(m.header.stamp)
        if t_from <= ts <= t_to:
            t.append(ts)
            q.append(m.position[list(m.name).index("output")])
    order = np.argsort(t)
    return np.array(t)[order], np.array(q)[order]


def settled_angle(truth: Recorder, graph: Graph, probe: Probe, settle: float = 0.2, window: float = 0.1) -> float:
    """Mean output angle over ``window`` s of simulated time after ``settle`` s."""
    t0 = wait_sim(truth, settle, graph)
    t1 = wait_sim(truth, window, graph)
    _, q = output_angle(truth, t0, t1)
    assert len(q) > 0.3 * window / 1e-3, f"only {len(q)} ground-truth samples in {window} s"
    return float(np.mean(q))


@pytest.mark.background          # lockstep (start_loop): beside the wall-clock tests
def test_static_stiffness_live_Kd_and_refused_values(graph: Graph, probe: Probe) -> None:
    truth, load = start_loop(graph, probe)
    measured = {}
    tau_prev = 0.0
    for Kd in (50.0, 200.0, 500.0):
        if Kd != 50.0:
            result = probe.set_parameters(CONTROLLER, {"Kd": Kd})[0]
            assert result.successful, result.reason
            wait_sim(truth, 0.26, graph)      # the gains ramp over ramp_time = 0.25 s
        tau = DEFLECTION * Kd
        ramp_load(probe, load, truth, tau_prev, tau, 0.1)
        tau_prev = tau
        q = settled_angle(truth, graph, probe)
        measured[Kd] = tau / q
        assert q == pytest.approx(tau / Kd, rel=0.03), f"Kd = {Kd}: q = {q:.5f} rad under {tau} N m"
    # Refused values come back with a reason and change nothing.
    for values, why in (({"Kd": 600.0}, "range"), ({"Kd": 20.0}, "range"), ({"Kd": math.nan}, "range"),
                        ({"zeta": 0.0}, ">"), ({"zeta": math.nan}, "range"), ({"zeta1": -0.5}, "range"),
                        ({"alpha": 0.5}, "read-only")):
        result = probe.set_parameters(CONTROLLER, values)[0]
        assert not result.successful, f"{values} was accepted"
        assert why in result.reason, f"{values}: {result.reason!r}"
    assert probe.get_parameters(CONTROLLER, ["Kd", "zeta", "alpha"]) == {
        "Kd": 500.0, "zeta": 0.7, "alpha": pytest.approx(MODEL.alpha)}
    q = settled_angle(truth, graph, probe, settle=0.05)
    assert q == pytest.approx(DEFLECTION, rel=0.03)   # still Kd = 500
    print("static stiffness tau/q (N m/rad) at Kd = 50, 200, 500:", {k: round(v, 2) for k, v in measured.items()})


def step_response(t: np.ndarray, t0: float, q0: float, qf: float, wn: float, zeta: float) -> np.ndarray:
    """Output of M q'' + D q' + K q = K qf from rest at q0 for t >= t0 (zeta < 1)."""
    tau = np.maximum(t - t0, 0.0)
    wd = wn * math.sqrt(1.0 - zeta * zeta)
    phi = math.acos(zeta)
    return qf + (q0 - qf) * np.exp(-zeta * wn * tau) * np.sin(wd * tau + phi) / math.sqrt(1.0 - zeta * zeta)


@pytest.mark.background          # lockstep (start_loop): beside the wall-clock tests
def test_step_response_frequency_and_damping(graph: Graph, probe: Probe) -> None:
    """A 0.04 Kd N m load step (small enough for no motor to saturate), fitted with the step response of
    M q'' + D q' + Kd q = tau: its natural frequency and damping ratio, and the overshoot. Every SYNC applies
    the controller's answer to the sample of the SYNC before (the one-cycle delay the fit assumes)."""
    diag = probe.subscribe(DiagnosticArray, DIAGNOSTICS)
    truth, load = start_loop(graph, probe)
    diag.clear()                    # counted from here: the loop runs (not its start, before commands came)
    probe.wait_for(lambda: _has_driver_commands(diag), 10.0, "the driver's diagnostics", graph)
    start = driver_commands(diag)
    results = []
    for Kd in (50.0, 200.0, 500.0):
        if Kd != 50.0:
            assert probe.set_parameters(CONTROLLER, {"Kd": Kd})[0].successful
            wait_sim(truth, 0.3, graph)
        tau = 0.04 * Kd
        t_start = step_load(probe, load, truth, tau) - 0.02
        t_end = wait_sim(truth, 0.4, graph)
        t, q = output_angle(truth, t_start, t_end)
        ramp_load(probe, load, truth, tau, 0.0, 0.1)
        wait_sim(truth, 0.2, graph)
        wn_model = math.sqrt(Kd / MODEL.M)
        q_before = float(q[0])
        moved = np.nonzero(np.abs(q - q_before) > 0.01 * tau / Kd)[0]
        assert moved.size, "the output never moved"
        t_step = t[moved[0]] - 1e-3
        p0 = (t_step, q_before, tau / Kd + q_before, wn_model, 0.7)
        popt, _ = curve_fit(step_response, t, q, p0=p0, maxfev=20000)
        _, q0, _, wn, zeta = popt
        final = float(np.mean(q[t > t_step + 0.3]))
        overshoot = (float(np.max(q)) - final) / (final - q0)
        results.append((Kd, wn, wn_model, zeta, overshoot))
        assert wn == pytest.approx(wn_model, rel=0.05), f"Kd = {Kd}: wn {wn:.1f} rad/s, model {wn_model:.1f}"
        assert zeta == pytest.approx(0.7, abs=0.07), f"Kd = {Kd}: fitted zeta {zeta:.3f}"
        assert overshoot == pytest.approx(ideal_overshoot(0.7), abs=0.015), f"Kd = {Kd}: overshoot {overshoot:.3%}"
    commands = driver_commands(diag)
    on_time = int(commands["on_time"]) - int(start["on_time"])
    late = int(commands["late"]) - int(start["late"])
    print(f"driver: {on_time} commands on time, {late} late")
    assert on_time > 1000 and late <= 0.001 * on_time, f"{on_time} commands on time, {late} late"
    for Kd, wn, wn_model, zeta, overshoot in results:
        print(f"Kd = {Kd:g}: wn = {wn:.2f} rad/s (sqrt(Kd/M) = {wn_model:.2f}), zeta = {zeta:.3f}, "
              f"overshoot = {overshoot:.2%} (zeta 0.7: {ideal_overshoot(0.7):.2%})")


def _has_driver_commands(diag: Recorder) -> bool:
    return any(st.name == "can_motor_driver: commands" for m in diag.messages for st in m.status)


def driver_commands(diag: Recorder, part: str = "commands") -> dict[str, str]:
    """The values of the driver's newest diagnostic ``can_motor_driver: <part>`` (commands, cycle, safety)."""
    for msg in reversed(diag.messages):
        for status in msg.status:
            if status.name == f"can_motor_driver: {part}":
                return {kv.key: kv.value for kv in status.values}
    raise AssertionError(f"no {part} diagnostic from can_motor_driver")


def driver_follows(diag: Recorder) -> bool:
    """Whether the driver's newest safety status says it applies commands (not holding by itself)."""
    try:
        return driver_commands(diag, "safety").get("holding") == "False"
    except AssertionError:
        return False


def driver_figures(diag: Recorder) -> str:
    """The driver's timing as its newest diagnostics give it (for a failure message)."""
    out = []
    for part, keys in (("cycle", ("cycles", "missed_cycles", "late_tpdo", "period_p99_ms", "period_max_ms",
                                  "cpu_percent")),
                       ("commands", ("on_time", "late", "on_time_percent", "timeouts", "limited")),
                       ("safety", ("fault", "holding", "watchdog_late", "watchdog_missing", "watchdog_longest",
                                   "limit_latency_ms"))):
        try:
            values = driver_commands(diag, part)
        except AssertionError:
            continue
        out.append(f"{part}: " + ", ".join(f"{k} {values.get(k)}" for k in keys))
    return "; ".join(out) or "no driver diagnostics"


def switch_step(tau: float) -> np.ndarray:
    """|tau_Am| change if Kd jumped from 50 to 500 at the static pose under tau (what the ramp avoids)."""
    g50 = ImpedanceGains.from_targets(MODEL, 50.0, 0.7, 0.7)
    g500 = ImpedanceGains.from_targets(MODEL, 500.0, 0.7, 0.7)
    q, q1 = tau / 50.0, tau / g50.K1d
    tau_A2k = -MODEL.K_r * (q - q1) / MODEL.J2
    law = ImpedanceLaw(MODEL, g50)
    before = law.torque(q1, q, 0.0, 0.0, tau_A2k, tau, 0.0)
    law.set_gains(g500)
    return np.abs(law.torque(q1, q, 0.0, 0.0, tau_A2k, tau, 0.0) - before)


@pytest.mark.background          # lockstep (start_loop): beside the wall-clock tests
def test_live_Kd_change_is_bumpless(graph: Graph, probe: Probe) -> None:
    """Kd 50 -> 500 under a 2.5 N m load. Switching at once would step tau_Am by ~(21, 14) N m; over the
    0.25 s smoothstep each 1 ms step moves the gains by at most 1.5 x 1 ms / 0.25 s = 0.6 % of the change.
    Bound: no cycle-to-cycle command step above 5 % of the switch step plus the ripple before the change."""
    truth, load = start_loop(graph, probe)
    commands = probe.subscribe(JointState, RDJA.actuator_commands)
    tau = 2.5
    ramp_load(probe, load, truth, 0.0, tau, 0.1)
    t_quiet = wait_sim(truth, 0.3, graph)
    t_change = wait_sim(truth, 0.2, graph)
    assert probe.set_parameters(CONTROLLER, {"Kd": 500.0})[0].successful
    t_end = wait_sim(truth, 0.5, graph)
    msgs = [m for m in commands.messages if t_quiet <= stamp_to_seconds(m.header.stamp) <= t_end]
    stamps = np.array([stamp_to_seconds(m.header.stamp) for m in msgs])
    effort = np.array([read_joint_state(m, RDJA_ACTUATORS, require=("effort",)).effort for m in msgs])
    order = np.argsort(stamps)
    stamps, effort = stamps[order], effort[order]
    consecutive = np.diff(stamps) < 1.5e-3
    steps = np.abs(np.diff(effort, axis=0))
    ripple = steps[(stamps[1:] < t_change) & consecutive].max(axis=0)
    during = steps[(stamps[1:] >= t_change) & consecutive]
    assert len(during) > 400, f"only {len(during)} consecutive commands after the change"
    jump = switch_step(tau)
    bound = 0.05 * jump + ripple
    print(f"largest command step {during.max(axis=0)} N m (ripple before {ripple}), bound {bound}; "
          f"switching at once would step {jump}")
    assert np.all(jump > 10.0)
    assert np.all(during.max(axis=0) <= bound)
    q = settled_angle(truth, graph, probe, settle=0.05)
    assert q == pytest.approx(tau / 500.0, rel=0.05)


def test_start_hold_reference_stale_input_and_alpha(graph: Graph, probe: Probe) -> None:
    """The controller fed by the test: it holds the angle it starts at until a reference comes, then pulls
    towards it; when the samples stop, one zero command and an error diagnostic. A wrong alpha: no start."""
    wrong = graph.start("rdja_control", CONTROLLER, params={"alpha": 0.5}, name="impedance_controller")
    probe.wait_for(lambda: not wrong.alive(), 60.0, "the controller with a wrong alpha to exit")
    assert wrong.popen.returncode == 2
    assert "does not match the hardware" in wrong.output()
    graph.processes.remove(wrong)

    graph.start("rdja_control", CONTROLLER, params={"input_timeout": 0.2, "diagnostic_period": 0.2})
    commands = probe.subscribe(JointState, RDJA.actuator_commands)
    diag = probe.subscribe(DiagnosticArray, DIAGNOSTICS)
    pub_js = probe.publisher(JointState, RDJA.joint_states)
    pub_w = probe.publisher(WrenchStamped, RDJA.external_wrench)
    probe.wait_matched(pub_js, 20.0, graph)
    probe.wait_matched(pub_w, 20.0, graph)
    q = 0.01

    def feed(n: int) -> None:
        """n complete samples, each after the command for the one before (none lost from a keep-last queue)."""
        for _ in range(n):
            k = len(commands)
            stamp = probe.now()
            pub_w.publish(wrench_stamped(stamp, OUTPUT_FRAME))
            pub_js.publish(joint_state(stamp, RDJA_JOINTS, position=(q, q, 0.0, 0.0), velocity=(0.0,) * 4,
                                       effort=(0.0,) * 4))
            deadline = time.monotonic() + 2.0
            while len(commands) <= k and time.monotonic() < deadline:
                time.sleep(0.0005)

    # No reference yet: it holds the angle it found (zero torque at rest there) ...
    feed(20)
    probe.wait_for(lambda: len(commands) >= 10, 30.0, "commands for the first samples", graph, lambda: len(commands))
    holding = [_effort(m) for m in commands.messages]
    assert np.max(np.abs(holding)) < 1e-9
    # ... until a reference q_d = 0 arrives: then it pulls the joint back.
    ref = probe.publisher(JointState, RDJA.reference, qos.COMMAND_INPUT)
    probe.wait_matched(ref, 10.0, graph)
    ref.publish(joint_state(probe.now(), ("output",), position=(0.0,)))

    def efforts() -> list[list[float]]:
        return [_effort(m).tolist() for m in commands.messages]

    # The reference has reached the controller once a sample gets a pulling command.
    deadline = time.monotonic() + 10.0
    while not any(e[0] < -0.1 for e in efforts()):
        assert time.monotonic() < deadline, f"no pulling command after the reference: {efforts()[-3:]}"
        feed(1)
    commands.clear()
    feed(30)
    probe.wait_for(lambda: len(commands) > 10 and efforts()[-1] == [0.0, 0.0], 30.0,
                   "commands, then the zero command once the samples stopped", graph)
    pulling = [e for e in efforts() if e != [0.0, 0.0]]
    assert len(pulling) > 10 and all(e[0] < -0.1 for e in pulling)   # pulling the joint back to q_d = 0
    n = len(commands)
    t_n = time.monotonic()                            # and nothing after that, through two diagnostics
    probe.wait_for(lambda: sum(s.name.startswith(CONTROLLER) for m in diag.since(t_n) for s in m.status) >= 2, 30.0,
                   "two diagnostics of the controller after its zero command", graph)
    assert len(commands) == n, efforts()[n - 1:]

    def error_reported() -> bool:
        return any(s.name.startswith(CONTROLLER) and s.level == DiagnosticStatus.ERROR and "zero torque" in s.message
                   for m in diag.messages for s in m.status)
    probe.wait_for(error_reported, 30.0, "an error diagnostic for the stale input", graph)
