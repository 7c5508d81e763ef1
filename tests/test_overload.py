"""A load the motors cannot hold, in wall clock on the composed stack (as tests/test_composed.py starts it).

150 N m and 500 N m on the output (1.5 and 5 times the URDF effort limit; actuator 1 holds at most
41.52 N m / J1 = 124.6 N m there): the joint runs away however the drives brake, and ends on the simulated
plant's mechanical end stop, ``end_stop_margin`` beyond the output's URDF limit. Bounds from the stop's
stiffness K: at rest on it the output is pressed in by at most tau_E / K (the drives, holding, only push
back); on the way the deepest it gets is bounded by the energy the load puts in, 0.5 K d^2 <= tau_E (q_stop
- q_0 + d) (the springs and the contact's damping only take energy out, the drives brake). The driver reports
the overload as an ERROR naming the torque; ``~/recover`` refuses to enable while a joint is beyond its
limits and leaves the drives limp; the way back is by hand (the test's "hand": a damped guide on
``sim/external_wrench`` that takes the output back at 0.5 rad/s), then ``~/recover`` enables, and the
controller takes the joint over where it is held.
"""

from __future__ import annotations

import math
import re
import threading
import time

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from rdja_faults import record, safety_message, status
from rdja_testing import Graph, Probe, Recorder, wait_sim
from std_srvs.srv import Trigger
from test_composed import start_composed
from test_control_impedance import apply_load, ramp_load, send_until_applied, step_load

from rdja_description.joint_limits import read_joint_limits
from rdja_description.params import load_rdja
from rdja_description.rdja.model import RdjaModel
from rdja_drivers.hardware import RdjaSimSpec, load_hardware
from rdja_msgs_py.conversions import stamp_to_seconds
from rdja_msgs_py.names import DIAGNOSTICS

pytestmark = pytest.mark.system

MODEL = RdjaModel.from_params(load_rdja("nagai2011"))
LIMITS = read_joint_limits(load_rdja("nagai2011").urdf)
_SIM = load_hardware("nagai2011").sim
assert isinstance(_SIM, RdjaSimSpec)
SIM: RdjaSimSpec = _SIM
#: The output's end stop (rad) and its contact stiffness (N m/rad), as the simulated plant has them.
Q_STOP = float(LIMITS["output"].upper or math.pi) + SIM.end_stop_margin
K_STOP = SIM.end_stop_stiffness
RECOVER = "/can_motor_driver/recover"


def rows(truth: Recorder, t0: float, t1: float = math.inf) -> np.ndarray:
    """Ground truth with stamps in [t0, t1] as rows (t, q_A1, q_A2, q, q')."""
    out = []
    for m in truth.messages:
        t = stamp_to_seconds(m.header.stamp)
        if t0 <= t <= t1:
            out.append((t, m.position[0], m.position[1], m.position[2], m.velocity[2]))
    return np.array(sorted(out)).reshape(-1, 5)


class Hand(threading.Thread):
    """A hand on the output: a damped guide towards ``target`` at most ``speed`` rad/s, as torque on the
    simulated plant's ``sim/external_wrench`` every 2 ms from its ground truth (at most ``grip`` N m). Its
    damping over the output inertia, 0.2 / 1.2e-2 = 17 1/s, keeps it stable with the 10-50 ms a loaded host
    adds between a ground-truth sample and the torque answering it."""

    def __init__(self, probe: Probe, load: object, truth: Recorder, target: float, speed: float = 0.5,
                 damping: float = 0.2, grip: float = 5.0) -> None:
        super().__init__(daemon=True)
        self.probe, self.load, self.truth = probe, load, truth
        self.target, self.speed, self.damping, self.grip = target, speed, damping, grip
        self.done = threading.Event()

    def run(self) -> None:
        while not self.done.is_set():
            m = self.truth.last()
            q, v = float(m.position[2]), float(m.velocity[2])
            v_ref = max(-self.speed, min(self.speed, -5.0 * (q - self.target)))
            tau = max(-self.grip, min(self.grip, -self.damping * (v - v_ref)))
            apply_load(self.probe, self.load, tau)
            time.sleep(0.002)

    def release(self) -> None:
        self.done.set()
        self.join(2.0)


def call(probe: Probe, service: str) -> Trigger.Response:
    return probe.call(Trigger, service, Trigger.Request(), timeout=30.0)


@pytest.mark.parametrize("tau", [150.0, 500.0])
def test_a_load_the_motors_cannot_hold_ends_on_the_end_stop_is_reported_and_the_joint_comes_back_by_hand(
        graph: Graph, probe: Probe, tau: float) -> None:
    diag = probe.subscribe(DiagnosticArray, DIAGNOSTICS)
    truth, load = start_composed(graph, probe, lockstep=False)
    q0 = float(truth.last().position[2])
    t_load = step_load(probe, load, truth, tau)
    wait_sim(truth, 1.0, graph)
    a = rows(truth, t_load)
    assert len(a) > 300, f"only {len(a)} ground-truth samples in the second under the load"
    peak = float(np.max(np.abs(a[:, 3])))
    depth = (tau + math.sqrt(tau**2 + 2.0 * K_STOP * tau * (Q_STOP - q0))) / K_STOP    # the energy bound
    rest = a[a[:, 0] > a[-1, 0] - 0.3]
    q_rest = float(np.mean(rest[:, 3]))
    print(f"{tau} N m: peak q {peak:.4f} rad (bound {Q_STOP + depth:.4f}), at rest {q_rest:.4f} rad (bound "
          f"{Q_STOP + tau / K_STOP:.4f}), q' {np.mean(np.abs(rest[:, 4])):.3g} rad/s; {safety_message(diag)}")
    assert Q_STOP < peak <= Q_STOP + depth                           # it met the stop, and the stop held
    assert Q_STOP <= q_rest <= Q_STOP + tau / K_STOP + 1e-3          # on the stop, pressed in by <= tau / K
    assert float(np.max(np.abs(rest[:, 4]))) < 1.0                    # at rest there (it turned 1348 rad/s)

    # The ERROR names the overload and the torque
    probe.wait_for(lambda: "overload:" in safety_message(diag), 10.0, "the overload on /diagnostics", graph,
                   lambda: safety_message(diag))
    s = status(diag, "safety")
    assert s.level == b"\x02", s                                     # ERROR
    assert "actuator1 holds" in s.message and "41.52 N m" in s.message and "more than 124.6 N m" in s.message
    assert any("overload: actuator1 holds" in line for line in graph.processes[0].output().splitlines()
               if "ERROR" in line)

    # ~/recover refuses while beyond the limits, and leaves the drives limp; the load still pressing, the
    # joint stays on the stop
    r = call(probe, RECOVER)
    assert not r.success, r.message
    assert r.message.startswith("refused: ") and re.search(r"output at \+3\.\d+ rad is beyond its limit \+3\.1416 rad",
                                                         r.message), r.message
    assert "ready to switch on" in r.message and "by hand" in r.message
    t_limp = wait_sim(truth, 0.3, graph)
    limp = rows(truth, t_limp - 0.2)
    assert Q_STOP <= float(np.mean(limp[:, 3])) <= Q_STOP + tau / K_STOP + 1e-3

    # The way back: the load taken off (over a second: the end stop, pressed in by tau / K, gives its
    # energy back slowly) and the joint moved back by hand; then ~/recover enables, holding
    ramp_load(probe, load, truth, tau, 0.0, 1.0)
    target = 1.0
    hand = Hand(probe, load, truth, target)
    hand.start()
    try:
        probe.wait_for(lambda: abs(float(truth.last().position[2]) - target) < 0.02
                       and abs(float(truth.last().velocity[2])) < 0.05, 30.0, "the hand's way back", graph,
                       lambda: f"q = {truth.last().position[2]:.4f} rad, q' = {truth.last().velocity[2]:.3f} rad/s")
        r = call(probe, RECOVER)
        assert r.success, r.message
        assert "re-enabled" in r.message, r.message
        t_rec = stamp_to_seconds(truth.last().header.stamp)
    finally:
        hand.release()
    apply_load(probe, load, 0.0)
    send_until_applied(probe, load, truth, 0.0)
    probe.wait_for(lambda: safety_message(diag) == "no fault", 10.0, "the controller in charge again", graph,
                   lambda: safety_message(diag))
    t_end = wait_sim(truth, 1.0, graph)
    after = rows(truth, t_rec, t_end)
    moved = float(np.max(np.abs(after[:, 3] - target)))
    print(f"{tau} N m: recovered at {after[0, 3]:.4f} rad; over the next {t_end - t_rec:.2f} s the output moved "
          f"{1e3 * moved:.1f} mrad; {safety_message(diag)}")
    # held where the hand left it: the spring's ringing (undamped while the drives were limp: up to the released
    # actuator-2 torque over K_r, 16.6 / 444 rad of q_A2, 25 mrad at the output) plus what the hand left
    assert moved < 0.05 and float(np.max(np.abs(after[:, 1]))) < 2.0 * math.pi
    record(f"overload {tau:g} N m on the output (composed, wall clock)", "hold, end stop, limp, by hand",
           math.nan, math.nan, peak, f"|q| <= stop + energy bound ({Q_STOP + depth:.3f} rad), at rest <= stop + "
           f"tau/K ({Q_STOP + tau / K_STOP:.4f})")
