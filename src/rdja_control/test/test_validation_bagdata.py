"""Series read from real rosbag2 MCAP bags; the recorded-parameter metadata; bad bags."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from builtin_interfaces.msg import Time
from rclpy.serialization import serialize_message
from rosbags.rosbag2 import StoragePlugin, Writer

from rdja_control.validation.bagdata import read_series
from rdja_msgs_py.bags.parameters import ParameterChange, decode_parameters, encode_parameters
from rdja_msgs_py.bags.reading import BagError, open_bag
from rdja_msgs_py.conversions import joint_state, wrench_stamped
from rdja_msgs_py.names import RDJA_ACTUATORS, RDJA_JOINTS
from rdja_msgs_py.typestore import MSG_TYPES, jazzy_typestore

T0_S = 1_700_000_000


def _bag(path: Path, n: int = 50, stamped: bool = True, bad_value: float | None = None,
         custom: dict[str, str] | None = None) -> Path:
    store = jazzy_typestore()
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        cj = w.add_connection("/rdja/joint_states", MSG_TYPES["JointState"], typestore=store)
        ca = w.add_connection("/rdja/actuator_commands", MSG_TYPES["JointState"], typestore=store)
        cw = w.add_connection("/rdja/external_wrench", MSG_TYPES["WrenchStamped"], typestore=store)
        for k in range(n):
            stamp = Time(sec=T0_S, nanosec=k * 1_000_000) if stamped else Time()
            pos = [k * 1e-3, 0.0, 0.0, 0.0]
            if bad_value is not None and k == n // 2:
                pos[0] = bad_value
            t_ns = T0_S * 1_000_000_000 + k * 1_000_000 + 250_000  # received 0.25 ms after the stamp
            w.write(cj, t_ns, serialize_message(joint_state(stamp, RDJA_JOINTS, pos, [1.0] * 4, [0.0, 0.0, 0.0, -k])))
            w.write(ca, t_ns, serialize_message(joint_state(stamp, RDJA_ACTUATORS[::-1], effort=[2.0 * k, k])))
            w.write(cw, t_ns, serialize_message(wrench_stamped(stamp, "output", torque=(0.0, 0.0, math.sin(k)))))
        for key, value in (custom or {}).items():
            w.set_custom_data(key, value)
    return path


def test_series_on_the_header_time_axis(tmp_path: Path) -> None:
    custom = encode_parameters({"/impedance_controller": {"Kd": 80.0, "zeta": 0.5}},
                               [ParameterChange(7, "/impedance_controller", "Kd", 90.0)], recorded_by="test")
    bag = _bag(tmp_path / "b", custom=custom)
    s = read_series(bag, jazzy_typestore(),
                    joints={"/rdja/joint_states": RDJA_JOINTS, "/rdja/actuator_commands": RDJA_ACTUATORS,
                            "/rdja/actuator_states": RDJA_ACTUATORS},
                    wrenches=["/rdja/external_wrench"])
    assert s.time_base == "header.stamp"
    assert s.t0_ns == T0_S * 1_000_000_000
    js = s.joints["/rdja/joint_states"]
    np.testing.assert_allclose(js.t, np.arange(50) * 1e-3, atol=1e-9)
    out = js.column("position", "output")
    assert out is not None
    np.testing.assert_allclose(out, np.arange(50) * 1e-3)
    cmd = s.joints["/rdja/actuator_commands"]
    assert cmd.position is None and cmd.velocity is None and cmd.effort is not None
    np.testing.assert_array_equal(cmd.effort[:, 0], np.arange(50))          # actuator1, sent second
    np.testing.assert_array_equal(cmd.effort[:, 1], 2.0 * np.arange(50))
    assert "/rdja/actuator_states" not in s.joints                            # not in the bag: absent
    np.testing.assert_allclose(s.wrenches["/rdja/external_wrench"].torque[:, 2], np.sin(np.arange(50)))
    assert s.message_count == 150 and s.read_count == 150
    assert s.parameters.find("Kd") == ("/impedance_controller", 80.0)
    assert s.parameters.find("zeta", "impedance_controller") == ("/impedance_controller", 0.5)
    assert s.parameters.changed("/impedance_controller", "Kd")[0].value == 90.0


def test_topics_read_aside_share_the_pass_not_the_time_axis(tmp_path: Path) -> None:
    # the plant's ground truth starts 10 ms before the joint's samples: read aside, it does not move t0
    store = jazzy_typestore()
    truth_names = ("actuator1", "actuator2", "output")
    with Writer(tmp_path / "b", version=9, storage_plugin=StoragePlugin.MCAP) as w:
        cj = w.add_connection("/rdja/joint_states", MSG_TYPES["JointState"], typestore=store)
        cg = w.add_connection("/rdja/sim/ground_truth", MSG_TYPES["JointState"], typestore=store)
        for k in range(30):
            t_ns = T0_S * 1_000_000_000 + k * 1_000_000
            w.write(cg, t_ns, serialize_message(joint_state(Time(sec=T0_S, nanosec=k * 1_000_000), truth_names,
                                                            [float(k), 0.0, -k])))
            if k >= 10:
                w.write(cj, t_ns, serialize_message(joint_state(Time(sec=T0_S, nanosec=k * 1_000_000), RDJA_JOINTS,
                                                                [k * 1e-3, 0.0, 0.0, 0.0])))
    joints = {"/rdja/joint_states": RDJA_JOINTS}
    alone = read_series(tmp_path / "b", store, joints=joints)
    both = read_series(tmp_path / "b", store, joints=joints, aside={"/rdja/sim/ground_truth": truth_names})
    assert both.t0_ns == alone.t0_ns == T0_S * 1_000_000_000 + 10_000_000
    np.testing.assert_array_equal(both.joints["/rdja/joint_states"].t, alone.joints["/rdja/joint_states"].t)
    truth = both.joints["/rdja/sim/ground_truth"]
    np.testing.assert_allclose(truth.t, (np.arange(30) - 10) * 1e-3, atol=1e-12)   # on the joint's axis
    np.testing.assert_array_equal(truth.column("position", "output"), -np.arange(30.0))
    assert "/rdja/sim/ground_truth" not in alone.joints
    assert both.read_count == 50 and alone.read_count == 20


def test_receive_times_without_stamps(tmp_path: Path) -> None:
    s = read_series(_bag(tmp_path / "b", stamped=False), jazzy_typestore(), joints={"/rdja/joint_states": RDJA_JOINTS})
    assert s.time_base == "receive time"
    np.testing.assert_allclose(s.joints["/rdja/joint_states"].t, np.arange(50) * 1e-3, atol=1e-9)


def test_bad_bags_and_data(tmp_path: Path) -> None:
    store = jazzy_typestore()
    with pytest.raises(BagError, match="no such bag"):
        read_series(tmp_path / "missing", store, joints={})
    (tmp_path / "empty").mkdir()
    with pytest.raises(BagError, match=r"no metadata\.yaml"):
        read_series(tmp_path / "empty", store, joints={})
    nan_bag = _bag(tmp_path / "nan", bad_value=float("nan"))
    with pytest.raises(BagError, match=r"1 messages hold NaN or infinite position values \(the first at t = 0.025"):
        read_series(nan_bag, store, joints={"/rdja/joint_states": RDJA_JOINTS})
    with pytest.raises(BagError, match="has type sensor_msgs/msg/JointState, expected geometry_msgs"):
        read_series(nan_bag, store, joints={}, wrenches=["/rdja/joint_states"])
    with pytest.raises(BagError, match="do not match"):
        read_series(nan_bag, store, joints={"/rdja/actuator_commands": ("mono", "flexor")})
    mcap = nan_bag / "nan.mcap"
    mcap.write_bytes(mcap.read_bytes()[: mcap.stat().st_size // 2])
    with pytest.raises(BagError, match="cannot open the bag"), open_bag(nan_bag):
        pass
    with pytest.raises(BagError, match="malformed"):
        decode_parameters({"rdja.parameters": "{not json"})
    assert decode_parameters(None).nodes == {}
