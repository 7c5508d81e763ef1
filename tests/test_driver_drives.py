"""can_motor_driver in wall clock with emulated drives that do only what CiA 402 obliges (hardware files with
``sim.drives`` profiles): a fault shown by the statusword alone, homing through ~/init (and the estimate it
makes right), the drives stopping by themselves when the master dies (their heartbeat consumer), and a
healthy bring-up that never reports an ERROR on /diagnostics. The test reads the CAN log and /diagnostics."""

from __future__ import annotations

import math
import re
import struct
import time
from pathlib import Path
from typing import Any

import pytest
import yaml
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rdja_faults import safety_message, status
from rdja_testing import Graph, Probe, Recorder
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from rdja_drivers.canlog import read_frames
from rdja_drivers.hardware import hardware_path, load_hardware
from rdja_msgs_py.conversions import joint_state
from rdja_msgs_py.names import DIAGNOSTICS, RDJA, RDJA_ACTUATORS
from rdja_msgs_py.node_support import DISCOVERY_WAIT

pytestmark = pytest.mark.system

NODE = "/can_motor_driver"
HOLDING = "holding position until the first command"


def hardware_file(tmp_path: Path, sim_drives: dict[str, Any], **drives: dict[str, Any]) -> Path:
    """nagai2011 with emulated drives of the profiles ``sim_drives`` and the drive entries changed by ``drives``."""
    data = yaml.safe_load(hardware_path("nagai2011").read_text())
    data["sim"]["drives"] = sim_drives
    for name, changes in drives.items():
        data["drives"][name].update(changes)
    path = tmp_path / "hardware.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    load_hardware(str(path))                       # (a file the driver takes)
    return path


def start_driver(graph: Graph, probe: Probe, **params: object) -> Recorder:
    """The simulated driver; its /diagnostics recorder, subscribed before it starts."""
    diag = probe.subscribe(DiagnosticArray, DIAGNOSTICS)
    graph.start("rdja_drivers", "can_motor_driver", params={"simulate": True, **params})
    return diag


def holding(diag: Recorder) -> bool:
    st = status(diag, "drive actuator2")
    return st is not None and st.message == "quick stop active" and safety_message(diag) == HOLDING


def call(probe: Probe, service: str) -> Any:
    return probe.call(Trigger, f"{NODE}/{service}", Trigger.Request(), timeout=30.0)


def value(st: DiagnosticStatus, key: str) -> str:
    return next(kv.value for kv in st.values if kv.key == key)


def test_a_healthy_bring_up_reports_no_error_on_diagnostics(graph: Graph, probe: Probe) -> None:
    """From the driver's first /diagnostics to the drives enabled and holding, every status is OK or WARN:
    while configure brings the bus up, the bus and the cycle say "configuring", not "bus down" (before, both
    were ERRORs for as long as the bring-up took)."""
    # the default look for a second driver: the probe sees the driver before its bring-up begins
    diag = start_driver(graph, probe, diagnostic_period=0.05, discovery_wait=DISCOVERY_WAIT)
    probe.wait_for(lambda: holding(diag), 60.0, "the drives enabled and holding", graph)
    time.sleep(0.2)
    messages = diag.messages
    assert len(messages) > 10
    errors = [(st.name, st.message) for m in messages for st in m.status if st.level == DiagnosticStatus.ERROR]
    assert not errors, errors
    configuring = [st.message for m in messages for st in m.status if st.name == "can_motor_driver: bus"
                   and st.level == DiagnosticStatus.WARN]
    print(f"{len(messages)} /diagnostics messages from the start on, none with an ERROR; the bus's WARNs: "
          f"{sorted(set(configuring))}")


def test_minimal_dictionary_drives_are_brought_up_in_wall_clock(graph: Graph, probe: Probe, tmp_path: Path) -> None:
    """Both drives with the minimal dictionary (PDO records to sub-index 2, no 0x607D, 0x605A fixed), one on
    the project's CANopen layer, one on canopen's LocalNode, no EDS named: the driver brings them up by what
    they answer, warns once per entry they lack, naming it and what is lost, reports no ERROR, and holds
    them enabled; a command moves the joint."""
    hw = hardware_file(tmp_path, {"actuator1": {"dictionary": "minimal"},
                                  "actuator2": {"dictionary": "minimal", "implementation": "canopen"}},
                       actuator1={"eds": None}, actuator2={"eds": None})
    diag = start_driver(graph, probe, hardware=str(hw), diagnostic_period=0.1)
    probe.wait_for(lambda: holding(diag), 60.0, "the drives enabled and holding", graph)
    driver = graph.processes[0]
    for drive in ("actuator1 (node 1)", "actuator2 (node 2)"):
        for entry in ("0x1400:5 (PDO 0x1400 event timer) (SDO abort 0x06090011: sub-index does not exist): no "
                      "RPDO deadline monitoring", "0x607D:1 (software position limit min) (SDO abort 0x06020000: "
                      "object does not exist): the drive has no software position limits"):
            assert driver.output().count(f"drive {drive}: it has no {entry}") == 1, (drive, entry)
    errors = [(st.name, st.message) for m in diag.messages for st in m.status if st.level == DiagnosticStatus.ERROR]
    assert not errors, errors
    pub = probe.publisher(JointState, RDJA.actuator_commands)
    probe.wait_matched(pub, 30.0, graph)
    states = probe.subscribe(JointState, RDJA.actuator_states)
    probe.wait_for(lambda: len(states) > 10, 20.0, "actuator states", graph)
    q0 = states.last().position[0]
    for _ in range(30):
        pub.publish(joint_state(probe.now(), RDJA_ACTUATORS, effort=(0.5, 0.0)))
        time.sleep(0.005)
    probe.wait_for(lambda: abs(states.last().position[0] - q0) > 0.01, 20.0, "the joint moved by the command",
                   graph)


def test_a_fault_shown_by_the_statusword_alone_latches_the_stop_in_wall_clock(graph: Graph, probe: Probe,
                                                                            tmp_path: Path) -> None:
    """Actuator 2 goes through Fault reaction active into Fault without an EMCY: the fault stop is an ERROR
    naming the drive, its statusword and, once the SDO read of 0x603F answers, its error code; the drive
    stays in Fault (the master never sends it a fault reset) until ~/recover."""
    hw = hardware_file(tmp_path, {"actuator2": {"fault": "reaction", "emcy": False}})
    log = tmp_path / "bus.log"
    diag = start_driver(graph, probe, hardware=str(hw), can_log=str(log), command_timeout=5.0)
    probe.wait_for(lambda: holding(diag), 60.0, "the drives enabled and holding", graph)
    t_fault = time.time()
    r = call(probe, "sim/actuator2/inject_fault")
    assert r.success, r.message

    probe.wait_for(lambda: "error code 0x2310 (continuous over-current)" in safety_message(diag), 20.0,
                   "the fault stop with the error code read by SDO", graph, lambda: safety_message(diag))
    message = safety_message(diag)
    # (the drive's state when that /diagnostics was sent: the code may answer within its 20 ms fault reaction)
    assert re.match(r"fault stop: drive actuator2 \(node 2\) faulted \(actuator2: fault( reaction active)?, "
                    r"statusword 0x[0-9A-F]{4}, error code 0x2310 \(continuous over-current\)\)", message), message
    drive = status(diag, "drive actuator2")
    assert drive.level == DiagnosticStatus.ERROR and drive.message in ("fault reaction active", "fault")
    assert value(drive, "error_code") == "0x2310 (continuous over-current)" and value(drive, "last_emcy") == "none"
    time.sleep(1.0)                                      # 50 fault reactions: still in Fault, the stop latched
    assert status(diag, "drive actuator2").message == "fault" and status(diag, "safety").level == DiagnosticStatus.ERROR
    assert status(diag, "drive actuator1").message == "switch on disabled"       # the fault reaction: limp
    t_recover = time.time()
    r = call(probe, "recover")
    assert r.success, r.message
    driver = graph.processes[0]
    assert "drive actuator2 (node 2): fault reaction active (statusword 0x" in driver.output()
    graph.stop()
    frames = read_frames(log)
    after = [f for f in frames if f.t > t_fault - 0.5]
    assert not [f for f in after if f.can_id == 0x082], "an EMCY from the drive that sends none"
    resets = [f.t for f in after if f.can_id == 0x302 and struct.unpack("<H", f.data)[0] == 0x80]
    assert resets and all(t > t_recover for t in resets), "a fault reset before ~/recover"
    reads = [f for f in after if f.can_id == 0x602 and f.data[0] == 0x40 and f.data[1:3] == b"\x3f\x60"]
    assert reads, "0x603F was not read"
    print(f"fault reset only after ~/recover, {t_recover - t_fault:.2f} s after the fault; 0x603F read by SDO")


def test_the_drives_stop_by_themselves_within_their_consumer_time_when_the_master_dies(graph: Graph, probe: Probe,
                                                                                   tmp_path: Path) -> None:
    """heartbeat_period 20 ms, factor 3: each drive watches the master's heartbeat (0x1016, 60 ms) and, once
    the master is killed, faults with a heartbeat event (EMCY 0x8130) within that time of its last one,
    before its RPDO deadline (250 ms, EMCY 0x8250) would."""
    log = tmp_path / "bus.log"
    diag = start_driver(graph, probe, can_log=str(log), heartbeat_period=0.02, heartbeat_factor=3.0)
    probe.wait_for(lambda: holding(diag), 60.0, "the drives enabled and holding", graph)
    time.sleep(0.3)
    r = call(probe, "sim/kill_master")
    assert r.success, r.message
    driver = graph.processes[0]
    probe.wait_for(lambda: all(f"(node {n}): EMCY 0x8130" in driver.output() for n in (1, 2)), 10.0,
                   "both drives' heartbeat EMCY", graph)
    graph.stop()
    frames = read_frames(log)
    beats = [f.t for f in frames if f.can_id == 0x77F]
    assert beats, "the master sent no heartbeat"
    t_last = beats[-1]
    consumer = 3.0 * 0.02
    for n in (1, 2):
        emcy = [(f.t, struct.unpack_from("<H", f.data)[0]) for f in frames if f.can_id == 0x080 + n and f.t > t_last]
        assert emcy and emcy[0][1] == 0x8130, emcy                        # the heartbeat, not the RPDO deadline
        waited = emcy[0][0] - t_last
        print(f"node {n}: EMCY 0x8130 {1e3 * waited:.1f} ms after the master's last heartbeat (consumer time "
              f"{1e3 * consumer:.0f} ms)")
        # the consumer time, plus the emulator's timer tick and a stall shorter than the simulation's STALL
        # (20 ms; a longer one moves the drives' timers on with it)
        assert consumer - 0.02 <= waited <= consumer + 0.02 + 0.002, waited


def test_init_homes_incremental_drives_and_then_the_estimate_is_the_true_one(graph: Graph, probe: Probe,
                                                                            tmp_path: Path) -> None:
    """Incremental encoders with random power-up offsets; actuator 1 homes on its current position (method 35,
    the joint at rest at 0), actuator 2 on its index pulse 0.3 rad on (method 34). Autostart refuses to
    enable the unhomed drives with a clear error; ~/init homes them and enables; then the spring deflection
    and the output angle the estimator computes are the ground truth's within a count."""
    cpr = 16384
    hw = hardware_file(
        tmp_path, {"actuator1": {"encoder": "incremental", "encoder_seed": 3},
                   "actuator2": {"encoder": "incremental", "encoder_seed": 4, "index_pulse": 0.3}},
        actuator1={"homing": {"method": 35, "offset": 0}},
        actuator2={"homing": {"method": 34, "offset": math.floor(0.3 / (2.0 * math.pi) * cpr), "speed_switch": 5.0,
                              "speed_zero": 5.0, "acceleration": 100.0, "timeout": 10.0}})
    diag = start_driver(graph, probe, hardware=str(hw))
    graph.start("rdja_control", "spring_deflection_estimator")
    joints = probe.subscribe(JointState, RDJA.joint_states)
    truth = probe.subscribe(JointState, RDJA.sim_ground_truth)
    driver = graph.processes[0]
    probe.wait_for(lambda: "is not homed" in driver.output(), 60.0, "autostart refusing the unhomed drives", graph)
    assert "drive actuator1 (node 1) is not homed (homing method 35 (0x6098)" in driver.output()
    probe.wait_for(lambda: status(diag, "drive actuator2") is not None
                   and value(status(diag, "drive actuator2"), "homing") == "not homed", 20.0, "not homed", graph)
    r = call(probe, "init")
    assert r.success, r.message
    assert "homed actuator1 (method 35" in driver.output() and "actuator2 (method 34" in driver.output()
    probe.wait_for(lambda: holding(diag), 30.0, "the drives enabled and holding", graph)
    n = len(joints)
    probe.wait_for(lambda: len(joints) > n + 300, 30.0, "the estimator's joint states", graph)
    names = list(joints.last().name)
    t_names = list(truth.last().name)
    count2 = 2.0 * math.pi / (cpr * 24.0)                       # one count of actuator 2's encoder, rad

    def at_rest() -> bool:
        """The held joint still over the last 0.2 s (the spring done recoiling from the index search): the
        two windows below, taken by arrival, then show the same pose."""
        window = [m.position[t_names.index("spring")] for m in truth.since(time.monotonic() - 0.2)]
        return len(window) > 20 and max(window) - min(window) < count2
    probe.wait_for(at_rest, 30.0, "the held joint at rest", graph)
    est = joints.since(time.monotonic() - 0.2)
    tru = truth.since(time.monotonic() - 0.2)
    spring_est = sorted(m.position[names.index("spring")] for m in est)[len(est) // 2]
    spring_true = sorted(m.position[t_names.index("spring")] for m in tru)[len(tru) // 2]
    out_est = sorted(m.position[names.index("output")] for m in est)[len(est) // 2]
    out_true = sorted(m.position[t_names.index("output")] for m in tru)[len(tru) // 2]
    count_out = 2.0 * math.pi / cpr * (1.0 / 3.0 / 60.0 + 2.0 / 3.0 / 24.0)    # J1 / N1 + J2 / N2 counts
    print(f"after homing: spring deflection {spring_est:+.6f} rad estimated, {spring_true:+.6f} rad true "
          f"(a count: {count2:.2e}); output {out_est:+.6f} / {out_true:+.6f} rad")
    assert abs(spring_est - spring_true) <= count2, (spring_est, spring_true)
    assert abs(out_est - out_true) <= count_out, (out_est, out_true)
    assert abs(spring_true) > 10 * count2                       # (the index search moved actuator 2)
