"""Stalls of the composed process in wall clock: the whole RDJ-DA loop (``composed_stack``) SIGSTOPped under
a load, as a host that does not schedule it does.

The driver's cycle, the estimator and the controller stop together, and so does the simulated plant (it
runs in the cycle's thread): when the process runs again, the SYNC after the stall finds the last command
stale (0.3 s and 2 s are beyond the 0.1 s command timeout) and the drives ran it open loop for the whole
stall. Such a stall of at least ``watchdog_stop_cycles`` (20) SYNCs latches the timing watchdog's stop
with the hold reaction (quick stop: the drives' own position loops), whatever the freshness of the next
command; the joint stays where the stop found it (5 N m on the output at Kd = 50 N m/rad, q = tau / Kd
= 0.1 rad, plus what the stall's open loop moved it), and only ``~/recover`` hands it back to the
controller. (The command timeout's hold alone
ended by itself with the next fresh command, and the equilibrium moved to 0.211 rad and stayed.)
"""

from __future__ import annotations

import os
import re
import signal
import time

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rdja_faults import record, safety_message, status
from rdja_testing import Graph, Probe, Recorder
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger
from test_composed import settled, start_composed
from test_control_impedance import driver_figures, ramp_load

from rdja_msgs_py.conversions import stamp_to_seconds
from rdja_msgs_py.names import DIAGNOSTICS

pytestmark = pytest.mark.system

TAU = 5.0                 # N m on the output
KD = 50.0                 # N m/rad: q = tau / Kd = 0.1 rad
T = 1e-3                  # s, SYNC period
#: How far the held joint may move once the hold has settled, rad: the drives' 40 Hz quick-stop hold
#: (sim/simulated_hardware.py HOLD_BANDWIDTH) keeps the motors where the stop found them, and the output
#: settles on its springs where the 5 N m leaves it; a joint released to the controller again moved by
#: 111 mrad (0.100 rad to 0.211 rad).
HELD = 0.005
#: How far the stall's open loop may have moved the joint before the stop, rad. Through the stall the plant
#: integrates up to 0.25 s (sim.sim_clock.MAX_CATCH_UP) of the last command, a torque balanced against the
#: load up to the controller's damping of the moment: an imbalance of d tau on the output's inertia
#: (M = 1.2e-2 kg m^2, eq. 15) moves it 0.5 d tau / M t^2 = 2.6 rad per N m in 0.25 s (a few mN m: 10 mrad), and
#: drives gone limp under the 5 N m would let it run 13 rad.
OPEN_LOOP = 0.05
#: s of simulated time after the stall before the hold is judged: through the stall the drives applied the
#: last command open loop (what no driver can help; the plant integrates up to 0.25 s of it), and the output
#: rings on its springs (about 146 rad/s) until the hold has damped it.
SETTLE = 0.3


def _output(m: JointState) -> float:
    """The true output angle of a ground-truth message, rad."""
    return float(m.position[list(m.name).index("output")])


def _following(diag: Recorder) -> bool:
    """Whether the driver's newest safety status says the drives follow commands (no stop, no hold)."""
    s = status(diag, "safety")
    return s is not None and s.message == "no fault"


def _fault(diag: Recorder) -> str:
    s = status(diag, "safety")
    return "" if s is None else {kv.key: kv.value for kv in s.values}.get("fault", "")


def _follow(probe: Probe, graph: Graph, diag: Recorder) -> None:
    """Until the drives follow commands: a stop the host's own stall caused first is recovered."""
    for _ in range(5):
        probe.wait_for(lambda: _following(diag) or _fault(diag) not in ("", "none"), 20.0,
                       "the drives following commands", graph, lambda: safety_message(diag))
        if _following(diag):
            return
        print(f"a stop before the stall (the host's): {_fault(diag)}")
        assert probe.call(Trigger, "/can_motor_driver/recover", Trigger.Request(), timeout=20.0).success
        probe.wait_for(lambda: "fault stop" not in safety_message(diag), 10.0, "the recovery", graph)
    raise AssertionError(f"the host stopped the loop five times: {safety_message(diag)}")


@pytest.mark.parametrize("stall", [0.3, 2.0])
def test_a_stall_of_the_composed_process_latches_the_watchdog_stop_and_holds_the_joint(
        graph: Graph, probe: Probe, stall: float) -> None:
    diag = probe.subscribe(DiagnosticArray, DIAGNOSTICS)
    truth, load = start_composed(graph, probe, lockstep=False, Kd=KD)
    proc = graph.processes[-1]
    ramp_load(probe, load, truth, 0.0, TAU, 0.6)
    _follow(probe, graph, diag)
    q_loaded, _, _ = settled(truth, graph, probe, settle=0.6, window=0.3)
    _follow(probe, graph, diag)
    assert q_loaded == pytest.approx(TAU / KD, rel=0.1), f"q = {q_loaded:.4f} rad under {TAU} N m at Kd = {KD}"
    before = truth.since(time.monotonic() - 0.2)
    os.killpg(proc.popen.pid, signal.SIGSTOP)     # the whole process: cycle, loop and plant
    time.sleep(stall)
    os.killpg(proc.popen.pid, signal.SIGCONT)
    t_cont = time.monotonic()
    q_before = [_output(m) for m in before]
    assert len(q_before) > 20, f"{len(q_before)} ground-truth samples in the 0.2 s before the stall"
    q0 = float(np.mean(q_before))
    probe.wait_for(lambda: "timing watchdog" in _fault(diag), 10.0, "the watchdog's stop", graph,
                   lambda: f"{safety_message(diag)}; {driver_figures(diag)}")
    fault = _fault(diag)
    s = status(diag, "safety")
    assert s is not None and s.level == DiagnosticStatus.ERROR, s
    never_sent = re.search(r"the last (\d+) never sent: the driver's cycle stalled \d+ SYNCs, ([\d.]+) s", fault)
    assert never_sent is not None, fault                          # the stall named in SYNCs and seconds
    assert int(never_sent[1]) >= 0.9 * stall / T and float(never_sent[2]) >= 0.9 * stall, fault
    # held, and no release by itself: 1.5 s of fresh commands from the controller after the stall
    time.sleep(1.5)
    # the samples of the plant after the stall (by their stamps: some from before it arrive after it)
    after_stall = [(stamp_to_seconds(m.header.stamp), _output(m)) for m in truth.since(t_cont)]
    last = max(stamp_to_seconds(m.header.stamp) for m in before)       # the plant's time at the stall
    after_stall = [(t, q) for t, q in after_stall if t > last + 0.5 * stall]
    assert len(after_stall) > 300, f"{len(after_stall)} ground-truth samples after the stall"
    t_first = min(t for t, _ in after_stall)
    q_open = np.array([q for t, q in after_stall if t < t_first + SETTLE])
    q_held = np.array([q for t, q in after_stall if t >= t_first + SETTLE])
    assert len(q_held) > 100, f"{len(q_held)} ground-truth samples of the hold"
    q_stop = float(np.mean(q_held))                    # where the stop left it, its springs settled
    moved = float(np.max(np.abs(q_held - q_stop)))
    lurch = float(np.max(np.abs(q_open - q0))) if len(q_open) else 0.0
    statuses = [m for m in diag.messages if any(x.name == "can_motor_driver: safety" for x in m.status)]
    after = [x for m in statuses for x in m.status if x.name == "can_motor_driver: safety"
             and {kv.key: kv.value for kv in x.values}.get("fault") == fault]
    assert after and all(x.level == DiagnosticStatus.ERROR for x in after[-3:]), safety_message(diag)
    assert _fault(diag) == fault, f"released by itself: {safety_message(diag)}"
    drives = [status(diag, f"drive {name}") for name in ("actuator1", "actuator2")]
    assert all(d is not None and d.message == "quick stop active" for d in drives), [d and d.message for d in drives]
    print(f"composed stall {stall} s under {TAU} N m: q {1e3 * q0:.2f} mrad before; {1e3 * lurch:.2f} mrad away "
          f"after the stall's open loop, held at {1e3 * q_stop:.2f} mrad within {1e3 * moved:.2f} mrad from "
          f"{1e3 * SETTLE:.0f} ms on; {fault}; {driver_figures(diag)}")
    record(f"composed process stalled (SIGSTOP {stall} s; {TAU} N m)", "hold", float("nan"), float("nan"),
           float(np.max(np.abs(q_held))), f"watchdog stop latched; held within {1e3 * HELD:.0f} mrad of where the "
           f"stop left it ({1e3 * moved:.2f}; {1e3 * abs(q_stop - q0):.1f} from the pose before, through the "
           f"open loop); no release until ~/recover")
    assert moved < HELD, f"the held joint moved {1e3 * moved:.2f} mrad about {1e3 * q_stop:.2f} mrad ({fault})"
    assert abs(q_stop - q0) < OPEN_LOOP, (f"held at {1e3 * q_stop:.2f} mrad, {1e3 * abs(q_stop - q0):.1f} mrad from "
                                          f"{1e3 * q0:.2f} before the stall ({fault})")
    # only ~/recover releases it
    r = probe.call(Trigger, "/can_motor_driver/recover", Trigger.Request(), timeout=20.0)
    assert r.success, r.message
    probe.wait_for(lambda: _fault(diag) == "none", 10.0, "the stop cleared by ~/recover", graph,
                   lambda: safety_message(diag))
