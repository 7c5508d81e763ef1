"""Bags of other writers and an independent reader: ``rdja-validate`` on a bare ``.mcap`` that the MCAP
project's own ROS 2 writer (``mcap_ros2.writer``) wrote, with no desired values (identification only)
and with the controller's gains on a recorded ``/parameter_events`` (the record cut where Kd changes).

The joint is the exact second-order system of eq. 1 (nagai2011: M = 1.21e-2 kg m^2, zeta = 0.7) at 1 kHz
under a stepped sine of the applied torque, so the identified Kd, zeta, M must match within 1 %.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from mcap_ros2.writer import Writer as McapRos2Writer

from rdja_control.tools.validate_cli import main as validate_main
from rdja_control.validation.excitation import stepped_sine
from rdja_control.validation.identify import SecondOrder
from rdja_msgs_py.names import RDJA, RDJA_JOINTS
from rdja_msgs_py.typestore import jazzy_typestore

H = 1e-3
T0_NS = 1_700_000_000 * 1_000_000_000
M_TRUE, ZETA_TRUE = 1.21e-2, 0.7


def _sweep() -> np.ndarray:
    return stepped_sine(np.geomspace(10.0, 500.0, 10), 2.0, H, settle_time=0.15, cycles=4).u


def _header(t_ns: int, frame: str = "") -> dict[str, Any]:
    return {"stamp": {"sec": t_ns // 1_000_000_000, "nanosec": t_ns % 1_000_000_000}, "frame_id": frame}


def _param(name: str, value: float) -> dict[str, Any]:
    return {"name": name, "value": {"type": 3, "double_value": value}}


def write_foreign_mcap(path: Path, kds: list[float], events: bool) -> Path:
    """A bare .mcap by mcap_ros2.writer: the joint with Kd = kds[i] over the i-th sweep (1 s rest between),
    and, with ``events``, the controller's gains on /parameter_events (declared at the start, Kd changed
    at the start of each later sweep)."""
    store = jazzy_typestore()
    u_sweep = _sweep()
    rest = np.zeros(1000)
    with path.open("wb") as f:
        w = McapRos2Writer(f)
        schema = {t: w.register_msgdef(t, store.generate_msgdef(t, ros_version=2)[0])
                  for t in ("sensor_msgs/msg/JointState", "geometry_msgs/msg/WrenchStamped",
                            "rcl_interfaces/msg/ParameterEvent")}
        k = 0
        for i, kd in enumerate(kds):
            t_ns = T0_NS + k * 1_000_000
            if events:
                params = [_param("Kd", kd)] if i else [_param("Kd", kd), _param("zeta", ZETA_TRUE),
                                                       _param("M_d", 0.0)]
                w.write_message("/parameter_events", schema["rcl_interfaces/msg/ParameterEvent"],
                                {"stamp": _header(t_ns)["stamp"], "node": "/impedance_controller",
                                 "new_parameters": [] if i else params, "changed_parameters": params if i else [],
                                 "deleted_parameters": []}, log_time=t_ns, publish_time=t_ns)
            u = np.concatenate([u_sweep, rest])
            q, qd = SecondOrder.from_targets(kd, ZETA_TRUE, M_TRUE).simulate(u, H)
            for j in range(len(u)):
                t_ns = T0_NS + (k + j) * 1_000_000
                w.write_message("/" + RDJA.sim_external_wrench, schema["geometry_msgs/msg/WrenchStamped"],
                                {"header": _header(t_ns, "output"),
                                 "wrench": {"force": {"x": 0.0, "y": 0.0, "z": 0.0},
                                            "torque": {"x": 0.0, "y": 0.0, "z": float(u[j])}}},
                                log_time=t_ns + 100_000, publish_time=t_ns)
                w.write_message("/" + RDJA.joint_states, schema["sensor_msgs/msg/JointState"],
                                {"header": _header(t_ns), "name": list(RDJA_JOINTS),
                                 "position": [float(q[j]), q[j] / 3, 2 * q[j] / 3, 0.0],
                                 "velocity": [float(qd[j]), qd[j] / 3, 2 * qd[j] / 3, 0.0],
                                 "effort": [0.0, 0.0, 0.0, -44.4 * q[j]]},
                                log_time=t_ns + 300_000, publish_time=t_ns)
            k += len(u)
        w.finish()
    return path


def _run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, dict[str, Any], str]:
    rc = validate_main([*argv, "--json"])
    out = capsys.readouterr()
    return rc, json.loads(out.out), out.err


def test_a_bare_mcap_of_another_writer_is_identified_with_no_options(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bag = write_foreign_mcap(tmp_path / "foreign.mcap", [80.0], events=False)
    rc, doc, err = _run(capsys, str(bag))
    assert rc == 0, err
    assert doc["passed"] is None and doc["identification_only"] is True and doc["desired"] is None
    assert err.strip().splitlines() == ["rdja-validate: identification only: no desired values in the bag or the "
                                        "options"]
    assert doc["Kd"] == pytest.approx(80.0, rel=0.01)
    assert doc["zeta"] == pytest.approx(ZETA_TRUE, rel=0.01)
    assert doc["M"] == pytest.approx(M_TRUE, rel=0.01)
    assert doc["uncertainty"]["Kd"] < 0.01
    assert validate_main([str(bag)]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    assert sum("identification only" in line for line in lines) == 1 and lines[-1].startswith("identification only")
    # Given the desired values, the same file passes against them.
    rc, doc, err = _run(capsys, str(bag), "--kd", "80", "--zeta", "0.7", "--md", str(M_TRUE))
    assert rc == 0 and doc["passed"] is True, err
    assert doc["desired"]["sources"] == {"Kd": "--kd", "zeta": "--zeta", "M": "--md"}


def test_gains_from_a_recorded_parameter_events_cut_the_record_where_kd_changes(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bag = write_foreign_mcap(tmp_path / "events.mcap", [50.0, 150.0], events=True)
    rc, doc, err = _run(capsys, str(bag))
    assert rc == 0 and doc["passed"] is True, (err, doc.get("warnings"), doc.get("segments"))
    parts = doc["segments"]
    assert [p["desired"]["Kd"] for p in parts] == [50.0, 150.0]
    for p in parts:
        assert p["passed"] is True
        assert p["Kd"] == pytest.approx(p["desired"]["Kd"], rel=0.01)
        assert p["zeta"] == pytest.approx(ZETA_TRUE, rel=0.01)
        assert p["M"] == pytest.approx(M_TRUE, rel=0.01)
        assert p["desired"]["sources"]["Kd"] == "/parameter_events: /impedance_controller Kd"
    assert parts[0]["t_end"] == pytest.approx(parts[1]["t_start"]) and parts[1]["t_start"] > 5.0
    # A desired Kd that holds for neither part fails both.
    rc, doc, _ = _run(capsys, str(bag), "--kd", "100")
    assert rc == 1 and doc["passed"] is False and len(doc["segments"]) == 1
