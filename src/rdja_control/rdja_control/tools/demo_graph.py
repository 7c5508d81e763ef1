"""The demo's side of the node graph: its own rclpy node, the torque sweep it applies, the bag recorder.

* :class:`DemoNode`: an rclpy node in a context of its own on the demo's domain, spun by a thread; it keeps
  the newest message of the topics it watches, sets parameters through ``/<node>/set_parameters`` and
  keeps the newest /diagnostics status of every node.
* :class:`TorqueSweep`: publishes the planned external torque on ``rdja/sim/external_wrench``, paced by
  the samples of ``rdja/actuator_states`` (lockstep): it sends the torque of every period up to ``ahead`` s
  after the latest sample, each stamped with the start of its period, and the simulated plant applies a
  wrench stamped ahead from its stamp (a schedule), so the excitation is exact even when this process
  answers late or stalls for less than ``ahead``; a zero-order hold.
* :class:`BagRecording`: ``rdja-bag record`` as a separate process, stopped with SIGINT (the regression
  recording's; the demo records in the graph's process, :class:`rdja_control.tools.stack.Recording`, and
  starts and stops it with :meth:`DemoNode.trigger` on ``/rdja_bag_recorder/record`` and ``stop``).
"""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import rclpy
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.context import Context
from rclpy.executors import ExternalShutdownException, ShutdownException
from rclpy.experimental import EventsExecutor
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from rdja_control.tools.demo_sweep import SweepPlan, SweepSender
from rdja_control.tools.stack import Stack, with_parent_death_signal
from rdja_msgs_py import qos
from rdja_msgs_py.conversions import MessageError, read_stamp_ns_cdr
from rdja_msgs_py.hotpath import HotPath
from rdja_msgs_py.names import DIAGNOSTICS, OUTPUT_FRAME, RDJA
from rdja_msgs_py.publishing import TorqueOut

__all__ = ["SWEEP_QOS", "BagRecording", "DemoError", "DemoNode", "TorqueSweep", "demo_environment", "stamp_ns",
           "unclean_exits"]

#: QoS of the sweep's torque: reliable and transient-local like :data:`rdja_msgs_py.qos.COMMAND_INPUT`, depth 1000.
SWEEP_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.TRANSIENT_LOCAL)


class DemoError(RuntimeError):
    """The demo cannot go on; the message says why (and what to look at)."""


def unclean_exits(codes: dict[str, int]) -> str:
    """The nodes of a stopped stack that did not exit cleanly (exit 0 or by SIGINT / SIGTERM), as a warning line,
    or "" when all did."""
    clean = (0, -signal.SIGINT, -signal.SIGTERM, 128 + signal.SIGINT, 128 + signal.SIGTERM)
    unclean = {n: c for n, c in codes.items() if c not in clean}
    return ("warning  nodes that did not exit cleanly: " + ", ".join(f"{n} ({c})" for n, c in unclean.items())
            if unclean else "")


def stamp_ns(stamp: Time) -> int:
    """A header stamp in ns."""
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


class _Latest:
    """The newest message of a topic and how many arrived."""

    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.msg: Any = None
        self.count = 0

    def __call__(self, msg: Any) -> None:
        with self.lock:
            self.msg = msg
            self.count += 1

    def get(self) -> tuple[Any, int]:
        with self.lock:
            return self.msg, self.count


class DemoNode:
    """The demo's rclpy node on ``domain_id``, spun in a background thread (see the module)."""

    def __init__(self, domain_id: int, name: str = "rdja_demo") -> None:
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.node = rclpy.create_node(name, context=self.context)
        # rclpy's events executor: a callback costs a fraction of what SingleThreadedExecutor's wait-set
        # rebuild does, so the torque for sample k reaches the driver before the controller's command
        # for it far more often (95 % against 84 % on a loaded two-core host).
        self.executor = EventsExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._latest: dict[str, _Latest] = {}
        self._watches: dict[str, Any] = {}
        self._diagnostics: dict[str, DiagnosticStatus] = {}
        self._diag_lock = threading.Lock()
        self._clients: dict[str, AsyncParameterClient] = {}
        self._triggers: dict[str, Any] = {}
        self.node.create_subscription(DiagnosticArray, DIAGNOSTICS, self._on_diagnostics, qos.DIAGNOSTICS)
        # The 1 kHz samples the sweep answers: a lean wait loop of their own, as the nodes take theirs.
        self.hot_path = HotPath(self.node, "rdja-demo-samples")
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._spin, name="rdja-demo-spin", daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        while not self._stop.is_set():
            try:
                self.executor.spin_once(timeout_sec=0.05)
            except (ExternalShutdownException, ShutdownException):
                return
            except Exception:
                if self._stop.is_set():   # shutdown races
                    return
                raise

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        with self._diag_lock:
            for s in msg.status:
                self._diagnostics[s.name] = s

    def diagnostics(self, prefix: str) -> dict[str, str] | None:
        """The newest /diagnostics status whose name starts with ``prefix``: its key/values, with its
        ``message`` and ``level`` (0 ok, 1 warn, 2 error, 3 stale) as text."""
        with self._diag_lock:
            for name, s in self._diagnostics.items():
                if name.startswith(prefix):
                    level = s.level[0] if isinstance(s.level, bytes) else int(s.level)
                    return {**{kv.key: kv.value for kv in s.values}, "message": s.message, "level": str(level)}
        return None

    def forget_diagnostics(self, prefix: str) -> None:
        """Drop the statuses whose names start with ``prefix`` (until they are published again)."""
        with self._diag_lock:
            for name in [n for n in self._diagnostics if n.startswith(prefix)]:
                del self._diagnostics[name]

    def watch(self, msg_type: Any, topic: str, profile: Any = None) -> None:
        """Keep the newest message of ``topic`` (until :meth:`unwatch`)."""
        if topic not in self._watches:
            latest = _Latest()
            self._latest[topic] = latest
            self._watches[topic] = self.node.create_subscription(msg_type, topic, latest, profile or qos.CONTROL)

    def unwatch(self, topic: str) -> None:
        """Stop watching ``topic`` (a 1 kHz subscription costs this process time the sweep needs)."""
        sub = self._watches.pop(topic, None)
        if sub is not None:
            self.node.destroy_subscription(sub)

    def latest(self, topic: str) -> tuple[Any, int]:
        """(newest message or None, number received) of a watched topic."""
        return self._latest[topic].get()

    def wait_for(self, predicate: Callable[[], bool], timeout: float, what: str, stack: Stack | None = None,
                 poll: float = 0.02) -> None:
        """Wait until ``predicate()``; DemoError after ``timeout`` s or when a node of ``stack`` dies."""
        deadline = time.monotonic() + timeout
        while not predicate():
            if stack is not None:
                died = stack.dead()
                if died is not None:
                    raise DemoError(f"while waiting for {what}: {died}")
            if time.monotonic() > deadline:
                raise DemoError(f"timed out after {timeout:g} s waiting for {what}")
            time.sleep(poll)

    def set_parameters(self, node_name: str, values: Mapping[str, Any], timeout: float = 20.0) -> list[Any]:
        """``ros2 param set``: one SetParametersResult (successful, reason) per value."""
        client = self._clients.get(node_name)
        if client is None:
            client = AsyncParameterClient(self.node, node_name)
            if not client.wait_for_services(timeout_sec=timeout):
                raise DemoError(f"the parameter services of {node_name} did not appear within {timeout:g} s")
            self._clients[node_name] = client
        future = client.set_parameters([Parameter(k, value=v) for k, v in values.items()])
        return list(_answer(future, timeout, f"{node_name} did not answer set_parameters").results)

    def trigger(self, service: str, timeout: float = 20.0) -> tuple[bool, str]:
        """Call a std_srvs/Trigger service: (success, message)."""
        client = self._triggers.get(service)
        if client is None:
            client = self._triggers[service] = self.node.create_client(Trigger, service)
        if not client.wait_for_service(timeout_sec=timeout):
            raise DemoError(f"the service {service} did not appear within {timeout:g} s")
        result = _answer(client.call_async(Trigger.Request()), timeout, f"{service} did not answer")
        return bool(result.success), str(result.message)

    def close(self) -> None:
        self.hot_path.stop()
        self._stop.set()
        self._thread.join(timeout=2.0)
        with contextlib.suppress(Exception):
            self.executor.shutdown()
            self.node.destroy_node()
        with contextlib.suppress(Exception):
            self.context.try_shutdown()

    def __enter__(self) -> DemoNode:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _answer(future: Any, timeout: float, silent: str) -> Any:
    """The result of a service call's ``future``; DemoError "``silent`` within ``timeout`` s" if none comes."""
    deadline = time.monotonic() + timeout
    while not future.done():
        if time.monotonic() > deadline:
            raise DemoError(f"{silent} within {timeout:g} s")
        time.sleep(0.005)
    return future.result()


class TorqueSweep:
    """Applies a :class:`SweepPlan` through ``rdja/sim/external_wrench`` from the demo's process, woken by
    the joint's samples (:class:`~rdja_control.tools.demo_sweep.SweepSender`: the torque of every period up
    to ``ahead`` s after the joint's present, stamped with its period, ``batch`` at a time).

    The joint's present is the stamp of the latest sample (lockstep: the simulation's time, which waits for
    the graph). The wall-clock demo runs the same sender in the graph's own process instead
    (:mod:`rdja_control.composed.excitation`): a process that is not the graph's may be starved of the CPU
    on a busy host, and then cannot send 1000 torques a second however far ahead it stamps them."""

    def __init__(self, demo: DemoNode, plan: SweepPlan, lead: float = 0.2, tail: float = 0.3, ahead: float = 0.5,
                 period: float = 1e-3, batch: int = 1) -> None:
        """``lead``: seconds of zero torque before the first dwell, ``tail`` after the last (the joint
        settles; the last torque published, zero, stays applied: the topic is latched); ``ahead``: how far
        ahead of the present torques are planned and stamped, s; ``period``: the SYNC period, s; ``batch``:
        how many periods' torques go out together (at most ``ahead`` / ``period``)."""
        self.demo = demo
        self.plan = plan
        # COMMAND_INPUT (latched) as the plant expects it, with a history deep enough that the bag recorder,
        # which may lag the joint by many samples, gets every one of them; the CDR written directly.
        self.out = TorqueOut(demo.node, RDJA.sim_external_wrench, OUTPUT_FRAME, SWEEP_QOS)
        self.sender = SweepSender(plan, self.out.publish, period=period, ahead=ahead, batch=batch, lead=lead,
                                  tail=tail)
        self.started = threading.Event()
        self.finished = threading.Event()
        self._armed = False
        self._lock = threading.Lock()
        demo.hot_path.subscribe(JointState, RDJA.actuator_states, self._on_sample, qos.CONTROL, raw=True)
        demo.hot_path.start()

    @property
    def samples(self) -> int:
        return self.sender.samples

    @property
    def peak(self) -> float:
        return self.sender.peak

    def start(self) -> None:
        """Begin with the next sample: the first dwell starts ``ahead`` + ``lead`` s after it."""
        with self._lock:
            self._armed = True

    def _on_sample(self, data: bytes) -> None:
        with self._lock:
            if not self._armed or self.finished.is_set():
                return
            try:
                t = read_stamp_ns_cdr(data) * 1e-9
            except MessageError:
                return                      # (the driver's samples are never malformed; nothing to answer)
            if self.sender.advance(t):
                self.finished.set()
            elif self.sender.t0 is not None:
                self.started.set()

    def progress(self) -> float:
        """Seconds of the sweep the joint has done so far (negative before the first dwell, at most its end)."""
        with self._lock:
            return self.sender.progress()


class BagRecording:
    """``rdja-bag record`` as a separate process: started, waited for, stopped with SIGINT."""

    def __init__(self, output: Path, topics: Sequence[str], env: Mapping[str, str],
                 params_from: Sequence[str] = ()) -> None:
        self.output = output
        self.topics = tuple(topics)
        cmd = [sys.executable, "-m", "rdja_control.tools.bag_cli", "record", "-o", str(output), *self.topics]
        for node in params_from:
            cmd += ["--params-from", node]
        self.cmd = cmd
        self.lines: list[str] = []
        self._lock = threading.Lock()
        # SIGINT should the demo die (even killed): the recorder closes its bag and never outlives it.
        self.popen = subprocess.Popen(with_parent_death_signal(cmd, "INT"), stdout=subprocess.DEVNULL,
                                      stderr=subprocess.PIPE, env=dict(env),
                                      start_new_session=True, bufsize=0)
        self._thread = threading.Thread(target=self._pump, name="rdja-demo-bag", daemon=True)
        self._thread.start()

    def _pump(self) -> None:
        assert self.popen.stderr is not None
        for raw in iter(self.popen.stderr.readline, b""):
            with self._lock:
                self.lines.append(raw.decode("utf-8", errors="replace").rstrip("\n"))

    def output_text(self) -> str:
        with self._lock:
            return "\n".join(self.lines)

    def recording(self) -> set[str]:
        """The topics the recorder has subscribed so far (absolute names)."""
        prefix = "rdja-bag: recording /"
        with self._lock:
            return {line[len("rdja-bag: recording "):].split(" ")[0] for line in self.lines
                    if line.startswith(prefix)}

    def wait_ready(self, topics: Sequence[str], timeout: float = 30.0) -> None:
        """Wait until every one of ``topics`` (absolute names) is being recorded."""
        deadline = time.monotonic() + timeout
        while True:
            if self.popen.poll() is not None:
                self._thread.join(1.0)
                raise DemoError(f"rdja-bag record exited with code {self.popen.returncode}:\n{self.output_text()}")
            missing = set(topics) - self.recording()
            if not missing:
                return
            if time.monotonic() > deadline:
                raise DemoError(f"rdja-bag record did not subscribe to {', '.join(sorted(missing))} within "
                                f"{timeout:g} s:\n{self.output_text()}")
            time.sleep(0.05)

    def stop(self, timeout: float = 60.0) -> int:
        """SIGINT, then wait for the bag to be closed; the exit code."""
        if self.popen.poll() is None:
            with contextlib.suppress(ProcessLookupError):
                self.popen.send_signal(signal.SIGINT)
            try:
                self.popen.wait(timeout)
            except subprocess.TimeoutExpired:
                self.popen.kill()
                self.popen.wait(5.0)
        self._thread.join(2.0)
        return int(self.popen.returncode)


def demo_environment(domain_id: int) -> dict[str, str]:
    """The environment of the demo's processes: DDS on loopback unless set, the demo's domain."""
    env = dict(os.environ)
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    env["ROS_DOMAIN_ID"] = str(int(domain_id))
    env["PYTHONUNBUFFERED"] = "1"
    return env
