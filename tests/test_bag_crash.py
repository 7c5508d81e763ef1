"""Recorders that fail or die, in wall clock: a full disk never takes the composed loop down, and a bag whose
recorder was killed with SIGKILL is made readable again by ``rdja-bag reindex``.

The full disk is a real one: a tmpfs of a few MiB mounted for the test (root, as on the developers'
machines and in CI), where the bag's writes fail with ENOSPC as on a full disk. Where the test cannot
mount one, the composed process runs with RLIMIT_FSIZE at the same size and SIGXFSZ ignored: its writes
past the limit fail with EFBIG, as a full disk fails them with ENOSPC (both are OSErrors of ``write``;
the limit applies to every file the process writes, so its log files must stay under it, which they do).

The kill tests kill the recorder 0.2 s after one of its /diagnostics statuses: every message that status
counts as taken must be in the reindexed bag (the writer flushes its chunks at least every 0.1 s, the
in-process one 20 ms later; what the recorder had not taken yet, a loaded host's lag, is not the writer's
to keep). For the in-process recorder, which takes every sample in the publishing thread, every sample a
second subscriber received within the bag's span must be in it too (a separate ``rdja-bag record`` can
lose samples to a loaded host before it takes them: the middleware's history drops those, not the bag).
Each topic of the recording must be there, ``rdja-validate`` must identify the joint's admittance from the
stepped sine the test applied (eq. 1: Kd = 50 N m/rad of the default controller) and the MCAP project's
reader must decode every message. A host that made the loop miss more than ``STEP_MISSED_MAX`` of its SYNCs
during the sweep, or a separate recorder that lost as many of its joint states (a loss the test allows it), has
no admittance to identify: there the bag's checks stand and the identification, if it fails or misses Kd, is
not judged (the test says so and is skipped, as test_composed's wall-clock sweep is).
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import WrenchStamped
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rclpy.serialization import deserialize_message
from rdja_testing import Graph, NodeProcess, Probe, Recorder, ros_args
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger
from test_composed import STEP_MISSED_MAX, driver_cycles
from test_control_impedance import apply_load, output_load, send_until_applied

from rdja_control.tools.bag_cli import main as bag_main
from rdja_control.tools.stack import executable
from rdja_control.tools.validate_cli import main as validate_main
from rdja_control.validation.excitation import stepped_sine
from rdja_msgs_py import qos
from rdja_msgs_py.bags.reading import open_bag, raw_messages
from rdja_msgs_py.conversions import seconds_to_stamp, stamp_to_seconds, wrench_stamped
from rdja_msgs_py.names import DIAGNOSTICS, OUTPUT_FRAME, RDJA

pytestmark = pytest.mark.system

RDJA_BAG = shutil.which("rdja-bag")
KD = 50.0                 # N m/rad: the impedance controller's default stiffness
DISK = 4 * 1024 * 1024    # bytes: the full disk's size (the bag fills it in a few seconds)
FLUSHED = 0.2             # s: what a SIGKILL may lose at most (module docstring)


@contextlib.contextmanager
def full_disk(where: Path) -> Iterator[list[str]]:
    """A directory on a filesystem of :data:`DISK` bytes; yields the command prefix that the process writing
    there needs ([] on a tmpfs; the RLIMIT_FSIZE wrapper where no tmpfs can be mounted)."""
    where.mkdir()
    mounted = os.geteuid() == 0 and subprocess.run(
        ["mount", "-t", "tmpfs", "-o", f"size={DISK}", "rdja-test-disk", str(where)],
        capture_output=True, check=False).returncode == 0
    try:
        if mounted:
            yield []
        else:
            yield [sys.executable, "-c",
                   "import os, resource, signal, sys; signal.signal(signal.SIGXFSZ, signal.SIG_IGN); "
                   f"resource.setrlimit(resource.RLIMIT_FSIZE, ({DISK}, {DISK})); os.execv(sys.argv[1], sys.argv[1:])"]
    finally:
        if mounted:
            subprocess.run(["umount", "-l", str(where)], capture_output=True, check=False)


def _composed(graph: Graph, args: Sequence[str], prefix: Sequence[str] = (), **params: Any) -> NodeProcess:
    cmd = [*prefix, str(executable("rdja_control", "composed_stack")), *args,
           *ros_args({"can_motor_driver:simulate": True, **params})]
    return graph.run("composed_stack", cmd)


def _recorder_status(diagnostics: Recorder) -> list[Any]:
    return [st for m in diagnostics.messages for st in m.status if st.name == "/rdja_bag_recorder"]


def _stamp_ns(m: Any) -> int:
    return int(m.header.stamp.sec) * 1_000_000_000 + int(m.header.stamp.nanosec)


def _bag_stamps(bag: Path, topic: str) -> set[int]:
    with open_bag(bag) as reader:
        conns = [c for c in reader.connections if c.topic == topic]
        return {_stamp_ns(deserialize_message(d, JointState)) for _, _, d in raw_messages(reader, conns, str(bag))}


def _output_angle(m: JointState) -> float:
    return float(m.position[list(m.name).index("output")])


def test_a_full_disk_and_stop_leave_the_composed_loop_running(graph: Graph, probe: Probe, tmp_path: Path) -> None:
    tau = 2.0                                  # N m on the output: held at q = tau / Kd (eq. 42)
    truth = probe.subscribe(JointState, RDJA.sim_ground_truth)
    diagnostics = probe.subscribe(DiagnosticArray, DIAGNOSTICS, qos.DIAGNOSTICS)
    with full_disk(tmp_path / "disk") as prefix:
        bag = tmp_path / "disk" / "bag"
        node = _composed(graph, ["--record", str(bag)], prefix)
        probe.wait_for(lambda: len(truth) > 500, 60.0, "the composed loop running", graph)
        load = probe.publisher(WrenchStamped, RDJA.sim_external_wrench, qos.COMMAND_INPUT)
        probe.wait_matched(load, 20.0, graph)
        apply_load(probe, load, tau)
        send_until_applied(probe, load, truth, tau)

        # The disk fills: the writer's error, on /diagnostics; the loop goes on.
        probe.wait_for(lambda: any(st.level == DiagnosticStatus.ERROR for st in _recorder_status(diagnostics)),
                       60.0, "the recorder reporting the full disk", graph,
                       lambda: [(st.level, st.message) for st in _recorder_status(diagnostics)[-3:]])
        error = next(st for st in _recorder_status(diagnostics) if st.level == DiagnosticStatus.ERROR)
        os_error = "No space left on device" if not prefix else "File too large"
        assert os_error in error.message, error.message

        stopped = probe.call(Trigger, "/rdja_bag_recorder/stop", Trigger.Request(), timeout=30.0)
        assert not stopped.success and os_error in stopped.message and "rdja-bag reindex" in stopped.message, \
            stopped.message
        t_stop = time.monotonic()
        again = probe.call(Trigger, "/rdja_bag_recorder/stop", Trigger.Request(), timeout=30.0)
        assert not again.success, again.message

        # The driver goes on publishing, the controller holds the joint at tau / Kd under the load.
        n0 = len(truth)
        time.sleep(2.0)
        graph.check_alive()
        after = truth.since(t_stop + 1.0)
        assert len(truth) - n0 > 1000, f"{len(truth) - n0} samples in 2 s after ~/stop"
        stamps = [_stamp_ns(m) for m in after]
        assert (max(stamps) - min(stamps)) * 1e-9 > 0.8, "the samples' stamps advance with the wall clock"
        q = [_output_angle(m) for m in after]
        assert all(output_load(m) == tau for m in after)
        assert float(np.mean(q)) == pytest.approx(tau / KD, rel=0.05)
        # The failed bag stays reported after ~/stop.
        n_status = len(_recorder_status(diagnostics))
        probe.wait_for(lambda: len(_recorder_status(diagnostics)) > n_status, 10.0,
                       "the recorder's status after ~/stop", graph)
        last = _recorder_status(diagnostics)[-1]
        assert last.level == DiagnosticStatus.ERROR and os_error in last.message, last.message

        # What the full disk holds is whole chunks: reindexed where there is room, a readable bag.
        assert node.interrupt() == 0, node.output()[-3000:]
        salvaged = tmp_path / "salvaged"
        shutil.copytree(bag, salvaged)
    assert RDJA_BAG is not None
    done = subprocess.run([RDJA_BAG, "reindex", str(salvaged)], capture_output=True, text=True, timeout=120,
                          check=False)
    assert done.returncode == 0, done.stderr
    assert len(_bag_stamps(salvaged, "/" + RDJA.actuator_states)) > 1000


def test_rdja_bag_record_on_a_full_disk_reports_goes_on_and_exits_1(graph: Graph, probe: Probe,
                                                                     tmp_path: Path) -> None:
    """``rdja-bag record`` itself: the full disk is ERROR on /diagnostics, the process goes on (other topics'
    messages are dropped, counted), and it exits with 1, saying what is left and how to salvage it."""
    diagnostics = probe.subscribe(DiagnosticArray, DIAGNOSTICS, qos.DIAGNOSTICS)
    states = probe.publisher(JointState, "/rdja/joint_states", qos.CONTROL)
    big = JointState()
    big.name = [f"joint{i}" for i in range(64)]
    big.position = [0.1 * i for i in range(64)]
    big.effort = [0.0] * 64
    with full_disk(tmp_path / "disk") as prefix:
        bag = tmp_path / "disk" / "bag"
        assert RDJA_BAG is not None
        rec = graph.run("record", [*prefix, RDJA_BAG, "record", "-o", str(bag), "--no-params", "rdja/joint_states"])
        probe.wait_matched(states, 30.0, graph)
        os_error = "No space left on device" if not prefix else "File too large"
        deadline = time.monotonic() + 60.0
        while not any(st.level == DiagnosticStatus.ERROR for st in _recorder_status(diagnostics)):
            assert time.monotonic() < deadline, f"no ERROR from the recorder:\n{rec.output()[-2000:]}"
            for _ in range(50):                  # about 3 KiB each: the disk fills in a few seconds
                big.header.stamp = probe.now()
                states.publish(big)
            time.sleep(0.005)
            graph.check_alive()
        error = next(st for st in _recorder_status(diagnostics) if st.level == DiagnosticStatus.ERROR)
        assert os_error in error.message, error.message
        n = len(_recorder_status(diagnostics))
        probe.wait_for(lambda: len(_recorder_status(diagnostics)) > n, 10.0, "the recorder's next status", graph)
        graph.check_alive()                          # (still running, still reporting)
        assert _recorder_status(diagnostics)[-1].level == DiagnosticStatus.ERROR
        assert rec.interrupt() == 1, rec.output()[-3000:]
        out = rec.output()
        assert f"rdja-bag reindex {bag}" in out and os_error in out and "messages dropped" in out, out[-3000:]


class _Sweep(threading.Thread):
    """A stepped sine of the output torque (eq. 43's dwells) in wall clock: each 1 ms sample stamped with the
    time it is to act at, published up to :attr:`AHEAD` s before it (the plant applies a wrench from its stamp,
    so a test process the host does not run for a while does not thin the excitation)."""

    #: s: how far ahead of the clock the samples go out.
    AHEAD = 0.2

    def __init__(self, probe: Probe, load: Any) -> None:
        super().__init__(daemon=True)
        self.probe, self.load = probe, load
        self.plan = stepped_sine(np.geomspace(10.0, 60.0, 5), 2.0, 1e-3, settle_time=0.15, cycles=3)
        self.done = threading.Event()
        self.span = (0, 0)                         # ns: the stamps of the first and the last sample sent

    def _now(self) -> float:
        return stamp_to_seconds(self.probe.now())

    def run(self) -> None:
        u = self.plan.u
        t0 = self._now() + 0.1                     # s: the first sample's stamp
        self.span = (round(t0 * 1e9), round((t0 + (len(u) - 1) * 1e-3) * 1e9))
        k = 0
        while k < len(u):
            horizon = self._now() + self.AHEAD
            while k < len(u) and t0 + k * 1e-3 < horizon:
                self.load.publish(wrench_stamped(seconds_to_stamp(t0 + k * 1e-3), OUTPUT_FRAME,
                                                 torque=(0.0, 0.0, float(u[k]))))
                k += 1
            time.sleep(0.01)
        time.sleep(max(0.0, t0 + len(u) * 1e-3 - self._now() + 0.01))    # the last one acted: then zero
        apply_load(self.probe, self.load, 0.0)
        self.done.set()


def _cli(capsys: pytest.CaptureFixture[str], main: Any, *argv: str) -> tuple[int, str, str]:
    """A tool's ``main`` run in this process (as its console script runs it): exit code, stdout, stderr."""
    capsys.readouterr()
    rc = main(list(argv))
    out = capsys.readouterr()
    return rc, out.out, out.err


def _kill_and_reindex(graph: Graph, probe: Probe, capsys: pytest.CaptureFixture[str], recorder: NodeProcess,
                      bag: Path, samples: dict[str, Recorder], load: Any, gapless: bool) -> dict[str, Any]:
    """Sweep, then SIGKILL the recorder :data:`FLUSHED` s after one of its statuses; reindex, and check the bag
    against the messages that status counted and (``gapless``: a recorder that takes every message in the
    publishing process) those ``samples`` received."""
    diagnostics = probe.subscribe(DiagnosticArray, DIAGNOSTICS, qos.DIAGNOSTICS)
    before = driver_cycles(probe, graph, diagnostics)
    sweep = _Sweep(probe, load)
    sweep.start()
    probe.wait_for(sweep.done.is_set, 60.0, "the stepped sine", graph)
    after = driver_cycles(probe, graph, diagnostics)
    sent, missed = after[0] - before[0], after[1] - before[1]
    n = len(_recorder_status(diagnostics))
    probe.wait_for(lambda: len(_recorder_status(diagnostics)) > n, 10.0, "a status of the recorder", graph)
    t_status, status = next((t, st) for t, m in reversed(diagnostics.items) for st in m.status
                            if st.name == "/rdja_bag_recorder")
    taken = {kv.key: int(kv.value) for kv in status.values if kv.key in samples}
    time.sleep(max(0.0, t_status + FLUSHED - time.monotonic()))
    os.kill(recorder.popen.pid, signal.SIGKILL)
    recorder.popen.wait(10.0)
    assert not (bag / "metadata.yaml").exists(), "killed: no metadata.yaml"
    rc, _, err = _cli(capsys, bag_main, "info", str(bag))
    assert rc == 2 and f"rdja-bag reindex {bag}" in err, err

    assert RDJA_BAG is not None
    done = subprocess.run([RDJA_BAG, "reindex", str(bag)], capture_output=True, text=True, timeout=120, check=False)
    assert done.returncode == 0 and "reindexed" in done.stdout, (done.stdout, done.stderr)
    rc, out, err = _cli(capsys, bag_main, "info", str(bag), "--json")
    assert rc == 0, err
    summary = json.loads(out)
    counts = {t["name"]: t["count"] for t in summary["topics"]}
    for topic, rec in samples.items():
        # What the recorder had taken 0.2 s before the kill is in the file (flushed every 0.1 s) ...
        assert counts[topic] >= taken[topic] > 1000, (topic, counts[topic], taken)
        if gapless:   # ... and nothing is missing in between: every sample the other subscriber got in its span
            recorded = _bag_stamps(bag, topic)
            between = {s for m in rec.messages if min(recorded) <= (s := _stamp_ns(m)) <= max(recorded)}
            assert between <= recorded, f"{topic}: {len(between - recorded)} of {len(between)} samples missing"
    assert {"/" + t for t in (RDJA.joint_states, RDJA.sim_external_wrench)} <= set(counts), counts

    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    with (bag / meta["relative_file_paths"][0]).open("rb") as f:
        decoded = sum(1 for _ in make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages())
    assert decoded == meta["message_count"] == summary["messages"]

    rc, out, _ = _cli(capsys, bag_main, "reindex", str(bag))
    assert rc == 0 and "nothing to do" in out, out

    rc, out, err = _cli(capsys, validate_main, str(bag), "--json", "--no-progress")
    report = json.loads(out) if rc in (0, 1) else {}   # (1: identified, beyond the tolerance of the recorded Kd)
    identified = rc in (0, 1) and report["Kd"] == pytest.approx(KD, rel=0.15)
    a, b = sweep.span
    kept = sum(1 for ns in _bag_stamps(bag, "/" + RDJA.joint_states) if a <= ns <= b) / ((b - a) / 1e6 + 1)
    loop = f"{missed} of {sent} SYNCs missed during the sweep, {kept:.1%} of its joint states in the bag"
    print(f"the sweep: {loop}")
    if not identified and (missed > STEP_MISSED_MAX * sent or kept < 1.0 - STEP_MISSED_MAX):
        pytest.skip(f"the bag is whole, but the host did not keep the 1 kHz loop or the recorder with it ({loop}): "
                    f"its identification ({report.get('Kd', err.strip()[:200])}) is not judged")
    assert rc in (0, 1), f"{err} ({loop})"
    assert report["Kd"] == pytest.approx(KD, rel=0.15), (report, loop)
    return summary


def test_a_killed_rdja_bag_record_is_reindexed(graph: Graph, probe: Probe, tmp_path: Path,
                                               capsys: pytest.CaptureFixture[str]) -> None:
    samples = {"/" + RDJA.actuator_states: probe.subscribe(JointState, RDJA.actuator_states)}
    _composed(graph, [])
    probe.wait_for(lambda: all(len(r) > 500 for r in samples.values()), 60.0, "the composed loop running", graph)
    load = probe.publisher(WrenchStamped, RDJA.sim_external_wrench, qos.COMMAND_INPUT)
    probe.wait_matched(load, 20.0, graph)
    bag = tmp_path / "bag"
    assert RDJA_BAG is not None
    # (the topics rdja-validate reads: a separate recorder of every topic lags on a loaded host)
    recorder = graph.run("record", [RDJA_BAG, "record", "-o", str(bag), RDJA.joint_states, RDJA.sim_external_wrench,
                                    RDJA.actuator_states])
    probe.wait_for(lambda: "recorded the" in recorder.output() and "recording /rdja/sim/external_wrench"
                   in recorder.output(), 60.0, "the recorder's parameters and topics", graph)
    summary = _kill_and_reindex(graph, probe, capsys, recorder, bag, samples, load, gapless=False)
    assert summary["parameters"]["/impedance_controller"]["Kd"] == KD     # kept in the file at the start


def test_a_killed_composed_recording_is_reindexed(graph: Graph, probe: Probe, tmp_path: Path,
                                                  capsys: pytest.CaptureFixture[str]) -> None:
    samples = {"/" + RDJA.actuator_states: probe.subscribe(JointState, RDJA.actuator_states)}
    bag = tmp_path / "bag"
    node = _composed(graph, ["--record", str(bag)])
    probe.wait_for(lambda: all(len(r) > 500 for r in samples.values()), 60.0, "the composed loop running", graph)
    load = probe.publisher(WrenchStamped, RDJA.sim_external_wrench, qos.COMMAND_INPUT)
    probe.wait_matched(load, 20.0, graph)
    probe.wait_for(lambda: "recording /rdja/sim/external_wrench" in node.output(), 30.0,
                   "the recorder taking the load over DDS", graph)
    summary = _kill_and_reindex(graph, probe, capsys, node, bag, samples, load, gapless=True)
    assert summary["parameters"]["/impedance_controller"]["Kd"] == KD
    assert {"/" + t for t in (RDJA.actuator_commands, RDJA.external_wrench, RDJA.sim_ground_truth)} <= {
        t["name"] for t in summary["topics"]}
