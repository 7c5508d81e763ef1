"""Speed of ``rdja-validate``: messages read and analysed per second, against rosbags' own rate.

A synthetic bag of 200 k messages (100 s of a 1 kHz ``joint_states`` stream and the 1 kHz applied torque
``sim/external_wrench``, the output of the eq. 1 admittance under a stepped sine) is written once. Then:

* rosbags: ``AnyReader`` reads every message and ``deserialize`` decodes it (the reference rate);
* rdja-validate: :func:`rdja_control.validation.report.validate_bag`, the whole offline validation
  (read, decode, FRF, fit, limits) on the same bag.

Target: at least 100 k messages/s for the validation. Prints the table and exits 0 (1 if it could not run).
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from rclpy.serialization import serialize_message
from rosbags.highlevel import AnyReader

from rdja_control.validation.excitation import stepped_sine
from rdja_control.validation.identify import SecondOrder
from rdja_control.validation.report import ValidationOptions, validate_bag
from rdja_msgs_py.bags.parameters import encode_parameters
from rdja_msgs_py.bags.writing import BagWriter
from rdja_msgs_py.conversions import joint_state, seconds_to_stamp, wrench_stamped
from rdja_msgs_py.names import OUTPUT_FRAME, RDJA, RDJA_JOINTS
from rdja_msgs_py.qos import COMMAND_INPUT, CONTROL
from rdja_msgs_py.typestore import jazzy_typestore

TARGET = 100_000.0  # messages/s
H = 1e-3            # s
T0 = 1_700_000_000.0


def write_bag(path: Path, n_samples: int) -> int:
    """The synthetic bag: n_samples of joint_states and of sim/external_wrench; returns the message count."""
    true = SecondOrder.from_targets(50.0, 0.7, 1.21e-2)
    w = np.geomspace(8.0, 600.0, 30)
    ex = stepped_sine(w, 1.0, H, settle_time=0.3, cycles=6)  # 43 s per sweep, repeated
    reps = int(np.ceil(n_samples / len(ex.u)))
    u = np.tile(ex.u, reps)[:n_samples]
    q, qd = true.simulate(u, H)
    with BagWriter(path) as bag:
        cj = bag.add_topic("/" + RDJA.joint_states, "sensor_msgs/msg/JointState", [CONTROL])
        cw = bag.add_topic("/" + RDJA.sim_external_wrench, "geometry_msgs/msg/WrenchStamped", [COMMAND_INPUT])
        for k in range(n_samples):
            t = T0 + k * H
            stamp = seconds_to_stamp(t)
            t_ns = round(t * 1e9)
            bag.write(cw, t_ns + 100_000, serialize_message(wrench_stamped(stamp, OUTPUT_FRAME, torque=(0, 0, u[k]))))
            bag.write(cj, t_ns + 200_000, serialize_message(
                joint_state(stamp, RDJA_JOINTS, [q[k], 0.6 * q[k], 0.4 * q[k], 0.0], [qd[k], 0.0, 0.0, 0.0],
                            [0.0, 0.0, 0.0, -5.0 * q[k]])))
        bag.set_custom_data(encode_parameters({"/impedance_controller": {"Kd": 50.0, "zeta": 0.7}}))
    return 2 * n_samples


def rosbags_rate(path: Path) -> tuple[float, int]:
    store = jazzy_typestore()
    t0 = time.perf_counter()
    n = 0
    with AnyReader([path], default_typestore=store) as reader:
        for conn, _, raw in reader.messages():
            reader.deserialize(raw, conn.msgtype)
            n += 1
    return n / (time.perf_counter() - t0), n


def validate_rate(path: Path) -> tuple[float, int, dict[str, float]]:
    t0 = time.perf_counter()
    report = validate_bag(path, ValidationOptions())
    dt = time.perf_counter() - t0
    return report.read_count / dt, report.read_count, {"Kd": report.fit.Kd, "zeta": report.fit.zeta, "M": report.fit.M}


def main() -> int:
    with tempfile.TemporaryDirectory() as tmp:
        bag = Path(tmp) / "bench_validate"
        t0 = time.perf_counter()
        count = write_bag(bag, 100_000)
        print(f"synthetic bag: {count} messages, {sum(f.stat().st_size for f in bag.iterdir()) / 2**20:.1f} MiB, "
              f"written in {time.perf_counter() - t0:.1f} s")
        ref, n_ref = rosbags_rate(bag)
        best = 0.0
        identified: dict[str, float] = {}
        for _ in range(3):
            rate, n_val, identified = validate_rate(bag)
            best = max(best, rate)
        print(f"{'':34s}{'messages':>10s}{'messages/s':>14s}{'target':>12s}")
        print(f"{'rosbags AnyReader + deserialize':34s}{n_ref:10d}{ref:14,.0f}{'-':>12s}")
        status = "ok" if best >= TARGET else "BELOW TARGET"
        print(f"{'rdja-validate read + analyse':34s}{n_val:10d}{best:14,.0f}{TARGET:12,.0f}  {status}")
        print(f"speed-up over rosbags' read-and-deserialise: {best / ref:.1f}x (best of 3)")
        print("identified: " + ", ".join(f"{k} = {v:.5g}" for k, v in identified.items())
              + "  (true: Kd = 50, zeta = 0.7, M = 0.0121)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
