"""rdja-stack without running nodes: the graphs, command lines, parameter files and option checks."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from rdja_control.tools.stack import (
    RECORDER,
    NodeSpec,
    Recording,
    Stack,
    StackError,
    executable,
    graph_for,
    read_params_file,
)
from rdja_control.tools.stack_cli import parse_param, stack_of
from rdja_description.params import config_path


def test_graphs_of_both_mechanisms() -> None:
    rdja = graph_for("rdja", sim=True)
    assert [s.name for s in rdja] == ["can_motor_driver", "spring_deflection_estimator", "impedance_controller"]
    assert rdja[0].params == {"simulate": True}
    assert graph_for("rdja", sim=False)[0].params == {}
    arm = graph_for("arm", sim=True)
    assert [s.name for s in arm] == ["can_motor_driver", "spring_deflection_estimator", "arm_1m2b_controller"]
    assert arm[1].params == {"mechanism": "arm"}
    assert arm[0].params == {"simulate": True, "hardware": "salvucci2013"}
    lock = graph_for("rdja", sim=True, lockstep=True)
    assert lock[0].params == {"simulate": True, "lockstep": True}
    assert all(s.params.get("use_sim_time") is True for s in lock[1:])
    with pytest.raises(StackError, match="mechanism"):
        graph_for("crane", sim=True)
    with pytest.raises(StackError, match="--sim"):
        graph_for("rdja", sim=False, lockstep=True)


def test_executables_come_from_the_ament_index() -> None:
    path = executable("rdja_control", "impedance_controller")
    assert path.parts[-3:] == ("lib", "rdja_control", "impedance_controller")
    with pytest.raises(StackError, match="no executable"):
        executable("rdja_control", "no_such_node")
    with pytest.raises(StackError, match="ament index"):
        executable("no_such_package", "x")


def test_command_line_has_the_params_file_then_the_overrides(tmp_path: Path) -> None:
    f = tmp_path / "p.yaml"
    f.write_text("impedance_controller:\n  ros__parameters:\n    Kd: 200.0\n")
    stack = Stack("rdja", sim=True, params_file=f,
                  params={"impedance_controller": {"zeta": 0.5, "delay_compensation": False}})
    by_name = {s.name: s for s in stack.specs}
    cmd = stack.command(by_name["impedance_controller"])
    assert cmd[1:4] == ["--ros-args", "-r", "__node:=impedance_controller"]
    i = cmd.index("--params-file")
    assert Path(cmd[i + 1]) == f.resolve()
    assert cmd[-4:] == ["-p", "zeta:=0.5", "-p", "delay_compensation:=false"]
    assert "simulate:=true" in stack.command(by_name["can_motor_driver"])


def test_environment_keeps_dds_on_loopback(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("ROS_AUTOMATIC_DISCOVERY_RANGE", raising=False)
    env = Stack("rdja", domain_id=17).environment()
    assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    assert env["ROS_DOMAIN_ID"] == "17"
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "SUBNET")
    assert Stack("rdja").environment()["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "SUBNET"


def test_bad_options_are_refused_before_anything_starts(tmp_path: Path) -> None:
    with pytest.raises(StackError, match="not in the graph"):
        Stack("rdja", params={"arm_1m2b_controller": {"co_contraction": 20.0}})
    with pytest.raises(StackError, match="domain"):
        Stack("rdja", domain_id=999)
    bad = tmp_path / "bad.yaml"
    bad.write_text("impedance_controller: [1, 2]\n")
    with pytest.raises(StackError, match="ros__parameters"):
        read_params_file(bad)
    bad.write_text("a: {b: [\n")
    with pytest.raises(StackError, match="not valid YAML"):
        Stack("rdja", params_file=bad)
    with pytest.raises(StackError, match="cannot read"):
        read_params_file(tmp_path / "missing.yaml")
    stack = Stack("rdja", nodes=[NodeSpec("x", "rdja_control", "no_such_node")])
    with pytest.raises(StackError, match="no executable"):
        stack.start()
    assert stack.children == []


def test_parameter_option_syntax() -> None:
    assert parse_param("impedance_controller:Kd:=200.0") == ("impedance_controller", "Kd", 200.0)
    assert parse_param("can_motor_driver:simulate:=true") == ("can_motor_driver", "simulate", True)
    assert parse_param("spring_deflection_estimator:torque_sensor_topic:=/ft") == (
        "spring_deflection_estimator", "torque_sensor_topic", "/ft")
    with pytest.raises(Exception, match="NODE:NAME:=VALUE"):
        parse_param("Kd=200")


def test_example_parameter_files_are_valid() -> None:
    folder = Path(__file__).resolve().parents[1] / "rdja_control" / "config"
    files = sorted(folder.glob("stack_*.yaml"))
    assert {f.name for f in files} >= {"stack_rdja.yaml", "stack_arm.yaml"}
    for f in files:
        data = read_params_file(f)
        mech = "arm" if "arm" in f.name else "rdja"
        nodes = {s.name for s in graph_for(mech, sim=True)}
        assert set(data) <= nodes | {"/**"}, f"{f.name} names nodes outside the {mech} graph"


def test_composed_is_one_process_with_node_scoped_parameters(tmp_path: Path) -> None:
    f = tmp_path / "p.yaml"
    f.write_text("arm_1m2b_controller:\n  ros__parameters:\n    co_contraction: 30.0\n")
    stack = Stack("arm", sim=True, lockstep=True, params_file=f,
                  params={"arm_1m2b_controller": {"co_contraction": 20.0}})
    [(spec, cmd)] = stack.processes()
    assert spec.executable == "composed_stack" and Path(cmd[0]).name == "composed_stack"
    assert cmd[1:4] == ["--mechanism", "arm", "--ros-args"]
    assert Path(cmd[cmd.index("--params-file") + 1]) == f.resolve()
    for arg in ("can_motor_driver:simulate:=true", "can_motor_driver:lockstep:=true",
                "can_motor_driver:hardware:=salvucci2013", "spring_deflection_estimator:mechanism:=arm",
                "arm_1m2b_controller:co_contraction:=20.0"):
        assert arg in cmd, (arg, cmd)
    assert cmd.index("--params-file") < cmd.index("arm_1m2b_controller:co_contraction:=20.0")
    assert not any("use_sim_time" in a for a in cmd)      # composed nodes get every sample synchronously
    separate = Stack("rdja", sim=True, lockstep=True, composed=False)
    assert [s.name for s, _ in separate.processes()] == [
        "can_motor_driver", "spring_deflection_estimator", "impedance_controller"]
    assert "use_sim_time:=true" in separate.command(separate.specs[1])


def test_a_recording_goes_to_the_container_or_to_an_rdja_bag_process(tmp_path: Path) -> None:
    bag = tmp_path / "bag"
    rec = Recording(bag, topics=("rdja/joint_states", "/diagnostics"), params_from=("impedance_controller",),
                    on_request=True)
    cmd = Stack("rdja", sim=True, record=rec).container_command()
    ros = cmd.index("--ros-args")
    assert cmd[1:ros] == ["--mechanism", "rdja", "--record", str(bag), "--record-topics", "rdja/joint_states",
                          "/diagnostics", "--record-params-from", "impedance_controller", "--record-on-request"]
    separate = Stack("rdja", sim=True, composed=False, record=Recording(bag)).processes()
    assert [spec.name for spec, _ in separate][-1] == RECORDER
    recorder = separate[-1][1]
    assert recorder[1:6] == ["-m", "rdja_control.tools.bag_cli", "record", "-o", str(bag)]
    assert "rdja/actuator_states" in recorder and "rdja/sim/ground_truth" in recorder   # the mechanism's topics
    with pytest.raises(StackError, match="composed"):
        Stack("rdja", sim=True, composed=False, record=rec)
    bag.mkdir()
    with pytest.raises(StackError, match="never overwritten"):
        Stack("rdja", sim=True, record=Recording(bag))


def test_plant_option_becomes_the_drivers_sim_plant(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """``--plant``: a preset as it is, a file as its absolute path, both checked before anything starts; it
    needs --sim and the RDJ-DA."""
    cmd = stack_of(["--sim", "--plant", "realistic"]).container_command()
    assert "can_motor_driver:sim_plant:=realistic" in cmd
    separate = stack_of(["--sim", "--separate", "--plant", "realistic"])
    assert "sim_plant:=realistic" in separate.command(separate.specs[0])
    data = yaml.safe_load(config_path("realistic").read_text())
    (tmp_path / "mine.yaml").write_text(yaml.safe_dump(data))
    monkeypatch.chdir(tmp_path)
    cmd = stack_of(["--sim", "--plant", "mine.yaml"]).container_command()
    assert f"can_motor_driver:sim_plant:={tmp_path / 'mine.yaml'}" in cmd
    data["nonideal"]["seed"] = -3
    (tmp_path / "bad.yaml").write_text(yaml.safe_dump(data))
    for argv, needle in ((["--sim", "--plant", "bad.yaml"], "bad.yaml: nonideal: seed: must be an integer >= 0"),
                         (["--plant", "realistic"], "it needs --sim"),
                         (["--sim", "--mechanism", "arm", "--plant", "realistic"], "not the arm's"),
                         (["--sim", "--plant", "nowhere"], "unknown plant 'nowhere'")):
        with pytest.raises(StackError, match=needle):
            stack_of(argv)
