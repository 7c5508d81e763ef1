"""can_motor_driver on the simulated bus, seen frame by frame: the test decodes the logged CAN frames
itself (CiA 301/402 by hand) for the bring-up, the cycle, malformed commands and SIGINT."""

from __future__ import annotations

import itertools
import math
import struct
import time
from pathlib import Path

import pytest
from diagnostic_msgs.msg import DiagnosticArray
from rdja_testing import Graph, Probe, Recorder, without_repeats
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from rdja_description.params import load_rdja
from rdja_drivers.canlog import LoggedFrame, log_bus_load, read_frames
from rdja_msgs_py.conversions import joint_state
from rdja_msgs_py.names import DIAGNOSTICS, RDJA, RDJA_ACTUATORS

pytestmark = pytest.mark.system

#: s: how far the simulated drives' answers may trail the SYNCs on a loaded host.
ANSWER_LAG = 0.3

NODES = (1, 2)                 # nagai2011 hardware file: actuator1, actuator2
SYNC = 0x080
RATED = 0.346                  # N m, rated torque of both drives (0x6071 unit: 1/1000 of it)


def controlwords(frames: list[LoggedFrame], node: int) -> list[tuple[float, int]]:
    """(time, controlword) of RPDO2 (0x300 + id, 2 bytes) frames."""
    return [(f.t, struct.unpack("<H", f.data)[0]) for f in frames if f.can_id == 0x300 + node]


def syncs(frames: list[LoggedFrame]) -> list[float]:
    return [f.t for f in frames if f.can_id == SYNC and not f.data]


def wait_states(probe: Probe, graph: Graph, topic: str, n: int) -> Recorder:
    rec = probe.subscribe(JointState, topic)
    probe.wait_for(lambda: len(rec) >= n, 40.0, f"{n} messages on {topic}", graph)
    return rec


def _patient_hardware(tmp_path: Path) -> Path:
    """The nagai2011 hardware file with a 2 s RPDO deadline (0.25 s in the file): a loaded host that keeps
    the driver's cycle from running for 0.25 s makes the drives stop themselves (EMCY 0x8250, what the
    deadline is for, tests/test_driver_faults.py), which would change the SIGINT sequence this test reads."""
    import shutil

    import rdja_drivers

    config = Path(rdja_drivers.__file__).resolve().parent / "config"
    text = (config / "nagai2011.yaml").read_text()
    assert "rpdo_timeout: 0.25" in text
    hw = tmp_path / "nagai2011_patient.yaml"
    hw.write_text(text.replace("rpdo_timeout: 0.25", "rpdo_timeout: 2.0"))
    shutil.copy(config / "cia402_generic.eds", tmp_path / "cia402_generic.eds")
    return hw


def _unanswered(diag: Recorder) -> int | None:
    """The SYNCs the simulation took up too late to answer, from its latest status (None before one)."""
    for msg in reversed(diag.messages):
        for st in msg.status:
            if st.name.endswith(": simulation"):
                values = {kv.key: kv.value for kv in st.values}
                return int(values["syncs_unanswered_late"])
    return None


def test_bring_up_cycle_and_sigint_seen_on_the_bus(graph: Graph, probe: Probe, tmp_path: Path) -> None:
    log = tmp_path / "bus.log"
    diag = probe.subscribe(DiagnosticArray, DIAGNOSTICS)
    node = graph.start("rdja_drivers", "can_motor_driver",
                       params={"simulate": True, "can_log": str(log), "hardware": str(_patient_hardware(tmp_path))})
    states = wait_states(probe, graph, RDJA.actuator_states, 1500)
    probe.wait_for(lambda: _unanswered(diag) is not None, 10.0, "the simulation's status", graph)
    t_diag = time.time()
    unanswered = _unanswered(diag)
    assert unanswered is not None
    last = states.last()
    assert list(last.name) == list(RDJA_ACTUATORS)
    assert len(last.position) == len(last.velocity) == len(last.effort) == 2
    assert node.interrupt() == 0, node.output()[-3000:]
    # In the order the frames were on the bus (the log holds them as the master received them; its own
    # frames come back through its receive queue, after an answer that was quicker).
    frames = sorted(read_frames(log), key=lambda f: f.t)

    # NMT: enter pre-operational (0x80) then start (0x01) for each node, before any SYNC.
    nmt = [(f.t, f.data[0], f.data[1]) for f in frames if f.can_id == 0x000]
    first_sync = syncs(frames)[0]
    for n in NODES:
        pre = [t for t, c, i in nmt if c == 0x80 and i == n]
        start = [t for t, c, i in nmt if c == 0x01 and i == n]
        assert pre and start and pre[0] < start[0] < first_sync, nmt
    # SDO expedited download (0x2F: 1 byte) of 0x6060:00 = 10 (cyclic synchronous torque), confirmed (0x60).
    for n in NODES:
        req = [f for f in frames if f.can_id == 0x600 + n and f.data[:4] == bytes([0x2F, 0x60, 0x60, 0x00])]
        assert len(req) == 1 and req[0].data[4] == 10
        resp = [f for f in frames if f.can_id == 0x580 + n and f.data[:4] == bytes([0x60, 0x60, 0x60, 0x00])
                and f.t >= req[0].t]
        assert resp, f"no SDO confirmation of 0x6060 from node {n}"
        # The mapping: RPDO1 = 0x6071 (16 bit), TPDO1 = 0x6041, 0x6064, 0x6077.
        rmap = [struct.unpack("<I", f.data[4:])[0] for f in frames if f.can_id == 0x600 + n
                and f.data[:4] == bytes([0x23, 0x00, 0x16, 0x01])]
        assert rmap == [0x60710010]
        tmap = [(f.data[3], struct.unpack("<I", f.data[4:])[0]) for f in frames if f.can_id == 0x600 + n
                and f.data[0] == 0x23 and f.data[1:3] == bytes([0x00, 0x1A]) and f.data[3] >= 1]
        assert tmap == [(1, 0x60410010), (2, 0x60640020), (3, 0x60770010)]

    # The CiA 402 state machine: shutdown, switch on, enable operation, then quick stop: no command comes,
    # so the drives hold position (the start-up hold, stop_reaction hold); on SIGINT shutdown, disable
    # voltage (the master repeats a controlword a drive has not confirmed yet: the same sequence).
    for n in NODES:
        cws = without_repeats([cw for _, cw in controlwords(frames, n)])
        assert cws[:4] == [0x06, 0x07, 0x0F, 0x02], cws
        assert cws[-2:] == [0x06, 0x00], cws
    # Enabled: from the enable operation controlword of every drive to the first controlword of the shut-down.
    t_enabled = max(next(t for t, cw in controlwords(frames, n) if cw == 0x0F) for n in NODES)
    t_disable = min(next(t for t, cw in reversed(controlwords(frames, n)) if cw == 0x0F) for n in NODES)
    # (from the hold, quick stop active, the shut-down begins with disable voltage: transition 12)
    t_disable = min(t for n in NODES for t, cw in controlwords(frames, n) if cw in (0x00, 0x06) and t > t_disable)

    # Steady cycle: per SYNC one RPDO1 to every drive, sent before the SYNC, and one TPDO1 from every drive
    # answering it (on a loaded host an answer may come after the next SYNC, never twice nor skipped).
    sy = [t for t in syncs(frames) if t_enabled < t < t_disable]
    assert len(sy) > 1000
    steady = [f for f in frames if sy[0] <= f.t <= sy[-1]]
    exact = 0
    rpdo_ok = 0
    for a, b in itertools.pairwise(sy):
        window = [f.can_id for f in steady if a < f.t < b]
        rpdo_ok += all(window.count(0x200 + n) == 1 for n in NODES)
        exact += all(window.count(0x180 + n) == 1 and window.count(0x200 + n) == 1 for n in NODES)
    print(f"{exact} of {len(sy) - 1} SYNC intervals hold exactly one RPDO1 and one TPDO1 per drive")
    assert rpdo_ok == len(sy) - 1
    # From the first SYNC on (the drives are operational from NMT start), the k-th TPDO1 of a drive comes
    # after the k-th SYNC, and every SYNC has had its answer, but for those sent in the last ANSWER_LAG s
    # before a drive's last answer or after it, and those the simulation took up too late to answer (its
    # status counts them, syncs_unanswered_late; SimulatedHardware.MAX_LAG): the simulated drives answer in
    # a thread of their own, which a loaded host can hold back.
    for n in NODES:
        n_sync = n_tpdo = 0
        for f in frames:
            if f.can_id == SYNC and not f.data:
                n_sync += 1
            elif f.can_id == 0x180 + n:
                n_tpdo += 1
                assert n_tpdo <= n_sync, f"node {n}: TPDO1 number {n_tpdo} before SYNC number {n_tpdo}"
        t_last = max(f.t for f in frames if f.can_id == 0x180 + n)
        t_cut = min(t_last - ANSWER_LAG, t_diag - 0.5)      # (taken up by the simulation before its status)
        due = sum(1 for f in frames if f.can_id == SYNC and not f.data and f.t < t_cut)
        assert n_tpdo >= due - unanswered, (
            f"node {n}: {n_tpdo} TPDO1s for {due} SYNCs sent before {t_last - t_cut:.2f} s ahead of its last, "
            f"{unanswered} of them taken up too late to answer")
        print(f"node {n}: {n_sync} SYNCs, {n_tpdo} TPDO1s ({n_sync - n_tpdo} unanswered: {unanswered} taken up "
              "too late, the rest at the end)")
    # While enabled the statuswords say quick stop active (0x6F mask 0x07): holding until a first command,
    # after at most a few SYNCs of switched on (0x23, the enable on its way) and of operation enabled (0x27)
    # while the quick stop goes out.
    for n in NODES:
        sws = [struct.unpack_from("<H", f.data)[0] & 0x6F for f in frames
               if f.can_id == 0x180 + n and sy[0] < f.t < sy[-1]]
        switching = next((i for i, sw in enumerate(sws) if sw != 0x23), len(sws))
        assert switching <= 20, f"node {n}: {switching} TPDO1s still switched on after enable operation"
        sws = sws[switching:]
        assert sws and set(sws) <= {0x27, 0x07} and sws.count(0x27) <= 20 and sws[-1] == 0x07, sorted(set(sws))
    # Worst-case bus load of the cycle: SYNC + 2 x 2-byte RPDO + 2 x 8-byte TPDO = 475 bit per ms.
    load = log_bus_load(frames, 1_000_000, sy[0], sy[-1])
    print(f"RDJ-DA bus load {load}")
    assert load.load <= 0.60

    # SIGINT: the drives end disabled (switch on disabled, 0x4F mask 0x40), then NMT stop (0x02).
    for n in NODES:
        after = [struct.unpack_from("<H", f.data)[0] for f in frames if f.can_id == 0x180 + n and f.t > t_disable]
        assert after and after[-1] & 0x4F == 0x40, [hex(x) for x in after]
        stop = [t for t, c, i in nmt if c == 0x02 and i == n]
        assert stop and stop[0] > t_disable
        assert not [f for f in frames if f.can_id == 0x200 + n and f.t > stop[0]]


def test_malformed_commands_change_nothing_on_the_bus(graph: Graph, probe: Probe, tmp_path: Path) -> None:
    log = tmp_path / "bus.log"
    pub = probe.publisher(JointState, RDJA.actuator_commands)
    # The good command below runs actuator 1 towards its URDF limit (2 pi, reached after about 1.5 s): the
    # limit stop, which would change what is sent, is not what this test is about (tests/test_safety_faults).
    node = graph.start("rdja_drivers", "can_motor_driver",
                       params={"simulate": True, "can_log": str(log), "enforce_limits": False})
    diag = probe.subscribe(DiagnosticArray, DIAGNOSTICS)
    states = wait_states(probe, graph, RDJA.actuator_states, 100)
    # Parameters: a live command_timeout, refused values leave it untouched and say why.
    assert probe.set_parameters("/can_motor_driver", {"command_timeout": 3.0})[0].successful
    for bad in (-1.0, math.nan, 0.0005):
        r = probe.set_parameters("/can_motor_driver", {"command_timeout": bad})[0]
        assert not r.successful and "command_timeout" in r.reason
    r = probe.set_parameters("/can_motor_driver", {"bitrate": 500_000})[0]
    assert not r.successful
    assert probe.get_parameters("/can_motor_driver", ["command_timeout"])["command_timeout"] == 3.0

    # The good command stays fresh all through (10 s); it accelerates actuator 1 at 5.5 rad/s^2 only, so no
    # speed limit (67.5 rad/s) changes what is sent within the 8 s the bad commands may take.
    assert probe.set_parameters("/can_motor_driver", {"command_timeout": 10.0})[0].successful
    probe.wait_matched(pub, 20.0, graph)
    tau = (0.05, 0.05)                             # N m, actuator side: 2 and 6 units of 0x6071
    pub.publish(joint_state(probe.now(), RDJA_ACTUATORS, effort=tau))

    def applied() -> bool:                         # the drives report the torque (0x6077) of the command
        effort = states.last().effort
        return abs(effort[0] - tau[0]) < 0.01 and abs(effort[1] - tau[1]) < 0.01
    probe.wait_for(applied, 10.0, "the command's torque in the actuator states", graph, lambda: states.last().effort)
    t_a = time.time()
    bad_msgs = [
        joint_state(probe.now(), ("actuator1", "actuatorX"), effort=(5.0, 5.0)),          # wrong name
        joint_state(probe.now(), ("actuator1",), effort=(5.0,)),                          # too few names
        joint_state(probe.now(), RDJA_ACTUATORS, effort=(math.nan, 5.0)),                 # NaN
        joint_state(probe.now(), RDJA_ACTUATORS, effort=(math.inf, 5.0)),                 # inf
        joint_state(probe.now(), RDJA_ACTUATORS, position=(5.0, 5.0)),                    # no effort
        joint_state(probe.now(), ("actuator1", "actuator1"), effort=(5.0, 5.0)),          # duplicate
    ]
    odd = joint_state(probe.now(), RDJA_ACTUATORS, effort=(5.0, 5.0))
    odd.effort = [5.0, 5.0, 5.0]                                                            # wrong length
    bad_msgs.append(odd)
    # Bad commands, 4 ms apart, over at least 150 cycles (however slowly a loaded host runs them).
    n_a = len(states)
    sent_bad = 0
    while sent_bad < 10 * len(bad_msgs) or len(states) < n_a + 150:
        pub.publish(bad_msgs[sent_bad % len(bad_msgs)])
        sent_bad += 1
        time.sleep(0.004)
        assert time.time() - t_a < 8.0, f"only {len(states) - n_a} cycles in 8 s ({sent_bad} bad commands sent)"
    t_b = time.time()
    probe.wait_for(lambda: any(s.name.endswith("commands") and any(
        kv.key == "refused" and int(kv.value) >= 10 for kv in s.values) for msg in diag.messages[-5:]
        for s in msg.status), 10.0, "the refused commands in /diagnostics", graph)
    assert node.interrupt() == 0
    frames = read_frames(log)
    params = load_rdja("nagai2011")
    expected = {1: round(tau[0] / params.N1 / RATED * 1000.0), 2: round(tau[1] / params.N2 / RATED * 1000.0)}
    for n in NODES:
        sent = [struct.unpack("<h", f.data)[0] for f in frames if f.can_id == 0x200 + n and t_a < f.t < t_b]
        assert len(sent) > 100
        assert set(sent) == {expected[n]}, f"node {n}: RPDO1 target torques {sorted(set(sent))}"
    assert "refused command" in node.output()


@pytest.mark.parametrize(("params", "message"), [
    ({"hardware": "/nonexistent/hw.yaml"}, "no such hardware file"),
    ({"simulate": True, "can_interface": "socketcan"}, "can_interface must be 'virtual'"),
    ({"lockstep": True}, "needs simulate:=true"),
    ({"simulate": True, "sync_period": 5.0}, "sync_period out of range"),
    ({"simulate": True, "heartbeat_period": 20.0, "heartbeat_factor": 5.0},
     "heartbeat_period x heartbeat_factor = 100 s does not fit the drives' consumer heartbeat time"),
])
def test_bad_start_parameters_say_why(graph: Graph, params: dict[str, object], message: str) -> None:
    node = graph.start("rdja_drivers", "can_motor_driver", params=params)
    assert node.popen.wait(30.0) == 2
    assert message in node.output()


def test_init_brings_up_a_node_started_without_autostart(graph: Graph, probe: Probe) -> None:
    graph.start("rdja_drivers", "can_motor_driver", params={"simulate": True, "autostart": False})
    states = probe.subscribe(JointState, RDJA.actuator_states)
    r = probe.call(Trigger, "/can_motor_driver/halt", Trigger.Request(), timeout=30.0)
    assert not r.success and "unconfigured" in r.message
    assert len(states) == 0
    r = probe.call(Trigger, "/can_motor_driver/init", Trigger.Request(), timeout=30.0)
    assert r.success, r.message
    probe.wait_for(lambda: len(states) > 50, 20.0, "actuator states after ~/init", graph)
    r = probe.call(Trigger, "/can_motor_driver/init", Trigger.Request(), timeout=30.0)
    # (no command yet: the drives hold, the start-up hold)
    assert r.success and r.message.startswith("already running: actuator1 quick stop active, actuator2 quick stop "
                                              "active; holding position until the first command"), r.message
