"""Bags as rosbag2 Jazzy writes them, their summaries, and ``rdja-bag``'s answers to bad bags."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml
from builtin_interfaces.msg import Time
from rclpy.qos import DurabilityPolicy, ReliabilityPolicy
from rclpy.serialization import deserialize_message, serialize_message
from rosbags.interfaces import MessageDefinitionFormat, QosHistory
from rosbags.rosbag2 import Reader, StoragePlugin, Writer
from sensor_msgs.msg import JointState

from rdja_control.tools.bag_cli import main
from rdja_control.tools.bag_play import PlayOptions, parse_remap, plan_play
from rdja_control.validation.cdr import JOINT_STATE, deserialize
from rdja_msgs_py.bags.parameters import encode_parameters
from rdja_msgs_py.bags.reading import BagError
from rdja_msgs_py.bags.summary import summarize
from rdja_msgs_py.bags.writing import BagWriter, qos_from_rclpy, qos_to_rclpy
from rdja_msgs_py.conversions import joint_state, wrench_stamped
from rdja_msgs_py.names import RDJA_ACTUATORS, RDJA_JOINTS
from rdja_msgs_py.qos import COMMAND_INPUT, CONTROL
from rdja_msgs_py.typestore import MSG_TYPES, jazzy_typestore

T0_S = 1_700_000_000
T0_NS = T0_S * 1_000_000_000


def _messages(n: int) -> list[JointState]:
    rng = np.random.default_rng(5)
    return [joint_state(Time(sec=T0_S, nanosec=1_000_000 * k), RDJA_JOINTS, *rng.normal(size=(3, 4)))
            for k in range(n)]


def _write(path: Path, n: int = 20) -> tuple[Path, list[JointState], list[bytes]]:
    msgs = _messages(n)
    written: list[bytes] = []
    with BagWriter(path) as bag:
        cj = bag.add_topic("/rdja/joint_states", MSG_TYPES["JointState"], [CONTROL])
        cc = bag.add_topic("/rdja/actuator_commands", MSG_TYPES["JointState"], [CONTROL])
        cw = bag.add_topic("/rdja/sim/external_wrench", MSG_TYPES["WrenchStamped"], [COMMAND_INPUT])
        for k, m in enumerate(msgs):
            t_ns = T0_NS + 1_000_000 * k
            written.append(serialize_message(m))
            bag.write(cj, t_ns, written[-1])
            bag.write(cc, t_ns, serialize_message(joint_state(m.header.stamp, RDJA_ACTUATORS, effort=[k, -k])))
            if k % 5 == 0:
                bag.write(cw, t_ns, serialize_message(wrench_stamped(m.header.stamp, "output", torque=(0, 0, k))))
        bag.set_custom_data(encode_parameters({"/impedance_controller": {"Kd": 50.0, "alpha": 2 / 3}},
                                              recorded_by="test"))
    return path, msgs, written


def test_metadata_is_what_rosbag2_jazzy_writes(tmp_path: Path) -> None:
    bag, _, _ = _write(tmp_path / "bag")
    info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    store = jazzy_typestore()
    assert info["version"] == 9
    assert info["storage_identifier"] == "mcap"
    assert info["relative_file_paths"] == ["bag.mcap"]
    assert info["message_count"] == 44
    assert info["starting_time"]["nanoseconds_since_epoch"] == T0_NS
    assert info["duration"]["nanoseconds"] == 19_000_000
    topics = {t["topic_metadata"]["name"]: t for t in info["topics_with_message_count"]}
    js = topics["/rdja/joint_states"]
    assert js["message_count"] == 20
    meta = js["topic_metadata"]
    assert meta["type"] == "sensor_msgs/msg/JointState" and meta["serialization_format"] == "cdr"
    assert meta["type_description_hash"] == store.hash_rihs01("sensor_msgs/msg/JointState")
    assert meta["type_description_hash"].startswith("RIHS01_")
    (qos,) = meta["offered_qos_profiles"]  # version 9: a list of mappings with lower-case enum names
    assert (qos["reliability"], qos["durability"], qos["history"], qos["depth"]) == ("reliable", "volatile",
                                                                                   "keep_last", 5)
    wrench_qos = topics["/rdja/sim/external_wrench"]["topic_metadata"]["offered_qos_profiles"][0]
    assert wrench_qos["durability"] == "transient_local"
    assert "rdja.parameters" in info["custom_data"]
    assert (bag / "bag.mcap").read_bytes()[:8] == b"\x89MCAP0\r\n"


def test_bytes_round_trip_through_the_bag(tmp_path: Path) -> None:
    bag, msgs, written = _write(tmp_path / "bag")
    store = jazzy_typestore()
    with Reader(bag) as reader:
        conn = next(c for c in reader.connections if c.topic == "/rdja/joint_states")
        assert conn.msgdef.format == MessageDefinitionFormat.MSG and "float64[] position" in conn.msgdef.data
        raw = [data for _, _, data in reader.messages([conn])]
    # the bytes exactly as rclpy serialised them (padding included: rclpy leaves it uninitialised, so
    # serialising the same message again need not give the same bytes)
    assert raw == written
    for m, data in zip(msgs, raw, strict=True):
        assert deserialize_message(data, JointState) == m
        r = deserialize(store, data, JOINT_STATE)
        assert list(r.name) == list(m.name)  # type: ignore[attr-defined]
        np.testing.assert_array_equal(r.position, m.position)  # type: ignore[attr-defined]
        assert r.header.stamp.nanosec == m.header.stamp.nanosec  # type: ignore[attr-defined]


def test_summary(tmp_path: Path) -> None:
    bag, _, _ = _write(tmp_path / "bag")
    s = summarize(bag)
    assert s.storage == "mcap" and s.message_count == 44
    assert s.duration == pytest.approx(0.019)
    assert {t.name: t.count for t in s.topics} == {"/rdja/joint_states": 20, "/rdja/actuator_commands": 20,
                                                   "/rdja/sim/external_wrench": 4}
    assert s.parameters.nodes["/impedance_controller"]["Kd"] == 50.0
    text = s.text()
    assert "Topic: /rdja/joint_states" in text and "Count: 20" in text and "Kd: 50.0" in text
    assert s.to_dict()["topics"][0]["type_hash"].startswith("RIHS01_")


def test_writer_refuses_and_closes(tmp_path: Path) -> None:
    bag, _, _ = _write(tmp_path / "bag")
    with pytest.raises(BagError, match="exists already"):
        BagWriter(bag)
    with pytest.raises(RuntimeError), BagWriter(tmp_path / "partial") as w:
        c = w.add_topic("/x", MSG_TYPES["JointState"])
        w.write(c, 5, serialize_message(_messages(1)[0]))
        raise RuntimeError("recorder stopped")
    assert summarize(tmp_path / "partial").message_count == 1  # still closed and readable
    with pytest.raises(BagError, match="not in the ROS 2 Jazzy typestore"), BagWriter(tmp_path / "t") as w:
        w.add_topic("/x", "nobody_msgs/msg/Nothing")


def test_qos_of_a_replay() -> None:
    control = qos_to_rclpy([qos_from_rclpy(CONTROL)], min_depth=100)
    assert control.reliability == ReliabilityPolicy.RELIABLE and control.durability == DurabilityPolicy.VOLATILE
    assert control.depth == 100  # a replay keeps up to 100 for a slow reader
    latched = qos_to_rclpy([qos_from_rclpy(COMMAND_INPUT)], min_depth=100)
    assert latched.durability == DurabilityPolicy.TRANSIENT_LOCAL and latched.depth == 1
    from rclpy.qos import qos_profile_sensor_data

    mixed = qos_to_rclpy([qos_from_rclpy(qos_profile_sensor_data), qos_from_rclpy(CONTROL)])
    assert mixed.reliability == ReliabilityPolicy.RELIABLE
    assert qos_to_rclpy([qos_from_rclpy(qos_profile_sensor_data)]).reliability == ReliabilityPolicy.BEST_EFFORT
    discovered = qos_from_rclpy(COMMAND_INPUT)._replace(depth=0, history=QosHistory.UNKNOWN)  # as discovery has it
    replayed = qos_to_rclpy([discovered], min_depth=100)
    assert (replayed.durability, replayed.depth) == (DurabilityPolicy.TRANSIENT_LOCAL, 1)


def test_play_plan_checks_before_publishing(tmp_path: Path) -> None:
    bag, _, _ = _write(tmp_path / "bag")
    plan = plan_play(bag, PlayOptions(topics=("rdja/joint_states",),
                                      remaps=dict([parse_remap("/rdja/joint_states:=replay/js")]), start_offset=0.01))
    assert sorted(plan.types) == ["/replay/js"]
    assert plan.start_ns == T0_NS + 10_000_000
    assert plan.qos["/replay/js"].depth == 100
    with pytest.raises(BagError, match="lies beyond"):
        plan_play(bag, PlayOptions(start_offset=1.0))
    with pytest.raises(BagError, match="cannot remap /nope"):
        plan_play(bag, PlayOptions(remaps={"/nope": "/x"}))
    with pytest.raises(BagError, match="FROM:=TO"):
        parse_remap("/a=/b")
    with pytest.raises(BagError, match="not a valid topic name"):
        parse_remap("/a:=/b c")


def _one_error_line(capsys: pytest.CaptureFixture[str], argv: list[str], match: str) -> None:
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("rdja-bag: error: ") and match in err[0], err


def test_bad_bags_end_with_one_line_and_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bag, _, _ = _write(tmp_path / "bag")
    _one_error_line(capsys, ["info", str(tmp_path / "missing")], "no such bag")
    _one_error_line(capsys, ["play", str(tmp_path / "missing")], "no such bag")
    _one_error_line(capsys, ["play", str(bag), "--topics", "/rdja/nothing"], "no topic /rdja/nothing in the bag")
    _one_error_line(capsys, ["play", str(bag), "--rate", "0"], "--rate must be finite and > 0")
    _one_error_line(capsys, ["record", "-o", str(bag)], "exists already")
    mystery = tmp_path / "mystery"
    with Writer(mystery, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        c = w.add_connection("/mystery", "rdja_mystery_msgs/msg/Thing", msgdef="float64 x",
                             rihs01="RIHS01_" + "0" * 64)
        w.write(c, 1, b"\x00\x01\x00\x00" + bytes(8))
    assert main(["info", str(mystery)]) == 0  # info needs no types
    assert "rdja_mystery_msgs/msg/Thing" in capsys.readouterr().out
    _one_error_line(capsys, ["play", str(mystery)], "message type rdja_mystery_msgs/msg/Thing is not installed")
    mcap = bag / "bag.mcap"
    mcap.write_bytes(mcap.read_bytes()[:-100])
    _one_error_line(capsys, ["info", str(bag)], "cannot open the bag")
    _one_error_line(capsys, ["play", str(bag)], "cannot open the bag")
