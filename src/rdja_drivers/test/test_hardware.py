"""Hardware files: values from the parameter sets, unit conversions, and clear errors for bad files."""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
import yaml

from rdja_description.params import load_arm, load_rdja
from rdja_drivers.hardware import HardwareError, hardware_names, hardware_path, load_hardware


def test_presets() -> None:
    assert {"nagai2011", "salvucci2013"} <= set(hardware_names())
    rdja, arm = load_hardware("nagai2011"), load_hardware("salvucci2013")
    assert (rdja.mechanism, rdja.mode, rdja.mode_code, rdja.actuator_names) == (
        "rdja", "cst", 10, ("actuator1", "actuator2"))
    assert (arm.mechanism, arm.mode, arm.mode_code, arm.actuator_names, arm.joint_names) == (
        "arm", "csp", 8, ("mono", "flexor", "extensor"), ("joint1", "joint2"))
    assert [d.node_id for d in rdja.drives] == [1, 2] and [d.node_id for d in arm.drives] == [1, 2, 3]


def test_gear_ratios_and_limits_come_from_the_parameter_set() -> None:
    p = load_rdja("nagai2011")
    a1, a2 = load_hardware("nagai2011").drives
    assert (a1.gear_ratio, a2.gear_ratio) == (p.N1, p.N2) == (60.0, 24.0)
    assert (a1.tau_max, a1.speed_max, a1.power_max) == (p.motor1.tau_max, p.motor1.speed_max, p.motor1.power_max)
    assert a1.stroke is None and p.springs is not None and a2.stroke == p.springs.stroke
    assert a1.rated_torque <= a1.tau_max and a1.max_torque_permille == 2000
    arm = load_hardware("salvucci2013")
    assert all(d.gear_ratio == 1.0 and d.tau_max == load_arm("salvucci2013").tau_motor_max for d in arm.drives)


def test_unit_conversions() -> None:
    a1 = load_hardware("nagai2011").drives[0]
    # One count: 2 pi / (16384 counts x 60) rad on the actuator side.
    assert a1.rad_per_count == pytest.approx(2 * math.pi / (16384 * 60))
    for q in (0.0, 0.1234, -3.0, 100.0):
        assert abs(a1.to_position(a1.to_counts(q)) - q) <= 0.5 * a1.rad_per_count
    # 0x6071: thousandths of the 0.346 N m rated torque at the motor, times N on the actuator side.
    assert a1.torque_unit == pytest.approx(0.346e-3 * 60)
    assert a1.to_permille(1.0) == round(1.0 / (0.346e-3 * 60))
    assert a1.to_torque(a1.to_permille(1.0)) == pytest.approx(1.0, abs=0.5 * a1.torque_unit)
    assert a1.to_permille(1e6) == 2000 and a1.to_permille(-1e6) == -2000    # never beyond 0x6072
    assert a1.max_motor_speed_rpm == math.floor(4050 * 60 / (2 * math.pi))
    enc = load_hardware("salvucci2013").joint_encoders[0]
    assert enc.drive == "mono" and abs(enc.to_angle(enc.to_counts(0.5)) - 0.5) < enc.rad_per_count


def _variant(tmp_path: Path, name: str, change: Callable[[dict[str, Any]], None]) -> Path:
    data = yaml.safe_load(hardware_path(name).read_text())
    change(data)
    out = tmp_path / "hw.yaml"
    out.write_text(yaml.safe_dump(data, sort_keys=False))
    return out


def _set(path: str, value: Any) -> Callable[[dict[str, Any]], None]:
    def change(data: dict[str, Any]) -> None:
        node = data
        keys = path.split(".")
        for k in keys[:-1]:
            node = node[k]
        if value is None:
            del node[keys[-1]]
        else:
            node[keys[-1]] = value
    return change


@pytest.mark.parametrize(("name", "path", "value", "message"), [
    ("nagai2011", "drives.actuator1.node_id", None, "drives.actuator1.node_id: missing"),
    ("nagai2011", "drives.actuator2.node_id", 1, "drives.actuator2.node_id: 1 is used by another drive"),
    ("nagai2011", "drives.actuator1.node_id", 128, r"node_id: must be an integer in \[1, 127\]"),
    ("nagai2011", "drives.actuator1.rated_torque", 0.7, "above the motor's torque limit 0.692"),
    ("nagai2011", "drives.actuator1.rated_torque", -1.0, "rated_torque: must be > 0"),
    ("nagai2011", "drives.actuator1.tpdo1", ["statusword", "position_actual", "torque_actual", "error_code"],
     "maps 10 bytes"),
    ("nagai2011", "drives.actuator1.tpdo1", ["torque_actual"], "must carry position_actual"),
    ("nagai2011", "drives.actuator1.tpdo1", ["position_actual"], "statusword must be in tpdo1 or tpdo2"),
    ("nagai2011", "drives.actuator1.rpdo1", ["target_position"], "mode cst needs exactly"),
    ("nagai2011", "drives.actuator1.tpdo1", ["statusword", "target_torque"], "cannot be mapped here"),
    ("nagai2011", "drives.actuator1.direction", 2, "direction: must be 1 or -1"),
    ("nagai2011", "mode", "csp", "must be 'cst'"),
    ("nagai2011", "mode", "pp", "must be one of"),
    ("nagai2011", "parameter_set", "salvucci2013", "parameter_set"),
    ("nagai2011", "rpdo_timeout", 0.0, "rpdo_timeout: must be >= 0.002"),
    ("nagai2011", "sim.stop_stiffness", math.nan, "sim.stop_stiffness: must be finite"),
    ("salvucci2013", "joint_encoders.joint2.drive", "mono", "already reads another joint encoder"),
    ("salvucci2013", "drives.mono.tpdo1", ["position_actual", "velocity_actual"],
     "additional_position is mapped exactly on the drives that read a joint encoder"),
    ("salvucci2013", "motor.speed_max", None, "motor.speed_max: missing"),
    ("salvucci2013", "sim.theta0", [0.0], "sim.theta0: must be two finite joint angles"),
    ("salvucci2013", "sim.f_cc0", 500.0, "sim.f_cc0: must be <= 100"),
    ("salvucci2013", "sim.end_stop_stiffness", 0.0, "sim.end_stop_stiffness: must be > 0"),
    ("salvucci2013", "sim.end_stop_margin", 1.0, "sim.end_stop_margin: must be <= 0.5"),
    ("salvucci2013", "sim.end_stop_damping", None, "sim.end_stop_damping: missing"),
    # Unknown keys (a misspelling, or a field of the other mechanism) are errors that name the key.
    ("nagai2011", "drives.actuator1.nodeid", 5, "drives.actuator1.nodeid: unknown key"),
    ("nagai2011", "sim.stop_stifness", 1e6, "sim.stop_stifness: unknown key"),
    ("nagai2011", "rpdo_timeuot", 0.1, "rpdo_timeuot: unknown key"),
    ("salvucci2013", "joint_encoders.joint1.zero_ofset", 0, "joint_encoders.joint1.zero_ofset: unknown key"),
    ("salvucci2013", "sim.stop_stiffness", 1e6, "sim.stop_stiffness: unknown key"),
])
def test_bad_files_name_the_field_and_the_file(tmp_path: Path, name: str, path: str, value: Any,
                                               message: str) -> None:
    bad = _variant(tmp_path, name, _set(path, value))
    with pytest.raises(HardwareError, match=message) as info:
        load_hardware(str(bad))
    assert str(bad) in str(info.value)


def test_drives_must_be_the_mechanism_s_actuators(tmp_path: Path) -> None:
    def rename(data: dict[str, Any]) -> None:
        data["drives"]["motorX"] = data["drives"].pop("actuator2")
    with pytest.raises(HardwareError, match="must name exactly actuator1, actuator2"):
        load_hardware(str(_variant(tmp_path, "nagai2011", rename)))


def test_unknown_presets_and_missing_files() -> None:
    with pytest.raises(HardwareError, match="unknown hardware 'nagai2099'; presets: nagai2011"):
        load_hardware("nagai2099")
    with pytest.raises(HardwareError, match="no such hardware file"):
        load_hardware("/nonexistent/hw.yaml")


def _with_profiles(tmp_path: Path, profiles: Any) -> Path:
    def change(data: dict[str, Any]) -> None:
        data["sim"]["drives"] = profiles
    return _variant(tmp_path, "nagai2011", change)


def test_the_sim_section_gives_each_emulated_drive_a_vendor_profile(tmp_path: Path) -> None:
    from rdja_drivers.sim.profile import MINIMAL_EDS, DriveProfile

    hw = load_hardware(str(_with_profiles(tmp_path, {"actuator2": {
        "implementation": "canopen", "dictionary": "minimal", "fault": "reaction", "fault_reaction_time": 0.03,
        "emcy": False, "quick_stop": "zero_torque", "refused_modes": ["csp"], "encoder": "incremental",
        "encoder_offset": 1000, "encoder_seed": 4, "index_pulse": 1.5}})))
    assert hw.profile("actuator1") == DriveProfile() == load_hardware("nagai2011").profile("actuator2")
    p = hw.profile("actuator2")
    assert (p.implementation, p.dictionary, p.eds, p.fault, p.fault_reaction_time, p.emcy, p.quick_stop) == (
        "canopen", "minimal", MINIMAL_EDS, "reaction", 0.03, False, "zero_torque")
    assert (p.refused_modes, p.encoder, p.encoder_offset, p.encoder_seed, p.index_pulse) == (
        (8,), "incremental", 1000, 4, 1.5)
    with pytest.raises(KeyError, match="no drive named 'motor3'"):
        hw.profile("motor3")


@pytest.mark.parametrize(("profiles", "message"), [
    ({"actuator3": {}}, r"sim.drives: must map drive names \(actuator1, actuator2\)"),
    ({"actuator1": "minimal"}, "sim.drives.actuator1: must be a mapping of profile options"),
    ({"actuator1": {"dictionary": "tiny"}}, "sim.drives.actuator1.dictionary: must be one of full, minimal"),
    ({"actuator1": {"fault": "later"}}, "fault: must be one of direct, reaction"),
    ({"actuator1": {"fault_reaction_time": 2.0}}, "fault_reaction_time: must be <= 1"),
    ({"actuator1": {"emcy": "no"}}, "emcy: must be true or false"),
    ({"actuator1": {"refused_modes": ["pp"]}}, "refused_modes: must be a list of modes of csp, cst, homing"),
    ({"actuator1": {"index_pulse": 7.0}}, r"index_pulse: must be a shaft angle in \[0, 2 pi\)"),
    ({"actuator1": {"encoder_offset": -1}}, "encoder_offset: must be an integer >= 0"),
    ({"actuator1": {"quick_stopp": "hold"}}, "sim.drives.actuator1.quick_stopp: unknown key"),
])
def test_a_bad_profile_names_the_field(tmp_path: Path, profiles: Any, message: str) -> None:
    bad = _with_profiles(tmp_path, profiles)
    with pytest.raises(HardwareError, match=message) as info:
        load_hardware(str(bad))
    assert str(bad) in str(info.value)
