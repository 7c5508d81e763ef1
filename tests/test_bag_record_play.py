"""``rdja-bag`` on a live graph: record a probe's topics and parameters, inspect the bag, play it back."""

from __future__ import annotations

import json
import shutil
import subprocess
import time
from pathlib import Path

import pytest
import yaml
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rclpy.duration import Duration
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message, serialize_message
from rdja_testing import Graph, NodeProcess, Probe, ros_env
from rosbags.rosbag2 import Reader
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from rdja_control.validation.cdr import JOINT_STATE, deserialize
from rdja_msgs_py.bags.writing import BagWriter
from rdja_msgs_py.conversions import joint_state, wrench_stamped
from rdja_msgs_py.names import RDJA_JOINTS
from rdja_msgs_py.qos import COMMAND_INPUT, DIAGNOSTICS
from rdja_msgs_py.typestore import MSG_TYPES, jazzy_typestore

pytestmark = pytest.mark.system

RDJA_BAG = shutil.which("rdja-bag")
# deep enough that no message is lost to a publisher's or reader's history while a process stalls
DEEP = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                  durability=DurabilityPolicy.VOLATILE)


def _bag_cli(graph: Graph, *args: str) -> subprocess.CompletedProcess[str]:
    assert RDJA_BAG is not None, "rdja-bag is not installed in the venv (make setup)"
    return subprocess.run([RDJA_BAG, *args], capture_output=True, text=True, timeout=60,
                          env=ros_env(graph.domain), check=False)


def _wait_exit(graph: Graph, proc: NodeProcess, timeout: float) -> int:
    popen = proc.popen
    try:
        return int(popen.wait(timeout))
    except subprocess.TimeoutExpired:
        raise AssertionError(f"rdja-bag did not finish within {timeout} s\n{graph.dump_logs()}") from None


def test_record_info_play_round_trip(graph: Graph, probe: Probe, tmp_path: Path) -> None:
    assert RDJA_BAG is not None
    probe.node.declare_parameter("Kd", 80.0)
    probe.node.declare_parameter("zeta", 0.7)
    js_pub = probe.publisher(JointState, "/rdja/joint_states", DEEP)
    w_pub = probe.publisher(WrenchStamped, "/rdja/sim/external_wrench", COMMAND_INPUT)
    diagnostics = probe.subscribe(DiagnosticArray, "/diagnostics", DIAGNOSTICS)
    bag = tmp_path / "recorded"
    rec = graph.run("record", [RDJA_BAG, "record", "-o", str(bag), "--params-from", "test_probe",
                               "rdja/joint_states", "rdja/sim/external_wrench"])
    probe.wait_for(lambda: js_pub.get_subscription_count() > 0 and w_pub.get_subscription_count() > 0, 30.0,
                   "the recorder's subscriptions", graph)

    sent: list[JointState] = []
    wrenches: list[WrenchStamped] = []
    for k in range(200):
        stamp = Time(sec=1000, nanosec=2_000_000 * k)
        msg = joint_state(stamp, RDJA_JOINTS, [0.001 * k, 0.1, -0.2, 0.3], [1.0, 2.0, 3.0, float(k)],
                          [0.0, 0.0, 0.0, -0.5 * k])
        js_pub.publish(msg)
        sent.append(msg)
        if k % 20 == 0:
            w = wrench_stamped(stamp, "output", torque=(0.0, 0.0, 0.25 * k))
            w_pub.publish(w)
            wrenches.append(w)
        if k == 100:
            probe.node.set_parameters([Parameter("Kd", value=120.0)])
        time.sleep(0.002)
    # reliable delivery: every message is in the recorder's reader before it is stopped (it writes those)
    assert js_pub.wait_for_all_acked(Duration(seconds=10.0)) and w_pub.wait_for_all_acked(Duration(seconds=10.0))
    time.sleep(0.3)  # the parameter event
    probe.wait_for(lambda: any(st.name == "/rdja_bag_recorder" for m in diagnostics.messages for st in m.status),
                   5.0, "the recorder's diagnostics", graph)
    assert rec.interrupt() == 0, rec.output()
    assert "wrote" in rec.output()

    info = _bag_cli(graph, "info", str(bag), "--json")
    assert info.returncode == 0, info.stderr
    summary = json.loads(info.stdout)
    counts = {t["name"]: t["count"] for t in summary["topics"]}
    assert counts.pop("/parameter_events") >= 1      # recorded by default: the Kd change is on it
    assert counts == {"/rdja/joint_states": 200, "/rdja/sim/external_wrench": 10}
    assert summary["parameters"]["/test_probe"]["Kd"] == 80.0  # in force when the recording started
    assert ["/test_probe", "Kd", 120.0] in [c[1:] for c in summary["parameter_changes"]]

    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["version"] == 9 and meta["storage_identifier"] == "mcap" and meta["ros_distro"] == "jazzy"
    topic = next(t["topic_metadata"] for t in meta["topics_with_message_count"]
                 if t["topic_metadata"]["name"] == "/rdja/joint_states")
    assert topic["type_description_hash"] == jazzy_typestore().hash_rihs01(MSG_TYPES["JointState"])
    offered = topic["offered_qos_profiles"][0]  # what discovery reports of the live publisher, as rosbag2 has it
    assert (offered["reliability"], offered["durability"]) == ("reliable", "volatile")
    assert offered["deadline"] == {"sec": 2147483647, "nsec": 4294967295}  # infinite
    wrench = next(t["topic_metadata"] for t in meta["topics_with_message_count"]
                  if t["topic_metadata"]["name"] == "/rdja/sim/external_wrench")
    assert wrench["offered_qos_profiles"][0]["durability"] == "transient_local"

    # An independent reader (the MCAP project's mcap_ros2) decodes every message of the bag.
    with (bag / meta["relative_file_paths"][0]).open("rb") as f:
        decoded = [(channel.topic, msg) for _, channel, _, msg in
                   make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages()]
    assert len(decoded) == meta["message_count"]
    joints = [m for t, m in decoded if t == "/rdja/joint_states"]
    assert [(list(m.position), list(m.velocity), list(m.effort)) for m in joints] == \
        [(list(m.position), list(m.velocity), list(m.effort)) for m in sent]
    assert [m.wrench.torque.z for t, m in decoded if t == "/rdja/sim/external_wrench"] == \
        [w.wrench.torque.z for w in wrenches]
    changed = [(e.node, p.name, p.value.double_value) for t, e in decoded
               if t == "/parameter_events" for p in e.changed_parameters]
    assert ("/test_probe", "Kd", 120.0) in changed

    store = jazzy_typestore()
    with Reader(bag) as reader:
        conn = next(c for c in reader.connections if c.topic == "/rdja/joint_states")
        rows = list(reader.messages([conn]))
        raw = [data for _, _, data in rows]
    assert [deserialize_message(d, JointState) for d in raw] == sent
    assert [list(deserialize(store, d, JOINT_STATE).velocity) for d in raw] == [list(m.velocity) for m in sent]  # type: ignore[attr-defined]  # rosbags builds the class at run time: deserialize gives object

    replay = probe.subscribe(JointState, "/replay/joint_states", DEEP)
    clock = probe.subscribe(Clock, "/clock", QoSProfile(depth=100, reliability=ReliabilityPolicy.BEST_EFFORT))
    t0 = time.monotonic()
    play = graph.run("play", [RDJA_BAG, "play", str(bag), "--topics", "/rdja/joint_states", "--remap",
                              "/rdja/joint_states:=/replay/joint_states", "--rate", "2", "--clock", "200",
                              "--wait-for-subscribers", "20"])
    assert _wait_exit(graph, play, 60.0) == 0, play.output()
    probe.wait_for(lambda: len(replay) >= len(sent), 10.0, "the replayed messages", graph)
    assert replay.messages == sent  # every message, in order, unchanged
    arrivals = [t for t, _ in replay.items]
    # The played topic's own recorded span (the bag's whole duration also covers /parameter_events).
    topic_span = (rows[-1][1] - rows[0][1]) * 1e-9
    assert arrivals[-1] - arrivals[0] >= 0.8 * topic_span / 2.0  # never faster than the recorded timing / rate
    assert arrivals[0] > t0
    ticks = [m.clock.sec * 1_000_000_000 + m.clock.nanosec for m in clock.messages]
    start = meta["starting_time"]["nanoseconds_since_epoch"]
    assert len(ticks) >= 5 and ticks == sorted(ticks)
    assert start <= ticks[0] and ticks[-1] <= start + meta["duration"]["nanoseconds"]


def test_play_from_an_offset_in_a_loop(graph: Graph, probe: Probe, tmp_path: Path) -> None:
    assert RDJA_BAG is not None
    bag = tmp_path / "loop"
    t_ns = 1_700_000_000 * 1_000_000_000
    with BagWriter(bag) as w:
        c = w.add_topic("/rdja/joint_states", MSG_TYPES["JointState"], [DEEP])
        for k in range(100):
            stamp = Time(sec=1_700_000_000, nanosec=1_000_000 * k)
            w.write(c, t_ns + 1_000_000 * k, serialize_message(joint_state(stamp, RDJA_JOINTS, [float(k)] * 4)))
    got = probe.subscribe(JointState, "/rdja/joint_states", DEEP)
    play = graph.run("play", [RDJA_BAG, "play", str(bag), "--start-offset", "0.06", "--loop",
                              "--wait-for-subscribers", "20"])
    probe.wait_for(lambda: len(got) >= 130, 30.0, "three passes of the loop", graph)
    assert play.interrupt() == 0, play.output()
    values = [int(m.position[0]) for m in got.messages]
    one_pass = list(range(60, 100))  # the messages at or after 60 ms, over and over
    assert values == (one_pass * (len(values) // 40 + 1))[: len(values)]


def test_records_the_impedance_controllers_parameters(graph: Graph, probe: Probe, tmp_path: Path) -> None:
    assert RDJA_BAG is not None
    graph.start("rdja_control", "impedance_controller", params={"Kd": 120.0})
    probe.get_parameters("impedance_controller", ["Kd"])  # it runs and answers
    bag = tmp_path / "controller"
    rec = graph.run("record", [RDJA_BAG, "record", "-o", str(bag)])  # the default: impedance_controller, if it runs
    probe.wait_for(lambda: "parameters of /impedance_controller" in rec.output(), 30.0,
                   "the recorder reading the controller's parameters", graph)
    (result,) = probe.set_parameters("impedance_controller", {"Kd": 150.0})
    assert result.successful, result.reason
    time.sleep(0.5)  # the parameter event
    assert rec.interrupt() == 0, rec.output()
    info = _bag_cli(graph, "info", str(bag), "--json")
    assert info.returncode == 0, info.stderr
    summary = json.loads(info.stdout)
    recorded = summary["parameters"]["/impedance_controller"]
    assert recorded["Kd"] == 120.0 and recorded["zeta"] == 0.7 and recorded["parameter_set"] == "nagai2011"
    assert recorded["alpha"] == pytest.approx(2.0 / 3.0)
    assert ["/impedance_controller", "Kd", 150.0] in [c[1:] for c in summary["parameter_changes"]]
