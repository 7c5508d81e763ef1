"""``rdja-calibrate run``: the calibration experiment through the graph, recorded into a bag.

Where it runs (``--sim``, ``--running``, or by default decided so): the tool looks ``DISCOVERY`` s for a
publisher of ``rdja/actuator_states`` on its ROS domain.

* none (or ``--sim``): it starts the simulated stack itself, composed and in lockstep (``rdja-stack --sim
  --lockstep``'s container with ``--calibrate``: ``rdja_calibration``, :mod:`rdja_control.composed.calibration`,
  in the controller's place, so the plant waits for every command), on the simulated plant ``--plant`` (a
  preset or a plant file; default the nominal set's own), and records the bag in the container
  (:class:`~rdja_control.tools.stack_recording.Recording`, the in-process recorder);
* one (or ``--running``): a driver runs (a bench, or a separate simulated stack); the tool runs
  ``rdja_calibration`` in its own process and records with ``rdja-bag record``. The driver must take its
  commands from DDS (``can_motor_driver`` as its own process; a composed container takes them only from its
  own controller) and no controller may publish ``rdja/actuator_commands`` (stop it first): the experiment
  commands the drives itself. The known load ``sim/external_wrench`` reaches a simulated plant; on a bench,
  apply the calibrated load and record it (``--load-topic`` of ``fit``), or fit with a reference.

Either way: ``/rdja_calibration/start``, the experiment's progress on its /diagnostics status every few
seconds, the bag closed at its end; ``OUT/run.json`` says what ran (the plan's phases, the plant, the bag).
An aborted experiment (the joint beyond its safe range) or a node that dies is an error.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TextIO

import yaml

from rdja_control.composed.calibration import NODE_NAME, STATUS
from rdja_control.tools.demo_graph import BagRecording, DemoError, DemoNode, demo_environment, unclean_exits
from rdja_control.tools.plant_option import PlantOptionError, plant_value
from rdja_control.tools.stack import Recording, Stack, StackError
from rdja_msgs_py.names import DIAGNOSTICS, RDJA

__all__ = ["BAG_TOPICS", "DISCOVERY", "RunOptions", "run_experiment"]

#: What the run records (ground truth too, for a look: the fit never reads it).
BAG_TOPICS = (RDJA.actuator_states, RDJA.actuator_commands, RDJA.sim_external_wrench, RDJA.sim_ground_truth,
              RDJA.joint_states, RDJA.external_wrench)
#: Seconds the tool looks for a running driver before it starts the simulated stack.
DISCOVERY = 2.0
START = f"/{NODE_NAME}/start"
RECORD_SERVICE = "/rdja_bag_recorder/record"
STOP_SERVICE = "/rdja_bag_recorder/stop"
#: The driver's safety status (a fault stop during the experiment ends it).
DRIVER_SAFETY = "can_motor_driver: safety"


@dataclass(frozen=True)
class RunOptions:
    """What ``rdja-calibrate run`` does (see ``rdja-calibrate run --help``); ``where``: sim, running or auto."""

    out: Path
    domain_id: int
    where: str = "auto"
    plant: str | None = None
    parameter_set: str = "nagai2011"
    scale: float = 1.0
    echo: bool = False
    timeout: float = 900.0


def _say(stream: TextIO, text: str) -> None:
    print(text, file=stream, flush=True)


def _driver_running(demo: DemoNode, wait: float) -> bool:
    deadline = time.monotonic() + wait
    while time.monotonic() < deadline:
        if demo.node.count_publishers(f"/{RDJA.actuator_states}") > 0:
            return True
        time.sleep(0.1)
    return False


def run_experiment(opts: RunOptions, stream: TextIO) -> dict[str, Any]:
    """Run the experiment (module docstring); the run's document (also written to ``OUT/run.json``)."""
    if not (math.isfinite(opts.scale) and 0.1 <= opts.scale <= 10.0):
        raise DemoError(f"--scale must be in [0.1, 10], got {opts.scale}")
    out = opts.out
    out.mkdir(parents=True, exist_ok=True)
    bag = out / "bag"
    if bag.exists():
        raise DemoError(f"{bag} exists: rdja-calibrate run writes a new bag (choose another --out)")
    demo = DemoNode(opts.domain_id, "rdja_calibrate")
    try:
        where = opts.where
        if where == "auto":
            found = _driver_running(demo, DISCOVERY)
            where = "running" if found else "sim"
            _say(stream, f"where    {'a driver publishes' if found else 'no driver publishes'} /{RDJA.actuator_states} "
                         f"on ROS_DOMAIN_ID {opts.domain_id} (looked {DISCOVERY:g} s): "
                         + ("the experiment runs through it" if found else "starting the simulated stack in lockstep"))
        if where == "running" and opts.plant is not None:
            raise DemoError("--plant is the simulated plant of the stack this tool starts (--sim); a running "
                            "stack has its own")
        doc = _run_sim(opts, demo, bag, stream) if where == "sim" else _run_running(opts, demo, bag, stream)
    finally:
        demo.close()
    from rdja_control.calibration.experiment import plan_experiment
    from rdja_description.params import load_rdja
    from rdja_description.rdja.model import RdjaModel

    plan = plan_experiment(RdjaModel.from_params(load_rdja(opts.parameter_set)), opts.scale)
    doc.update({"where": where, "bag": str(bag), "parameter_set": opts.parameter_set, "scale": opts.scale,
                "domain_id": opts.domain_id, "phases": plan.describe()})
    (out / "run.json").write_text(json.dumps(doc, indent=2) + "\n")
    _say(stream, f"next     rdja-calibrate fit {bag} --write {out / 'calibrated.yaml'}")
    return doc


def _params_file(opts: RunOptions, path: Path, sim_plant: dict[str, Any]) -> Path:
    """The stack's parameter file: the driver in lockstep on the plant, the nominal set for the other nodes."""
    doc = {
        "can_motor_driver": {"ros__parameters": {"lockstep": True, **sim_plant}},
        "spring_deflection_estimator": {"ros__parameters": {"parameter_set": opts.parameter_set}},
        NODE_NAME: {"ros__parameters": {"parameter_set": opts.parameter_set, "scale": float(opts.scale)}},
    }
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    return path


def _run_sim(opts: RunOptions, demo: DemoNode, bag: Path, stream: TextIO) -> dict[str, Any]:
    sim_plant: dict[str, Any] = {}
    plant_doc: dict[str, Any] = {"name": opts.parameter_set, "model": True}
    if opts.plant is not None:
        try:
            value, plant = plant_value(opts.plant)
        except PlantOptionError as exc:
            raise DemoError(str(exc)) from None
        sim_plant["sim_plant"] = value
        plant_doc = {"name": plant.name, "source": plant.source, "nonideal": plant.nonideal.describe()}
    logs = opts.out / "logs"
    stack = Stack("rdja", sim=True, lockstep=True, domain_id=opts.domain_id, log_dir=logs,
                  params_file=_params_file(opts, opts.out / "stack_params.yaml", sim_plant),
                  container_args=("--calibrate",), echo=stream if opts.echo else None,
                  record=Recording(bag, topics=(*BAG_TOPICS, DIAGNOSTICS), params_from=(NODE_NAME, "can_motor_driver"),
                                   on_request=True))
    _say(stream, f"graph    can_motor_driver (simulated, lockstep, plant {plant_doc['name']}) and {NODE_NAME} "
                 f"composed in one process (its loop commands the drives); logs in {logs}")
    try:
        stack.start()
    except StackError as exc:
        raise DemoError(str(exc)) from None
    try:
        _wait_ready(demo, stack)
        ok, state = demo.trigger(RECORD_SERVICE, timeout=60.0)
        if not ok:
            raise DemoError(f"{RECORD_SERVICE} failed: {state}")
        _say(stream, f"record   {state}")
        result = _drive(demo, stack, stream, opts.timeout)
        time.sleep(0.2)
        ok, written = demo.trigger(STOP_SERVICE, timeout=120.0)
        if not ok:
            raise DemoError(f"{STOP_SERVICE} failed: {written}")
        _say(stream, f"record   {written}")
    finally:
        codes = stack.stop()
    warning = unclean_exits(codes)
    if warning:
        _say(stream, warning)
    return {**result, "plant": plant_doc, "logs": str(logs)}


def _run_running(opts: RunOptions, demo: DemoNode, bag: Path, stream: TextIO) -> dict[str, Any]:
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter

    from rdja_control.composed.calibration import CalibrationExcitation

    commanders = [i.node_name for i in demo.node.get_publishers_info_by_topic(f"/{RDJA.actuator_commands}")]
    if commanders:
        raise DemoError(f"{', '.join(commanders)} publish /{RDJA.actuator_commands}: stop the controller first (the "
                        "experiment commands the drives itself)")
    node = CalibrationExcitation(context=demo.context, parameter_overrides=[
        Parameter("parameter_set", value=opts.parameter_set), Parameter("scale", value=float(opts.scale))])
    executor = SingleThreadedExecutor(context=demo.context)
    executor.add_node(node)
    import threading

    stop = threading.Event()

    def spin() -> None:
        while not stop.is_set():
            executor.spin_once(timeout_sec=0.05)

    thread = threading.Thread(target=spin, name="rdja-calibrate-spin", daemon=True)
    thread.start()
    recorder = BagRecording(bag, [f"/{t}" for t in BAG_TOPICS if "ground_truth" not in t] + [DIAGNOSTICS],
                            demo_environment(opts.domain_id), params_from=("/can_motor_driver",))
    try:
        recorder.wait_ready([f"/{RDJA.actuator_states}"], timeout=30.0)
        _say(stream, f"record   rdja-bag record into {bag}")
        result = _drive(demo, None, stream, opts.timeout)
    finally:
        code = recorder.stop()
        stop.set()
        thread.join(2.0)
        executor.shutdown()
        node.destroy_node()
    if code != 0:
        raise DemoError(f"rdja-bag record exited with code {code}:\n{recorder.output_text()}")
    return {**result, "plant": {"name": "the running stack's"}}


def _wait_ready(demo: DemoNode, stack: Stack) -> None:
    def ready() -> bool:
        st = demo.diagnostics(STATUS)
        return st is not None and st.get("state") == "waiting"

    demo.wait_for(ready, 90.0, f"{NODE_NAME} (its /diagnostics status)", stack)


def _drive(demo: DemoNode, stack: Stack | None, stream: TextIO, timeout: float) -> dict[str, Any]:
    """Start the experiment and follow it to its end; its figures."""
    deadline = time.monotonic() + 30.0
    while True:
        ok, text = demo.trigger(START, timeout=30.0)
        if ok:
            break
        if time.monotonic() > deadline:
            raise DemoError(f"{START} failed: {text}")
        time.sleep(0.2)
    t0 = time.monotonic()
    _say(stream, f"run      {text}")
    next_report = t0 + 5.0
    status: dict[str, str] = {}
    while True:
        time.sleep(0.2)
        if stack is not None:
            died = stack.dead()
            if died is not None:
                raise DemoError(f"during the experiment: {died}")
        status = demo.diagnostics(STATUS) or {}
        state = status.get("state", "")
        safety = demo.diagnostics(DRIVER_SAFETY) or {}
        if safety.get("fault", "none") != "none":
            raise DemoError(f"the driver stopped the joint during the experiment: {safety.get('fault')}")
        if state == "aborted":
            raise DemoError(f"the experiment was aborted: {status.get('reason', '')}")
        if state == "finished":
            break
        now = time.monotonic()
        if now > t0 + timeout:
            raise DemoError(f"the experiment did not finish within {timeout:g} s: {status}")
        if now >= next_report:
            done = float(status.get("progress_s", "0"))
            total = float(status.get("duration_s", "nan"))
            rate = done / (now - t0) if now > t0 else 0.0
            _say(stream, f"run      {done:6.1f} / {total:.1f} s of the experiment ({status.get('phase', '')}), "
                         f"{rate:.2f}x real time")
            next_report = now + 5.0
    wall = time.monotonic() - t0
    _say(stream, f"run      finished: {status.get('duration_s')} s of the experiment in {wall:.1f} s, "
                 f"{status.get('commands')} commands")
    return {"experiment_s": float(status.get("duration_s", "nan")), "wall_s": wall,
            "commands": int(status.get("commands", "0"))}
