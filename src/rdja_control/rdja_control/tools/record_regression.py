"""(Re)record the replay regression session of ``impedance_controller`` (tests/test_replay_regression.py).

    python -m rdja_control.tools.record_regression                       # into tests/data/impedance_regression
    python -m rdja_control.tools.record_regression --out DIR --domain-id 90

Run it when the control law changes on purpose: the test then compares the new law against itself, so
read the diff of the commands it prints first. What it does:

1. the simulated nagai2011 RDJ-DA joint in lockstep (``can_motor_driver`` with ``simulate:=true``, ``lockstep:=true``
   and a long ``lockstep_wait``, so the joint waits for the controller) and the estimator;
2. ``rdja-bag record`` of ``rdja/joint_states``, ``rdja/external_wrench``, ``rdja/actuator_commands``,
   ``rdja/reference`` and ``rdja/sim/external_wrench``, then ``impedance_controller`` (default parameters
   but ``input_timeout``), so its very first step is in the bag;
3. :data:`SCRIPT`, by the joint's time from the controller's first command: external-torque steps on the
   simulated link, a reference step and a live Kd change (through the parameter service);
4. the bag closed, each live event placed at the sample it acted from and the whole session verified by
   replaying it into fresh controllers (:func:`rdja_control.tools.regression.locate_events`); only a
   session that replays within the tolerance replaces the one in ``--out`` (``session.yaml`` + the bag).

A recording whose first controller step slipped past the recorder (the two discover each other
concurrently) does not replay; the tool then records again (``--attempts``).
"""

from __future__ import annotations

import argparse
import shutil
import sys
import tempfile
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from geometry_msgs.msg import WrenchStamped
from sensor_msgs.msg import JointState

from rdja_control.tools.demo_graph import BagRecording, DemoError, DemoNode, demo_environment, stamp_ns
from rdja_control.tools.regression import (
    CONTROLLER,
    Event,
    Feeder,
    Session,
    controller_parameters,
    load_session,
    locate_events,
    read_bag,
    write_session_file,
)
from rdja_control.tools.stack import NodeSpec, Stack, StackError
from rdja_msgs_py import qos
from rdja_msgs_py.bags.reading import BagError
from rdja_msgs_py.conversions import joint_state, seconds_to_stamp, wrench_stamped
from rdja_msgs_py.names import OUTPUT_FRAME, RDJA

__all__ = ["SCRIPT", "Step", "main", "record_session"]

PROG = "python -m rdja_control.tools.record_regression"
DEFAULT_OUT = Path("tests/data/impedance_regression")
TOPICS = (RDJA.joint_states, RDJA.external_wrench, RDJA.actuator_commands, RDJA.reference, RDJA.sim_external_wrench)


@dataclass(frozen=True)
class Step:
    """One scripted change at ``t`` s of the joint's time after the controller's first command."""

    t: float
    kind: str        # "torque" (N m on the simulated link), "reference" (rad), "Kd" (N m/rad)
    value: float


#: The session: about 2 s at 1 kHz (~2100 samples, ~1 MB).
SCRIPT = (Step(0.2, "torque", 3.0), Step(0.6, "reference", 0.05), Step(1.0, "Kd", 150.0),
          Step(1.5, "torque", -2.0), Step(2.0, "end", 0.0))


def _driver() -> NodeSpec:
    return NodeSpec("can_motor_driver", "rdja_drivers", "can_motor_driver",
                    {"simulate": True, "lockstep": True, "lockstep_wait": 5.0})


def _record(bag: Path, domain_id: int, logs: Path, say: Any) -> list[Event]:
    """Record one session into ``bag``; the planned events in their order (stamps not yet known)."""
    env = demo_environment(domain_id)
    base = Stack("rdja", nodes=[_driver(), NodeSpec("spring_deflection_estimator", "rdja_control",
                                                    "spring_deflection_estimator")],
                 domain_id=domain_id, log_dir=logs)
    controller = Stack("rdja", nodes=[NodeSpec(CONTROLLER, "rdja_control", CONTROLLER,
                                               {"input_timeout": 2.0})], domain_id=domain_id, log_dir=logs)
    planned: list[Event] = []
    recording: BagRecording | None = None
    demo: DemoNode | None = None
    try:
        base.start()
        demo = DemoNode(domain_id, name="rdja_regression_recorder")
        ref = demo.node.create_publisher(JointState, RDJA.reference, qos.COMMAND_INPUT)
        torque = demo.node.create_publisher(WrenchStamped, RDJA.sim_external_wrench, qos.COMMAND_INPUT)
        demo.watch(JointState, RDJA.joint_states)
        demo.watch(JointState, RDJA.actuator_commands)
        recording = BagRecording(bag, TOPICS, env)
        recording.wait_ready(["/" + RDJA.joint_states, "/" + RDJA.external_wrench, "/" + RDJA.reference,
                              "/" + RDJA.sim_external_wrench], timeout=60.0)
        say("recorder ready; starting impedance_controller")
        controller.start()
        demo.wait_for(lambda: demo is not None and demo.latest(RDJA.actuator_commands)[1] >= 1, 90.0,
                      "the controller's first command", base)
        # The nodes' set-point subscriptions are volatile: wait for them (and the recorder's) to match.
        demo.wait_for(lambda: ref.get_subscription_count() >= 2 and torque.get_subscription_count() >= 2, 30.0,
                      "the controller, the plant and the recorder on the set-point topics", base)
        first, _ = demo.latest(RDJA.actuator_commands)
        t0 = stamp_ns(first.header.stamp) * 1e-9
        for step in SCRIPT:
            def reached(t: float = t0 + step.t) -> bool:
                assert demo is not None
                msg, _ = demo.latest(RDJA.joint_states)
                controller.check()
                return stamp_ns(msg.header.stamp) * 1e-9 >= t
            demo.wait_for(reached, 120.0, f"{step.t:g} s of the joint's time", base)
            now = seconds_to_stamp(t0 + step.t)
            if step.kind == "torque":
                torque.publish(wrench_stamped(now, OUTPUT_FRAME, torque=(0.0, 0.0, step.value)))
            elif step.kind == "reference":
                ref.publish(joint_state(now, ("output",), position=(step.value,), velocity=(0.0,)))
                planned.append(Event(0, "reference", value=step.value))
            elif step.kind == "Kd":
                result = demo.set_parameters(CONTROLLER, {"Kd": step.value})[0]
                if not result.successful:
                    raise DemoError(f"{CONTROLLER} refused Kd = {step.value:g}: {result.reason}")
                planned.append(Event(0, "parameter", name="Kd", value=step.value))
            say(f"  t = {step.t:4.2f} s: {step.kind} {step.value:g}")
        rc = recording.stop()
        if rc != 0:
            raise DemoError(f"rdja-bag record exited with {rc}:\n{recording.output_text()}")
    finally:
        if recording is not None and recording.popen.poll() is None:
            recording.stop()
        if demo is not None:
            demo.close()
        controller.stop()
        base.stop()
    return planned


def _runner(domain_id: int, logs: Path) -> Any:
    """``run(session)``: the commands of a fresh controller for the session (a new process each time)."""
    def run(session: Session) -> dict[int, tuple[float, float]]:
        stack = Stack("rdja", nodes=[NodeSpec(CONTROLLER, "rdja_control", CONTROLLER,
                                              controller_parameters(session))], domain_id=domain_id, log_dir=logs)
        stack.start()
        try:
            with Feeder(domain_id) as feeder:
                feeder.wait_connected(alive=stack.check)
                return feeder.replay(session, alive=stack.check)
        finally:
            stack.stop()
    return run


def record_session(out: Path, domain_id: int, attempts: int = 3, say: Any = print) -> Session:
    """Record, locate and verify a session; it replaces ``out`` only when verified."""
    work = Path(tempfile.mkdtemp(prefix="rdja-regression-"))
    for attempt in range(1, attempts + 1):
        session_dir = work / f"attempt{attempt}"
        session_dir.mkdir()
        bag = session_dir / "bag"
        say(f"recording attempt {attempt} into {bag}")
        planned = _record(bag, domain_id, work / "logs", say)
        try:
            rec = read_bag(bag)
            session = Session(path=session_dir, bag=bag, samples=tuple(rec.samples), commands=rec.commands,
                              parameters=rec.parameters, unanswered=rec.unanswered)
            say(f"recorded {len(rec.samples)} answered samples ({rec.unanswered} not answered: before the "
                "controller's first command)")
            located, log = locate_events(session, planned, _runner(domain_id, work / "logs"))
        except (BagError, DemoError) as exc:
            say(f"attempt {attempt} does not replay: {exc}")
            continue
        for line in log:
            say(f"  {line}")
        description = (f"{len(located.samples)} samples of the simulated nagai2011 joint at 1 kHz (lockstep): "
                       + "; ".join(f"t = {s.t:g} s {s.kind} {s.value:g}" for s in SCRIPT if s.kind != "end"))
        write_session_file(located, description, {
            "driver": {"simulate": True, "lockstep": True, "lockstep_wait": 5.0},
            "controller": {"input_timeout": 2.0}, "script": [vars(s) for s in SCRIPT],
            "recorded_at": time.strftime("%Y-%m-%d %H:%M:%S"), "tool": PROG})
        if out.exists():
            shutil.rmtree(out)
        out.parent.mkdir(parents=True, exist_ok=True)
        shutil.copytree(session_dir, out)
        shutil.rmtree(work, ignore_errors=True)
        final = load_session(out)
        size = sum(f.stat().st_size for f in out.rglob("*") if f.is_file())
        say(f"wrote {out}: {len(final.samples)} samples, {len(final.events)} events, {size / 1024:.0f} KiB")
        return final
    raise DemoError(f"no recording replayed in {attempts} attempts (recordings and logs kept in {work})")


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog=PROG, description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", type=Path, default=DEFAULT_OUT, help=f"session directory (default {DEFAULT_OUT})")
    ap.add_argument("--domain-id", type=int, default=65, help="ROS_DOMAIN_ID of the graphs (default 65)")
    ap.add_argument("--attempts", type=int, default=3, help="recordings to try (default 3)")
    args = ap.parse_args(argv)
    try:
        record_session(args.out, args.domain_id, args.attempts)
    except (DemoError, StackError, BagError, OSError) as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
