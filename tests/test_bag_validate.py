"""``rdja-validate`` on real rosbag2 MCAP bags of an exactly simulated second-order joint (eq. 1).

The joint M q'' + D q' + Kd q = tau_E with the nagai2011 values (M = 1.21e-2 kg m^2, Kd = Kd_min = 50
N m/rad, zeta = 0.7) is simulated exactly at 1 kHz (zero-order hold of the applied torque) and its
messages, serialised by rclpy, are written to a bag as ``rdja-bag record`` writes them.
"""

from __future__ import annotations

import json
import math
import shutil
import subprocess
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from builtin_interfaces.msg import Time
from rclpy.serialization import serialize_message

from rdja_control.tools.validate_cli import main as validate_main
from rdja_control.validation.excitation import stepped_sine
from rdja_control.validation.identify import SecondOrder
from rdja_description.params import load_rdja
from rdja_description.rdja.model import RdjaModel
from rdja_msgs_py.bags.parameters import encode_parameters
from rdja_msgs_py.bags.writing import BagWriter
from rdja_msgs_py.conversions import joint_state, wrench_stamped
from rdja_msgs_py.names import OUTPUT_FRAME, RDJA, RDJA_ACTUATORS, RDJA_JOINTS
from rdja_msgs_py.qos import COMMAND_INPUT, CONTROL
from rdja_msgs_py.typestore import MSG_TYPES

# Light (offline bags, no ROS graph, no clock): make test runs it beside the other system tests.
pytestmark = [pytest.mark.system, pytest.mark.background]

RDJA_VALIDATE = shutil.which("rdja-validate")
H = 1e-3
T0_S = 1_700_000_000
M_TRUE, KD_TRUE, ZETA_TRUE = 1.21e-2, 50.0, 0.7
TRUE = SecondOrder.from_targets(KD_TRUE, ZETA_TRUE, M_TRUE)
K_R = RdjaModel.from_params(load_rdja("nagai2011")).K_r  # 2 R_k^2 K = 444 N m/rad (eq. 39)


def _stamp(k: int) -> tuple[Time, int]:
    ns = 1_000_000 * k
    return Time(sec=T0_S + ns // 1_000_000_000, nanosec=ns % 1_000_000_000), T0_S * 1_000_000_000 + ns


def write_joint_bag(path: Path, u: np.ndarray, params: dict[str, object] | None = None,
                    estimated_noise: float | None = None, tau_Am: np.ndarray | None = None) -> Path:
    """The joint's response to the applied torques u (N m, one per 1 ms sample) as a bag."""
    q, qd = TRUE.simulate(u, H)
    rng = np.random.default_rng(11)
    with BagWriter(path) as bag:
        cj = bag.add_topic("/" + RDJA.joint_states, MSG_TYPES["JointState"], [CONTROL])
        cs = bag.add_topic("/" + RDJA.sim_external_wrench, MSG_TYPES["WrenchStamped"], [COMMAND_INPUT])
        ce = bag.add_topic("/" + RDJA.external_wrench, MSG_TYPES["WrenchStamped"], [CONTROL])
        ca = bag.add_topic("/" + RDJA.actuator_states, MSG_TYPES["JointState"], [CONTROL])
        cc = bag.add_topic("/" + RDJA.actuator_commands, MSG_TYPES["JointState"], [CONTROL])
        for k in range(len(u)):
            stamp, t_ns = _stamp(k)
            bag.write(cs, t_ns + 100_000, serialize_message(wrench_stamped(stamp, OUTPUT_FRAME, torque=(0, 0, u[k]))))
            # the joint as the estimator would report it: q = q1 + q2 (2:1), spring torque of the deflection
            bag.write(cj, t_ns + 300_000, serialize_message(joint_state(
                stamp, RDJA_JOINTS, [q[k], q[k] / 3, 2 * q[k] / 3, 0.0], [qd[k], qd[k] / 3, 2 * qd[k] / 3, 0.0],
                [0.0, 0.0, 0.0, -K_R * 0.1 * q[k]])))
            if estimated_noise is not None:
                tau_hat = u[k] + estimated_noise * rng.normal() + 0.3
                bag.write(ce, t_ns + 400_000, serialize_message(wrench_stamped(stamp, OUTPUT_FRAME,
                                                                               torque=(0, 0, tau_hat))))
            if tau_Am is not None:
                bag.write(ca, t_ns + 200_000, serialize_message(joint_state(
                    stamp, RDJA_ACTUATORS, [q[k], q[k]], [3 * qd[k], 1.5 * qd[k]], [0.0, 0.0])))
                bag.write(cc, t_ns + 500_000, serialize_message(joint_state(stamp, RDJA_ACTUATORS,
                                                                            effort=tau_Am[k])))
        if params is not None:
            bag.set_custom_data(encode_parameters({"/impedance_controller": params}, recorded_by="test"))
    return path


def _sweep(n_freq: int = 12) -> np.ndarray:
    return stepped_sine(np.geomspace(10.0, 500.0, n_freq), 2.0, H, settle_time=0.15, cycles=4).u


def _validate(*args: str) -> tuple[int, dict[str, Any], str]:
    """Run rdja-validate: its exit code, its JSON document (ValidationReport.to_dict, untyped JSON), stderr."""
    assert RDJA_VALIDATE is not None, "rdja-validate is not installed in the venv (make setup)"
    out = subprocess.run([RDJA_VALIDATE, *args], capture_output=True, text=True, timeout=120, check=False)
    doc = json.loads(out.stdout) if out.stdout.strip().startswith("{") else {}
    return out.returncode, doc, out.stderr


def test_identifies_kd_zeta_m_of_a_synthetic_joint_within_2_percent(tmp_path: Path) -> None:
    bag = write_joint_bag(tmp_path / "sweep", _sweep(),
                          params={"Kd": 50.0, "zeta": 0.7, "M_d": 0.0, "parameter_set": "nagai2011",
                                  "alpha": 2.0 / 3.0}, estimated_noise=0.05)
    rc, doc, err = _validate(str(bag), "--json", "--plots", str(tmp_path / "plots"))
    assert rc == 0, err
    assert doc["Kd"] == pytest.approx(KD_TRUE, rel=0.02)
    assert doc["zeta"] == pytest.approx(ZETA_TRUE, rel=0.02)
    assert doc["M"] == pytest.approx(M_TRUE, rel=0.02)
    assert doc["wn"] == pytest.approx(math.sqrt(KD_TRUE / M_TRUE), rel=0.02)
    assert doc["method"] == "stepped_sine"
    assert doc["input"] == {"topic": "/rdja/sim/external_wrench", "kind": "applied"}  # preferred to the estimate
    desired = doc["desired"]
    assert desired["Kd"] == 50.0 and desired["zeta"] == 0.7
    assert desired["M"] == pytest.approx(1.21e-2, rel=5e-3)  # M of eq. 15 for nagai2011
    assert "bag: /impedance_controller Kd" in desired["sources"]["Kd"]
    frf = doc["frf"]
    assert len(frf) == 12
    assert set(frf[0]) >= {"w", "mag", "phase", "mag_model", "phase_model"}
    w = np.array([p["w"] for p in frf])
    np.testing.assert_allclose(w, np.geomspace(10.0, 500.0, 12), rtol=1e-4)
    mag = np.array([p["mag"] for p in frf])
    np.testing.assert_allclose(mag, np.abs(TRUE.response(w)), rtol=0.01)
    phase = np.array([p["phase"] for p in frf])
    np.testing.assert_allclose(phase, np.degrees(np.angle(TRUE.response(w))), atol=1.0)
    assert all(-180.0 <= p["phase_model"] <= 0.0 for p in frf)
    assert doc["passed"] is True
    for name in ("bode.png", "limits.png"):
        png = tmp_path / "plots" / name
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_identifies_under_broadband_input_with_h1(tmp_path: Path) -> None:
    u = 4.0 * np.random.default_rng(2).normal(size=30_000)
    bag = write_joint_bag(tmp_path / "noise", u)
    rc, doc, err = _validate(str(bag), "--json", "--kd", "50", "--zeta", "0.7")
    assert rc == 0, err
    assert doc["method"] == "h1"
    assert doc["Kd"] == pytest.approx(KD_TRUE, rel=0.03)
    assert doc["zeta"] == pytest.approx(ZETA_TRUE, rel=0.03)
    assert doc["M"] == pytest.approx(M_TRUE, rel=0.03)
    assert all(p["coherence"] >= 0.8 for p in doc["frf"])
    assert doc["desired"]["sources"]["Kd"] == "--kd"


def test_recorded_motor_torque_beyond_its_limit_fails(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    u = _sweep(4)
    t = np.arange(len(u)) * H
    tau_Am = np.column_stack([30.0 * np.sin(3.0 * t), 24 * 0.8 * np.sin(5.0 * t)])  # motor 2: 0.8 > 0.692 N m
    bag = write_joint_bag(tmp_path / "limits", u, params={"Kd": 50.0, "zeta": 0.7}, tau_Am=tau_Am)
    assert validate_main([str(bag), "--json"]) == 1
    doc = json.loads(capsys.readouterr().out)
    limits = {c["name"]: c for c in doc["limits"]}
    assert limits["tau_m2"]["ok"] is False
    assert limits["tau_m2"]["peak"] == pytest.approx(np.abs(tau_Am[:, 1]).max() / 24.0)
    assert limits["tau_m2"]["limit"] == pytest.approx(0.692)
    assert limits["tau_m1"]["ok"] is True and limits["speed_m1"]["ok"] is True
    assert limits["q_a2"]["peak"] == pytest.approx(0.1 * np.abs(TRUE.simulate(u, H)[0]).max(), rel=1e-6)
    assert doc["checks"] == {"identification": True, "limits": False} and doc["passed"] is False
    assert validate_main([str(bag)]) == 1
    assert "EXCEEDED" in capsys.readouterr().out


def _error_line(capsys: pytest.CaptureFixture[str], argv: list[str], match: str) -> None:
    assert validate_main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("rdja-validate: error: ") and match in err[0], err


def test_bad_bags_and_options_end_with_one_line_and_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bag = write_joint_bag(tmp_path / "plain", _sweep(4))
    _error_line(capsys, [str(tmp_path / "missing")], "no such bag")
    _error_line(capsys, [str(bag), "--kd", "-5"], "Kd must be finite and > 0")
    _error_line(capsys, [str(bag), "--kd", "50", "--namespace", "/left"], "no topic /left/rdja/joint_states")
    _error_line(capsys, [str(bag), "--kd", "50", "--parameter-set", "nosuchset"], "unknown parameter set")
    wrong = tmp_path / "wrong"
    with BagWriter(wrong) as w:
        c = w.add_topic("/rdja/joint_states", MSG_TYPES["WrenchStamped"])
        w.write(c, 1, serialize_message(wrench_stamped(Time(), OUTPUT_FRAME)))
    _error_line(capsys, [str(wrong), "--kd", "50"], "has type geometry_msgs/msg/WrenchStamped, expected sensor_msgs")
    mcap = bag / "plain.mcap"
    mcap.write_bytes(mcap.read_bytes()[: mcap.stat().st_size // 3])
    rc, _, err = _validate(str(bag), "--kd", "50")  # the installed console script: no traceback either
    assert rc == 2 and "Traceback" not in err
    assert err.strip().splitlines() == [f"rdja-validate: error: {bag}: cannot open the bag: File end magic is invalid"]
