"""Test support: ROS domains, graphs of separate node processes and a probe node.

* :func:`domain_lease` hands out a ``ROS_DOMAIN_ID`` no other test graph on this machine holds
  (lock files, so parallel test runs do not hear each other).
* :class:`Graph` starts executables found through the ament index (the stack launcher's
  :func:`~rdja_control.tools.stack.executable`) as separate processes, as ``ros2 run`` would, and stops
  them with SIGINT (then SIGKILL), keeping their logs.
* :class:`Probe` is an rclpy node in the test process, in its own context on the same domain: it
  records topics, publishes, and sets parameters through ``/<node>/set_parameters``.
* Waiting (the README's "Writing tests"): :meth:`Probe.wait_for` waits on a condition and, when it times
  out, fails with what it saw (``show``) and the last lines of every node's log; :meth:`Probe.wait_matched`
  waits until a publisher's reliable writer has matched its readers (instead of sleeping after
  discovery); :func:`sim_time` and :func:`wait_sim` wait on the simulated time of a lockstep graph.
"""

from __future__ import annotations

import contextlib
import errno
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from rdja_control.tools.stack import executable, param_text, with_parent_death_signal

LOCK_DIR = Path(os.environ.get("RDJA_DOMAIN_LOCKS", "/tmp/rdja-domain-locks"))


def _record_qos() -> Any:
    """The QoS of recorded topics: the 1 kHz streams' (rdja_msgs_py.qos.CONTROL) with a 2 s deep queue."""
    from rclpy.qos import QoSProfile

    from rdja_msgs_py.qos import CONTROL

    return QoSProfile(history=CONTROL.history, depth=2000, reliability=CONTROL.reliability,
                      durability=CONTROL.durability)


RECORD_QOS = _record_qos()
DOMAIN_RANGE = range(120, 200)  # 120..199 (Linux allows up to 232; 0 is the default everyone uses)


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except OSError as exc:
        return exc.errno == errno.EPERM
    return True


@contextlib.contextmanager
def domain_lease() -> Iterator[int]:
    """A ROS_DOMAIN_ID held by this process until the context ends."""
    LOCK_DIR.mkdir(parents=True, exist_ok=True)
    start = (os.getpid() * 7) % len(DOMAIN_RANGE)
    ids = [DOMAIN_RANGE[(start + k) % len(DOMAIN_RANGE)] for k in range(len(DOMAIN_RANGE))]
    for domain in ids:
        lock = LOCK_DIR / str(domain)
        try:
            fd = os.open(lock, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
        except FileExistsError:
            try:
                holder = int(lock.read_text() or "0")
            except (OSError, ValueError):
                holder = 0
            if holder and _pid_alive(holder):
                continue
            with contextlib.suppress(OSError):
                lock.unlink()
            try:
                fd = os.open(lock, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
            except FileExistsError:
                continue
        os.write(fd, str(os.getpid()).encode())
        os.close(fd)
        try:
            yield domain
        finally:
            with contextlib.suppress(OSError):
                lock.unlink()
        return
    raise RuntimeError(f"no free ROS domain in {DOMAIN_RANGE}")


def ros_env(domain: int, extra: dict[str, str] | None = None) -> dict[str, str]:
    """The environment of a node process on ``domain``, DDS on loopback only."""
    env = dict(os.environ)
    env.update({
        "ROS_DOMAIN_ID": str(domain),
        "ROS_AUTOMATIC_DISCOVERY_RANGE": os.environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST"),
        "RMW_IMPLEMENTATION": os.environ.get("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp"),
        "PYTHONUNBUFFERED": "1",
    })
    if extra:
        env.update(extra)
    return env


def ros_args(params: dict[str, Any] | None = None, remaps: dict[str, str] | None = None,
             params_file: Path | None = None, node_name: str | None = None,
             namespace: str | None = None) -> list[str]:
    """``--ros-args`` for parameters (``-p name:=value``), a params file and remappings."""
    out = ["--ros-args"]
    if node_name:
        out += ["-r", f"__node:={node_name}"]
    if namespace:
        out += ["-r", f"__ns:={namespace}"]
    for k, v in (remaps or {}).items():
        out += ["-r", f"{k}:={v}"]
    if params_file is not None:
        out += ["--params-file", str(params_file)]
    for k, v in (params or {}).items():
        out += ["-p", f"{k}:={param_text(v)}"]
    return out


#: The driver's discovery_wait parameter, by the executable that runs the driver.
_DRIVER_WAIT = {"can_motor_driver": "discovery_wait", "composed_stack": "can_motor_driver:discovery_wait"}


@dataclass
class NodeProcess:
    """One started node process and its log file."""

    name: str
    popen: subprocess.Popen[bytes]
    log: Path

    def alive(self) -> bool:
        return self.popen.poll() is None

    def output(self) -> str:
        try:
            return self.log.read_text(errors="replace")
        except OSError:
            return ""

    def interrupt(self, timeout: float = 10.0) -> int:
        """SIGINT, then wait; SIGKILL after ``timeout``. Returns the exit code."""
        if self.popen.poll() is None:
            self.popen.send_signal(signal.SIGINT)
            try:
                self.popen.wait(timeout)
            except subprocess.TimeoutExpired:
                self.popen.kill()
                self.popen.wait(5.0)
        return int(self.popen.returncode)


@dataclass
class Graph:
    """Node processes of one test, on one ROS domain."""

    domain: int
    log_dir: Path
    processes: list[NodeProcess] = field(default_factory=list)

    def start(self, package: str, exe: str, params: dict[str, Any] | None = None,
              remaps: dict[str, str] | None = None, params_file: Path | None = None,
              args: Sequence[str] = (), name: str | None = None,
              env: dict[str, str] | None = None) -> NodeProcess:
        """Start ``ros2 run <package> <exe>`` with parameters and remappings. A driver (alone or composed)
        looks for a second one of its name for 0 s unless ``params`` say otherwise: each test graph has a
        domain of its own, and the tests of that refusal give the default wait."""
        label = name or exe
        if exe in _DRIVER_WAIT:
            params = {_DRIVER_WAIT[exe]: 0.0} | (params or {})
        cmd = [str(executable(package, exe)), *args,
               *ros_args(params, remaps, params_file, node_name=name)]
        return self.run(label, cmd, env)

    def run(self, label: str, cmd: Sequence[str], env: dict[str, str] | None = None) -> NodeProcess:
        """Start any command in this graph's environment (its output goes to a log file)."""
        log = self.log_dir / f"{label}-{len(self.processes)}.log"
        with open(log, "wb") as fh:
            # SIGTERM should the test process die: no node outlives a killed test run.
            popen = subprocess.Popen(with_parent_death_signal(list(cmd)), stdout=fh, stderr=subprocess.STDOUT,
                                     env=ros_env(self.domain, env), start_new_session=True)
        proc = NodeProcess(label, popen, log)
        self.processes.append(proc)
        return proc

    def check_alive(self) -> None:
        """Fail with the log of any process that has died."""
        for p in self.processes:
            if not p.alive():
                raise AssertionError(f"{p.name} exited with {p.popen.returncode}:\n{p.output()[-4000:]}")

    def stop(self) -> None:
        for p in reversed(self.processes):
            p.interrupt()

    def dump_logs(self, tail: int = 3000) -> str:
        return "\n".join(f"===== {p.name} (rc={p.popen.poll()}) =====\n{p.output()[-tail:]}"
                         for p in self.processes)

    def last_lines(self, lines: int = 15) -> str:
        """The last ``lines`` lines of every process's log (what a failure message should show)."""
        out = []
        for p in self.processes:
            tail = p.output().splitlines()[-lines:]
            out.append(f"----- {p.name} (pid {p.popen.pid}, rc={p.popen.poll()}), last {len(tail)} lines of "
                       f"{p.log} -----\n" + "\n".join(tail))
        return "\n".join(out)


class Recorder:
    """Messages received on one topic with their arrival times (time.monotonic)."""

    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.items: list[tuple[float, Any]] = []

    def __call__(self, msg: Any) -> None:
        with self.lock:
            self.items.append((time.monotonic(), msg))

    @property
    def messages(self) -> list[Any]:
        with self.lock:
            return [m for _, m in self.items]

    def since(self, t0: float) -> list[Any]:
        with self.lock:
            return [m for t, m in self.items if t >= t0]

    def clear(self) -> None:
        with self.lock:
            self.items.clear()

    def __len__(self) -> int:
        with self.lock:
            return len(self.items)

    def last(self) -> Any:
        with self.lock:
            if not self.items:
                raise AssertionError("no message received")
            return self.items[-1][1]


class Probe:
    """An rclpy node in the test process, on the graph's domain, spun in a background thread."""

    def __init__(self, domain: int, name: str = "test_probe") -> None:
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor

        from rdja_msgs_py.hotpath import HotPath

        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain)
        self.node = rclpy.create_node(name, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        # Recorded topics are taken by a lean loop of their own, so the probe keeps up with 1 kHz streams.
        self._records = HotPath(self.node, "probe-records")
        self._stop = False
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()
        self._param_clients: dict[str, Any] = {}

    def _spin(self) -> None:
        while not self._stop and self.context.ok():
            try:
                self.executor.spin_once(timeout_sec=0.05)
            except Exception:  # shutdown races
                if self._stop:
                    return
                raise

    def subscribe(self, msg_type: Any, topic: str, qos: Any = None) -> Recorder:
        """Record a topic (default QoS: that of the 1 kHz streams, with a queue deep enough to lose nothing)."""
        rec = Recorder()
        self._records.subscribe(msg_type, topic, rec, qos or RECORD_QOS)
        self._records.start()
        return rec

    def publisher(self, msg_type: Any, topic: str, qos: Any = None) -> Any:
        from rdja_msgs_py.qos import CONTROL

        return self.node.create_publisher(msg_type, topic, qos or CONTROL)

    def now(self) -> Any:
        return self.node.get_clock().now().to_msg()

    def wait_for(self, predicate: Callable[[], bool], timeout: float, what: str,
                 graph: Graph | None = None, show: Callable[[], object] | None = None) -> None:
        """Wait until ``predicate()`` holds; fail after ``timeout`` s with what ``show()`` returns (the
        figures the condition looks at) and the last lines of the graph's logs. ``timeout`` is a bound
        for a stalled host, not an expected duration: make it generous."""
        wait_until(predicate, timeout, what, graph, show)

    def wait_matched(self, publisher: Any, timeout: float = 20.0, graph: Graph | None = None,
                     subscribers: int = 1) -> None:
        """Wait until ``publisher`` has matched ``subscribers`` readers: from then on a reliable publisher
        delivers every message (discovery alone, ``count_subscribers``, comes before the match)."""
        wait_until(lambda: publisher.get_subscription_count() >= subscribers, timeout,
                   f"{subscribers} subscriber(s) matched on {publisher.topic_name}", graph,
                   lambda: f"{publisher.get_subscription_count()} matched")

    def _client(self, node_name: str) -> Any:
        from rclpy.parameter_client import AsyncParameterClient

        if node_name not in self._param_clients:
            client = AsyncParameterClient(self.node, node_name)
            if not client.wait_for_services(timeout_sec=20.0):
                raise AssertionError(f"parameter services of {node_name} did not appear")
            self._param_clients[node_name] = client
        return self._param_clients[node_name]

    def _wait_future(self, future: Any, timeout: float) -> Any:
        deadline = time.monotonic() + timeout
        while not future.done():
            if time.monotonic() > deadline:
                raise AssertionError("service call timed out")
            time.sleep(0.005)
        return future.result()

    def set_parameters(self, node_name: str, values: dict[str, Any], timeout: float = 10.0) -> list[Any]:
        """``ros2 param set``: one SetParametersResult per value (``successful``, ``reason``)."""
        from rclpy.parameter import Parameter

        client = self._client(node_name)
        params = [Parameter(k, value=v) for k, v in values.items()]
        response = self._wait_future(client.set_parameters(params), timeout)
        return list(response.results)

    def get_parameters(self, node_name: str, names: Sequence[str], timeout: float = 10.0) -> dict[str, Any]:
        """``ros2 param get``: python values of the named parameters."""
        from rclpy.parameter import parameter_value_to_python

        client = self._client(node_name)
        response = self._wait_future(client.get_parameters(list(names)), timeout)
        return {n: parameter_value_to_python(v) for n, v in zip(names, response.values, strict=True)}

    def call(self, srv_type: Any, name: str, request: Any, timeout: float = 10.0) -> Any:
        """Call a service and return its response."""
        client = self.node.create_client(srv_type, name)
        if not client.wait_for_service(timeout_sec=timeout):
            raise AssertionError(f"service {name} did not appear")
        return self._wait_future(client.call_async(request), timeout)

    def close(self) -> None:
        self._stop = True
        self._records.stop()
        self._thread.join(timeout=2.0)
        with contextlib.suppress(Exception):
            self.executor.shutdown()
            self.node.destroy_node()
        with contextlib.suppress(Exception):
            self.context.try_shutdown()


def wait_until(predicate: Callable[[], bool], timeout: float, what: str, graph: Graph | None = None,
               show: Callable[[], object] | None = None, poll: float = 0.01) -> None:
    """Poll ``predicate()`` until it holds; after ``timeout`` s fail with ``what``, ``show()`` and the last
    lines of the graph's logs (a process of the graph that died fails at once, with its output)."""
    t0 = time.monotonic()
    deadline = t0 + timeout
    while True:
        if predicate():
            return
        if graph is not None:
            graph.check_alive()
        if time.monotonic() >= deadline:
            break
        time.sleep(poll)
    seen = ""
    if show is not None:
        try:
            seen = f"; saw: {show()}"
        except Exception as exc:  # what it saw cannot be shown: say so, the timeout is the failure
            seen = f"; (showing what it saw failed: {type(exc).__name__}: {exc})"
    logs = f"\n{graph.last_lines()}" if graph is not None else ""
    raise AssertionError(f"timed out after {time.monotonic() - t0:.1f} s waiting for {what}{seen}{logs}")


def sim_time(rec: Recorder) -> float:
    """The stamp of the newest message ``rec`` holds, s (in lockstep: the simulated time)."""
    from rdja_msgs_py.conversions import stamp_to_seconds

    return stamp_to_seconds(rec.last().header.stamp)


def wait_sim(rec: Recorder, seconds: float, graph: Graph | None = None, what: str = "") -> float:
    """Wait until the stamps on ``rec`` (a lockstep stream) have advanced ``seconds``; the simulated time
    then. Fails after a wall-clock bound of 30 s + 20 s per simulated second (real-time factor >= 0.05)."""
    t_end = sim_time(rec) + seconds
    wait_until(lambda: sim_time(rec) >= t_end, 30.0 + 20.0 * seconds,
               what or f"{seconds:g} s of simulated time", graph, lambda: f"simulated time {sim_time(rec):.4f} s, "
               f"waiting for {t_end:.4f} s")
    return sim_time(rec)


def without_repeats(values: Sequence[Any]) -> list[Any]:
    """``values`` with consecutive repeats dropped: a CiA 402 master sends a controlword again while the
    drive has not confirmed it (a loaded host), which does not change the sequence a test checks."""
    return [v for i, v in enumerate(values) if i == 0 or v != values[i - 1]]


def python_tool(module: str, *args: str) -> list[str]:
    """A command line running ``python -m module args`` with this interpreter."""
    return [sys.executable, "-m", module, *args]
