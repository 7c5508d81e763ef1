"""can_motor_driver when things go wrong, with real frames: stale commands, a drive's fault (EMCY), a dead
master, halt and recover; the test reads the CAN log and /diagnostics itself."""

from __future__ import annotations

import math
import struct
import threading
import time
from pathlib import Path
from typing import Any

import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rdja_faults import record, safety_message, status
from rdja_testing import Graph, Probe, without_repeats
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from rdja_drivers.canlog import LoggedFrame, read_frames
from rdja_msgs_py.conversions import joint_state
from rdja_msgs_py.names import DIAGNOSTICS, RDJA, RDJA_ACTUATORS

pytestmark = pytest.mark.system

NODE = "/can_motor_driver"
RPDO_TIMEOUT = 0.25            # s, rpdo_timeout of the nagai2011 hardware file
TORQUE_UNIT = 0.346e-3 * 60    # N m at actuator 1 per 0x6071 unit (rated torque 0.346 N m, N1 = 60)


def value(s: DiagnosticStatus | None, key: str) -> str:
    assert s is not None
    return next(kv.value for kv in s.values if kv.key == key)


def start(graph: Graph, probe: Probe, log: Path, **params: object) -> tuple[Any, Any]:
    """The simulated driver with its drives enabled, holding until the first command (the start-up hold):
    (its /diagnostics recorder, a command publisher matched to it)."""
    pub = probe.publisher(JointState, RDJA.actuator_commands)
    graph.start("rdja_drivers", "can_motor_driver", params={"simulate": True, "can_log": str(log), **params})
    diag = probe.subscribe(DiagnosticArray, DIAGNOSTICS)
    states = probe.subscribe(JointState, RDJA.actuator_states)
    probe.wait_matched(pub, 30.0, graph)
    probe.wait_for(lambda: status(diag, "drive actuator2") is not None
                   and status(diag, "drive actuator2").message == "quick stop active"
                   and safety_message(diag) == "holding position until the first command", 20.0,
                   "enabled drives holding until the first command", graph)
    # The cycle in its steady state (start-up work done): 300 states since the drives were enabled.
    n = len(states)
    probe.wait_for(lambda: len(states) >= n + 300, 30.0, "300 states of the running cycle", graph,
                   lambda: len(states) - n)
    return diag, pub


def commands_received(diag: Any) -> int:
    """Commands the driver has taken, by its latest diagnostics (0 before any)."""
    st = status(diag, "commands")
    return int(value(st, "commands")) if st is not None else 0


def target_torques(frames: list[LoggedFrame], node: int) -> list[tuple[float, int]]:
    return [(f.t, struct.unpack("<h", f.data)[0]) for f in frames if f.can_id == 0x200 + node]


def call(probe: Probe, service: str) -> Any:
    return probe.call(Trigger, f"{NODE}/{service}", Trigger.Request(), timeout=15.0)


def test_stale_commands_stop_the_torque_within_two_cycles(graph: Graph, probe: Probe, tmp_path: Path) -> None:
    log = tmp_path / "bus.log"
    diag, pub = start(graph, probe, log, command_timeout=0.05)
    # Every command a different torque (in 0x6071 units of 0.346 mN m x 60, alternating in sign so that the
    # joint barely moves and no speed or power limit changes what is sent), so the log shows when the last
    # one reached the bus.
    unit = 0.346e-3 * 60
    for k in range(40):
        pub.publish(joint_state(probe.now(), RDJA_ACTUATORS, effort=((-1) ** k * unit * (k + 1), 0.0)))
        t_published = time.time()
        time.sleep(0.004)
    t_after = time.monotonic()

    def timed_out() -> bool:
        for msg in diag.since(t_after):
            for st in msg.status:
                if st.name == "can_motor_driver: commands" and st.level == DiagnosticStatus.WARN:
                    return "command timeout" in st.message and int(value(st, "timeouts")) >= 1
        return False

    probe.wait_for(timed_out, 10.0, "the command timeout in /diagnostics", graph)
    graph.stop()
    frames = read_frames(log)
    sent = target_torques(frames, 1)
    nonzero = [(t, v) for t, v in sent if v != 0]
    assert nonzero
    last_value = nonzero[-1][1]
    t_first = next(t for t, v in sent if v == last_value)        # the last command's first RPDO1
    t_zero = next(t for t, v in sent if t > t_first and v == 0)  # the first zero after it
    syncs_late = [f.t for f in frames if f.can_id == 0x080 and t_first + 0.05 < f.t < t_zero]
    print(f"last command on the bus at {t_first:.4f}, zero torque {1e3 * (t_zero - t_first):.1f} ms later "
          f"({len(syncs_late)} SYNCs after the 50 ms timeout)")
    # Not before the timeout after the last command was published (received no earlier, one cycle of slack);
    # within command_timeout plus two cycles after it reached the bus (received no later).
    assert t_zero - t_published >= 0.05 - 0.0015
    assert len(syncs_late) <= 2
    assert all(v == 0 for t, v in sent if t_zero <= t)


def test_drive_fault_stops_the_others_and_recover_brings_them_back(graph: Graph, probe: Probe,
                                                                    tmp_path: Path) -> None:
    """Lockstep (with no controller answering, the SYNCs run at most lockstep_wait apart): the fault stop and
    the recovery are logic, and the wall-clock simulation can fall behind the bus on a loaded host for
    longer than the master gives a recovery (2 s). At most real time (``lockstep_rate`` 1): the test waits
    on the wall clock, and uncapped, on a quiet host, the limp actuator 1 coasted 2 pi rad in the 0.9 s
    before the recovery (5 s of simulated time, the command timeout gone by too) into its URDF limit, whose
    stop the recovery then could not clear."""
    log = tmp_path / "bus.log"
    diag, pub = start(graph, probe, log, command_timeout=5.0, lockstep=True, lockstep_wait=0.001,
                      lockstep_rate=1.0)
    pub.publish(joint_state(probe.now(), RDJA_ACTUATORS, effort=(0.1, 0.0)))
    probe.wait_for(lambda: commands_received(diag) >= 1, 10.0, "the command taken", graph)
    r = call(probe, "sim/actuator2/inject_fault")
    assert r.success, r.message
    t_fault = time.time()
    probe.wait_for(lambda: status(diag, "safety") is not None
                   and status(diag, "safety").level == DiagnosticStatus.ERROR, 10.0,
                   "the fault stop in /diagnostics", graph)
    assert "0x2310" in status(diag, "safety").message
    # fault_reaction limp (category 0): the other drive is powered off too
    probe.wait_for(lambda: status(diag, "drive actuator1").message == "switch on disabled"
                   and status(diag, "drive actuator2").message == "fault", 10.0, "the others stopped", graph)
    assert "0x2310" in value(status(diag, "drive actuator2"), "last_emcy")
    # Commands are ignored while the fault stop holds (taken, and then cycles with it: the drive states).
    n = commands_received(diag)
    pub.publish(joint_state(probe.now(), RDJA_ACTUATORS, effort=(0.3, 0.0)))
    probe.wait_for(lambda: commands_received(diag) > n, 10.0, "the command during the fault stop taken", graph)
    t_taken = time.monotonic()
    probe.wait_for(lambda: any(st.name == "can_motor_driver: drive actuator1" for m in diag.since(t_taken)
                               for st in m.status), 10.0, "diagnostics after the command", graph)
    t_recover = time.time()
    r = call(probe, "recover")
    assert r.success, r.message
    assert "holding position until a fresh command" in r.message, r.message
    # Enabled again, holding position until a fresh command; the next command releases the hold.
    probe.wait_for(lambda: "holding" in status(diag, "safety").message
                   and all(status(diag, f"drive {a}").message == "quick stop active" for a in RDJA_ACTUATORS),
                   10.0, "both drives holding after the recovery", graph)
    t_release = time.time()
    pub.publish(joint_state(probe.now(), RDJA_ACTUATORS, effort=(0.1, 0.0)))
    probe.wait_for(lambda: status(diag, "safety").level == DiagnosticStatus.OK
                   and status(diag, "drive actuator1").message == "operation enabled"
                   and status(diag, "drive actuator2").message == "operation enabled", 10.0,
                   "both drives following commands again", graph)
    # Halt quick-stops every drive until the next recover.
    assert call(probe, "halt").success
    probe.wait_for(lambda: all(status(diag, f"drive {a}").message == "quick stop active" for a in RDJA_ACTUATORS),
                   10.0, "halted drives", graph)
    assert call(probe, "recover").success
    graph.stop()
    frames = read_frames(log)
    emcy = [f for f in frames if f.can_id == 0x082 and struct.unpack_from("<H", f.data)[0] == 0x2310]
    assert len(emcy) == 1 and emcy[0].t >= t_fault - 1.0
    t_emcy = emcy[0].t
    cw1 = [(t, struct.unpack("<H", f)[0]) for t, f in ((f.t, f.data) for f in frames if f.can_id == 0x301)]
    cw2 = [(t, struct.unpack("<H", f)[0]) for t, f in ((f.t, f.data) for f in frames if f.can_id == 0x302)]
    # actuator1 got disable voltage (0x00) after the EMCY; on recover 0x06, 0x07, 0x0F, then the hold (0x02)
    # until the fresh command (0x0F).
    after1 = without_repeats([cw for t, cw in cw1 if t > t_emcy])     # (an unanswered controlword is repeated)
    assert after1[:6] == [0x00, 0x06, 0x07, 0x0F, 0x02, 0x0F], after1
    t_stop = next(t for t, cw in cw1 if t > t_emcy and cw == 0x00)
    t_held = next(t for t, cw in cw1 if t > t_recover and cw == 0x02)
    t_hold_end = next(t for t, cw in cw1 if t > t_held and cw == 0x0F)
    assert t_hold_end > t_release - 0.05
    print(f"actuator1 powered off {1e3 * (t_stop - t_emcy):.1f} ms after the EMCY of actuator2")
    sent_after = [abs(v) * TORQUE_UNIT for t, v in target_torques(frames, 1) if t_emcy <= t <= t_stop + 0.5]
    record("drive fault (EMCY 0x2310 on actuator2)", "limp (fault_reaction)", t_stop - t_emcy,
           max(sent_after, default=0.0), float("nan"), "the other drive off; zero torque while stopped")
    # actuator2: powered off at most (never reset before recover), then fault reset 0x80, 0x06, 0x07, 0x0F,
    # the hold 0x02, and 0x0F.
    after2 = without_repeats([cw for t, cw in cw2 if t > t_emcy and cw != 0x00])   # (0x00 re-arms a repeated 0x80)
    k = after2.index(0x80)
    assert set(after2[:k]) <= {0x06} and all(t > t_recover for t, cw in cw2 if cw == 0x80), after2
    assert after2[k:k + 6] == [0x80, 0x06, 0x07, 0x0F, 0x02, 0x0F], after2
    # While stopped, zero torque was sent to both (the 0.3 N m command changed nothing).
    stopped = [v for t, v in target_torques(frames, 1) if t_stop + 0.0015 < t < t_recover]
    assert stopped and set(stopped) == {0}


def test_dead_master_lets_the_drives_stop_by_themselves(graph: Graph, probe: Probe, tmp_path: Path) -> None:
    log = tmp_path / "bus.log"
    # The open-loop torque below runs the joint past its URDF limits within a second: the limits (their
    # own tests) would stop it; here the drives' own deadline monitoring is under test.
    diag, pub = start(graph, probe, log, command_timeout=10.0, enforce_limits=False)
    truth = probe.subscribe(JointState, RDJA.sim_ground_truth)
    tau = (0.2, 0.1)
    stop = threading.Event()

    def keep_commanding() -> None:
        while not stop.is_set():
            pub.publish(joint_state(probe.now(), RDJA_ACTUATORS, effort=tau))
            time.sleep(0.01)

    th = threading.Thread(target=keep_commanding, daemon=True)
    th.start()
    try:
        probe.wait_for(lambda: len(truth) > 0 and abs(truth.last().effort[0] - tau[0]) < 0.02, 10.0,
                       "the torque on the plant", graph)
        t_call = time.time()                  # the master dies after this ...
        r = call(probe, "sim/kill_master")
        assert r.success, r.message
        t_kill = time.time()                  # ... and before this (however long the call took)
        probe.wait_for(lambda: truth.last().effort[0] == 0.0 and truth.last().effort[1] == 0.0, 5.0,
                       "the drives to stop by themselves", graph)
        t_stop = next(t for t in (m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec for m in truth.messages
                                  if m.effort[0] == 0.0) if t > t_kill)
        print(f"drives stopped {1e3 * (t_stop - t_call):.0f} ms after the kill was asked for, "
              f"{1e3 * (t_stop - t_kill):.0f} ms after it was confirmed (RPDO timeout 250 ms)")
        q_out = [abs(m.position[2]) for m in truth.messages
                 if t_call <= m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec <= t_stop]
        record("master killed (~/sim/kill_master)", "drives' own RPDO timeout", t_stop - t_call,
               max(abs(tau[0]), abs(tau[1])), max(q_out, default=float("nan")),
               "> 0.5 x rpdo_timeout, torque 0 after it")
        assert t_stop - t_call > 0.5 * RPDO_TIMEOUT         # their own deadline monitoring, not a command
        probe.wait_for(lambda: status(diag, "bus").level == DiagnosticStatus.ERROR, 5.0,
                       "the dead cycle in /diagnostics", graph)
        # Both drives' own deadlines before the re-initialisation: their RPDO timers run apart by the time
        # between their last RPDO1s, and more after a stall of the simulation's clock thread (which moves
        # the drives' timers on by it), so the second may time out some ms after the first (on a loaded host
        # ~/init came 27 ms after the first and reset the second before it did).
        driver = graph.processes[0]
        probe.wait_for(lambda: all(f"(node {n}): EMCY 0x8250" in driver.output() for n in (1, 2)), 5.0,
                       "both drives' RPDO-timeout EMCY", graph)
        # ~/init brings the bus up again: the drives' RPDO-timeout faults are reset and they are enabled.
        t_init = time.time()
        r = call(probe, "init")
        assert r.success, r.message
        probe.wait_for(lambda: abs(truth.last().effort[0] - tau[0]) < 0.02, 10.0, "the torque back on", graph)
    finally:
        stop.set()
        th.join(1.0)
    graph.stop()
    frames = read_frames(log)
    dead = [f for f in frames if t_kill + 0.002 < f.t < t_init]
    assert not [f for f in dead if f.can_id in (0x080, 0x201, 0x202)], "the killed master kept sending"
    for n in (1, 2):
        codes = [struct.unpack_from("<H", f.data)[0] for f in dead if f.can_id == 0x080 + n]
        assert 0x8250 in codes, f"no RPDO-timeout EMCY from node {n}"


def test_bus_off_is_counted_and_the_bus_re_initialised_in_process_holding_until_a_fresh_command(
        graph: Graph, probe: Probe, tmp_path: Path) -> None:
    """A bus-off error frame (``~/sim/bus_off``): the driver counts it, re-initialises the bus in its own
    process (close, reopen, configure, enable), the drives then hold until a command arriving after it,
    and the joint (no load, open-loop zero torque) never moves more than a few mrad through it all."""
    log = tmp_path / "bus.log"
    diag, pub = start(graph, probe, log, command_timeout=1.0)
    truth = probe.subscribe(JointState, RDJA.sim_ground_truth)
    stop = threading.Event()

    def keep_commanding() -> None:
        while not stop.is_set():
            pub.publish(joint_state(probe.now(), RDJA_ACTUATORS, effort=(0.0, 0.0)))
            time.sleep(0.01)

    th = threading.Thread(target=keep_commanding, daemon=True)
    th.start()
    driver = graph.processes[0]
    try:
        probe.wait_for(lambda: len(truth) > 100, 10.0, "the ground truth", graph)
        q0 = float(truth.last().position[2])
        t_fault = time.time()
        r = call(probe, "sim/bus_off")
        assert r.success, r.message
        probe.wait_for(lambda: status(diag, "bus") is not None and int(value(status(diag, "bus"), "bus_off")) >= 1,
                       10.0, "the bus-off counted", graph)
        probe.wait_for(lambda: "bus re-initialised" in driver.output(), 20.0, "the bus re-initialised", graph)
        probe.wait_for(lambda: status(diag, "safety") is not None and status(diag, "safety").message == "no fault"
                       and status(diag, "drive actuator2").message == "operation enabled", 20.0,
                       "the drives following commands again", graph)
        time.sleep(0.5)
    finally:
        stop.set()
        th.join(1.0)
    assert driver.popen.poll() is None                        # recovered in-process
    out = driver.output()
    # the re-enabled drives held until a command that arrived after the re-initialisation released them
    assert out.index("bus lost (bus-off)") < out.index("a fresh command after the recovery")
    t_back = time.time()
    graph.stop()
    q = [float(m.position[2]) for m in truth.messages
         if m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec > t_fault]
    moved = max(abs(x - q0) for x in q)
    print(f"bus-off: re-initialised and following again within {1e3 * (t_back - t_fault):.0f} ms (wall, incl. 0.5 s "
          f"of waiting); output moved {1e3 * moved:.2f} mrad")
    record("bus-off (~/sim/bus_off), no load", "bus re-initialised in-process, hold", math.nan, 0.0,
           max(abs(x) for x in q), f"counted, same process, held then released; moved < 5 mrad ({1e3 * moved:.2f})")
    assert moved < 0.005
