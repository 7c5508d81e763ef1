"""rdja-stack: start the node graph of one mechanism, composed in one process (default) or as separate ones.

    rdja-stack --mechanism rdja --sim                    # driver (simulated), estimator, impedance_controller
    rdja-stack --mechanism arm --sim --params my.yaml    # driver, estimator (arm), arm_1m2b_controller
    rdja-stack --mechanism arm4m --sim                   # the 4m arm: driver, estimator (arm4m), arm_4m_controller
    rdja-stack --sim -p impedance_controller:Kd:=200.0 --log-dir out/logs
    rdja-stack --sim --lockstep                          # simulated time: the plant waits for the graph
    rdja-stack --sim --separate                          # one process a node (to spread them over machines)
    rdja-stack --sim --record out/bag                    # and a bag of every topic, written in the process
    rdja-stack --sim --plant realistic                   # a simulated plant that is not the model

Composed (default): one process, ``ros2 run rdja_control composed_stack`` (:mod:`rdja_control.composed.container`):
the per-sample chain driver -> estimator -> controller -> driver runs in the driver's SYNC cycle thread, so
the command answering SYNC k's sample goes out before SYNC k+1; the nodes keep their names, parameters,
services and topics. Parameters are given node-scoped (``-p impedance_controller:Kd:=200.0``). Separate
(``--separate``): each node is the executable ``ros2 run`` would start, one process a node; the same
topics carry the loop. Executables are found through the ament index (``install/<pkg>/lib/<pkg>/<exe>``).
``--params FILE`` is passed as ``--params-file`` (ROS 2 format: ``node_name: {ros__parameters: {...}}``;
each node reads its own section and ``/**``). ``--record BAG`` records the mechanism's topics (or
``--record-topics``) into a new rosbag2 bag: composed, by ``rdja_bag_recorder`` in the container
(:mod:`rdja_control.composed.recorder`: the 1 kHz topics never cross a process boundary); separate, by
``rdja-bag record`` as a process of the stack. SIGINT and SIGTERM are forwarded to the processes, which are
then waited for. If a process dies, the stack says which, with its exit code and the tail of its output,
stops the others and exits with status 1. ROS_AUTOMATIC_DISCOVERY_RANGE is set to LOCALHOST unless the
caller set it.

The same machinery is a Python API for the demo and the tests::

    with Stack("rdja", sim=True, params={"impedance_controller": {"Kd": 200.0}}) as stack:
        ...                      # the graph runs; stack.check() raises NodeDied if a node died

``Stack(..., composed=False)`` (or an explicit ``nodes`` list) starts separate processes.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from collections import deque
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import TracebackType
from typing import Any, TextIO

import yaml

from rdja_control.tools.stack_recording import RECORDER, Recording
from rdja_msgs_py.bags.reading import BagError
from rdja_msgs_py.bags.writing import new_bag

__all__ = [
    "MECHANISMS",
    "NodeDied",
    "NodeSpec",
    "Recording",
    "Stack",
    "StackError",
    "executable",
    "graph_for",
    "main",
    "param_text",
    "read_params_file",
    "with_parent_death_signal",
]

MECHANISMS = ("rdja", "arm", "arm4m")
#: The hardware file and the controller of each arm.
ARM_GRAPHS = {"arm": ("salvucci2013", "arm_1m2b_controller"), "arm4m": ("salvucci2013_4m", "arm_4m_controller")}

#: The composed container: one process hosting a mechanism's whole graph.
CONTAINER = ("rdja_control", "composed_stack")

#: Exit codes that mean "stopped as asked" after SIGINT/SIGTERM.
_CLEAN_EXITS = {0, -signal.SIGINT, -signal.SIGTERM, 128 + signal.SIGINT, 128 + signal.SIGTERM}


class StackError(RuntimeError):
    """The stack cannot start: a missing executable, a bad parameter file, a bad option."""


class NodeDied(RuntimeError):  # noqa: N818 (it names the event the caller waits for)
    """A node of the stack exited while the stack was running."""

    def __init__(self, name: str, returncode: int, tail: str) -> None:
        self.name = name
        self.returncode = returncode
        self.tail = tail
        super().__init__(f"{name} exited with code {returncode}" + (f"; its last output:\n{tail}" if tail else ""))


@dataclass(frozen=True)
class NodeSpec:
    """One node process: ``ros2 run <package> <executable> --ros-args -p name:=value ...``."""

    name: str
    package: str
    executable: str
    params: Mapping[str, Any] = field(default_factory=dict)


def graph_for(mechanism: str, sim: bool, lockstep: bool = False, composed: bool = False) -> list[NodeSpec]:
    """The nodes of a mechanism's graph in start order: driver, estimator, controller.

    ``lockstep`` (simulation only): the driver advances the simulated plant one SYNC per command and
    publishes /clock, which the other nodes follow (``use_sim_time``) when they are separate processes.
    Composed, they get every sample in the driver's cycle and keep the wall clock for their timers (a
    /clock subscription per node would wake the executor at the simulation's rate).
    """
    if mechanism not in MECHANISMS:
        raise StackError(f"mechanism must be one of {', '.join(MECHANISMS)}, got {mechanism!r}")
    if lockstep and not sim:
        raise StackError("lockstep advances the simulated plant: it needs --sim")
    driver: dict[str, Any] = {"simulate": True} if sim else {}
    clock: dict[str, Any] = {"use_sim_time": True} if lockstep and not composed else {}
    if lockstep:
        driver["lockstep"] = True
    if mechanism == "rdja":
        return [NodeSpec("can_motor_driver", "rdja_drivers", "can_motor_driver", driver),
                NodeSpec("spring_deflection_estimator", "rdja_control", "spring_deflection_estimator", clock),
                NodeSpec("impedance_controller", "rdja_control", "impedance_controller", clock)]
    hardware, controller = ARM_GRAPHS[mechanism]
    driver["hardware"] = hardware
    return [NodeSpec("can_motor_driver", "rdja_drivers", "can_motor_driver", driver),
            NodeSpec("spring_deflection_estimator", "rdja_control", "spring_deflection_estimator",
                     {"mechanism": mechanism, **clock}),
            NodeSpec(controller, "rdja_control", controller, clock)]


def executable(package: str, name: str) -> Path:
    """``<prefix>/lib/<package>/<name>`` of a package in the ament index, as ``ros2 run`` finds it."""
    from ament_index_python.packages import PackageNotFoundError, get_package_prefix

    try:
        prefix = Path(get_package_prefix(package))
    except (PackageNotFoundError, OSError):  # OSError: AMENT_PREFIX_PATH unset
        raise StackError(f"package {package!r} is not in the ament index (AMENT_PREFIX_PATH); build the "
                         "workspace with 'make build' and 'source install/setup.bash'") from None
    path = prefix / "lib" / package / name
    if not os.access(path, os.X_OK):
        raise StackError(f"{package} has no executable {name!r} at {path}; run 'make build'")
    return path


def read_params_file(path: Path) -> dict[str, Any]:
    """A ROS 2 parameter file, checked: a mapping of node names to ``{ros__parameters: {...}}``."""
    try:
        data = yaml.safe_load(path.read_text())
    except OSError as exc:
        raise StackError(f"cannot read the parameter file {path}: {exc}") from exc
    except yaml.YAMLError as exc:
        raise StackError(f"parameter file {path} is not valid YAML: {exc}") from exc
    if not isinstance(data, dict):
        raise StackError(f"parameter file {path} must map node names to 'ros__parameters', got "
                         f"{type(data).__name__}")
    for node, section in data.items():
        if not isinstance(section, dict) or not isinstance(section.get("ros__parameters"), dict):
            raise StackError(f"parameter file {path}: section {node!r} must hold a 'ros__parameters' mapping")
    return data


def param_text(value: Any) -> str:
    """A parameter value as the text of ``--ros-args -p name:=value`` (YAML syntax)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, list | tuple):
        return "[" + ",".join(param_text(v) for v in value) + "]"
    return str(value)


def with_parent_death_signal(cmd: list[str], signal: str = "TERM") -> list[str]:
    """``cmd`` run so that it gets SIG``signal`` should this process die, even killed (util-linux setpriv,
    where present): no node or recorder outlives the process that started it."""
    setpriv = shutil.which("setpriv")
    if setpriv is None or not sys.platform.startswith("linux"):
        return cmd
    return [setpriv, "--pdeathsig", signal, "--", *cmd]


class _Child:
    """A running node: its process, and a thread that copies its output to the console and a log file."""

    def __init__(self, spec: NodeSpec, cmd: list[str], env: dict[str, str], log_dir: Path | None,
                 echo: TextIO | None) -> None:
        self.spec = spec
        self.cmd = cmd
        self.lines: deque[str] = deque(maxlen=400)
        self.log_path = log_dir / f"{spec.name}.log" if log_dir is not None else None
        self._echo = echo
        self._lock = threading.Lock()
        self.popen = subprocess.Popen(with_parent_death_signal(cmd), stdout=subprocess.PIPE,
                                      stderr=subprocess.STDOUT, env=env, start_new_session=True, bufsize=0)
        self._thread = threading.Thread(target=self._pump, name=f"stack-{spec.name}", daemon=True)
        self._thread.start()

    def _pump(self) -> None:
        assert self.popen.stdout is not None
        log = open(self.log_path, "a", encoding="utf-8") if self.log_path is not None else None  # noqa: SIM115
        try:
            for raw in iter(self.popen.stdout.readline, b""):
                line = raw.decode("utf-8", errors="replace").rstrip("\n")
                with self._lock:
                    self.lines.append(line)
                if log is not None:
                    log.write(line + "\n")
                    log.flush()
                if self._echo is not None:
                    with contextlib.suppress(ValueError, OSError):
                        self._echo.write(f"[{self.spec.name}] {line}\n")
                        self._echo.flush()
        finally:
            if log is not None:
                log.close()

    def tail(self, n: int = 30) -> str:
        with self._lock:
            return "\n".join(list(self.lines)[-n:])

    def output(self) -> str:
        with self._lock:
            return "\n".join(self.lines)

    def finish_output(self, timeout: float = 2.0) -> None:
        self._thread.join(timeout)


class Stack:
    """The node graph of one mechanism as separate processes (see the module)."""

    def __init__(self, mechanism: str = "rdja", *, sim: bool = True, lockstep: bool = False,
                 params_file: str | Path | None = None,
                 params: Mapping[str, Mapping[str, Any]] | None = None, domain_id: int | None = None,
                 log_dir: str | Path | None = None, echo: TextIO | None = None,
                 nodes: Sequence[NodeSpec] | None = None, env: Mapping[str, str] | None = None,
                 composed: bool = True, record: Recording | None = None,
                 container_args: Sequence[str] = ()) -> None:
        """``params``: extra ``{node: {name: value}}`` given as ``-p`` after the file; ``nodes`` replaces the
        default graph of ``mechanism`` (separate processes); ``echo``: stream the output there, each line
        prefixed with its process's name (None: keep it, for :meth:`output` and the log files);
        ``composed``: the whole graph in one process (the container), else one process a node;
        ``record``: a bag to record (see :class:`Recording`); ``container_args``: more options of the
        container (composed only, e.g. ``--sweep``)."""
        self.mechanism = mechanism
        self.composed = composed and nodes is None
        if container_args and not self.composed:
            raise StackError(f"container options {' '.join(container_args)} need the composed mode")
        self.container_args = tuple(container_args)
        if record is not None and record.on_request and not self.composed:
            raise StackError("recording on request needs the composed mode (rdja_bag_recorder in the container)")
        if record is not None:
            try:
                new_bag(record.bag)
            except BagError as exc:
                raise StackError(str(exc)) from None
        self.record = record
        self.specs = list(nodes) if nodes is not None else graph_for(mechanism, sim, lockstep, self.composed)
        self.params_file = Path(params_file).resolve() if params_file is not None else None
        if self.params_file is not None:
            read_params_file(self.params_file)
        known = {s.name for s in self.specs}
        self.params = {k: dict(v) for k, v in (params or {}).items()}
        unknown = set(self.params) - known
        if unknown:
            raise StackError(f"parameters for nodes not in the graph: {', '.join(sorted(unknown))} "
                             f"(nodes: {', '.join(s.name for s in self.specs)})")
        if domain_id is not None and not 0 <= int(domain_id) <= 232:
            raise StackError(f"ROS domain id must be in 0..232, got {domain_id}")
        self.domain_id = domain_id
        self.log_dir = Path(log_dir) if log_dir is not None else None
        self.echo = echo
        self.extra_env = dict(env or {})
        self.children: list[_Child] = []
        self._stopping = False

    # ------------------------------------------------------------------------------ start / stop

    def environment(self) -> dict[str, str]:
        """The nodes' environment: this one, DDS on loopback unless set, one BLAS thread unless set (see
        :mod:`rdja_control.composed`), and the domain id if given."""
        env = dict(os.environ)
        env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
        env.setdefault("OPENBLAS_NUM_THREADS", "1")
        env["PYTHONUNBUFFERED"] = "1"
        if self.domain_id is not None:
            env["ROS_DOMAIN_ID"] = str(int(self.domain_id))
        env.update(self.extra_env)
        return env

    def container_command(self) -> list[str]:
        """The command line of the composed container: every node's parameters node-scoped."""
        cmd = [str(executable(*CONTAINER)), "--mechanism", self.mechanism,
               *(self.record.container_args() if self.record is not None else []), *self.container_args,
               "--ros-args"]
        if self.params_file is not None:
            cmd += ["--params-file", str(self.params_file)]
        for spec in self.specs:
            for k, v in {**spec.params, **self.params.get(spec.name, {})}.items():
                cmd += ["-p", f"{spec.name}:{k}:={param_text(v)}"]
        return cmd

    def processes(self) -> list[tuple[NodeSpec, list[str]]]:
        """(spec, command line) of every process to start: the container, or one a node."""
        if self.composed:
            return [(NodeSpec(CONTAINER[1], *CONTAINER), self.container_command())]
        nodes = [(spec, self.command(spec)) for spec in self.specs]
        if self.record is not None:
            nodes.append((NodeSpec(RECORDER, "rdja_control", "rdja-bag"), self.record.recorder_command(self.mechanism)))
        return nodes

    def command(self, spec: NodeSpec) -> list[str]:
        """The command line of one node (separate processes)."""
        cmd = [str(executable(spec.package, spec.executable)), "--ros-args", "-r", f"__node:={spec.name}"]
        if self.params_file is not None:
            cmd += ["--params-file", str(self.params_file)]
        merged = {**spec.params, **self.params.get(spec.name, {})}
        for k, v in merged.items():
            cmd += ["-p", f"{k}:={param_text(v)}"]
        return cmd

    def start(self) -> Stack:
        """Start every node (in graph order); raises StackError before starting any if one is missing."""
        if self.children:
            raise StackError("the stack is already running")
        commands = self.processes()
        if self.log_dir is not None:
            self.log_dir.mkdir(parents=True, exist_ok=True)
        env = self.environment()
        for spec, cmd in commands:
            self.children.append(_Child(spec, cmd, env, self.log_dir, self.echo))
        return self

    def stop(self, timeout: float = 10.0) -> dict[str, int]:
        """SIGINT to every node still running (controller first), wait, SIGKILL after ``timeout``."""
        self._stopping = True
        for child in reversed(self.children):
            if child.popen.poll() is None:
                with contextlib.suppress(ProcessLookupError):
                    child.popen.send_signal(signal.SIGINT)
        deadline = time.monotonic() + timeout
        for child in self.children:
            try:
                child.popen.wait(max(0.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                child.popen.kill()
                child.popen.wait(5.0)
        for child in self.children:
            child.finish_output()
        return self.returncodes()

    def returncodes(self) -> dict[str, int]:
        """{node: exit code} of the nodes that have exited."""
        return {c.spec.name: int(c.popen.returncode) for c in self.children if c.popen.poll() is not None}

    # ------------------------------------------------------------------------------ supervision

    def dead(self) -> NodeDied | None:
        """The first node that exited (None while all run)."""
        for child in self.children:
            rc = child.popen.poll()
            if rc is not None:
                child.finish_output(0.5)
                return NodeDied(child.spec.name, int(rc), child.tail())
        return None

    def check(self) -> None:
        """Raise NodeDied if a node has exited."""
        died = self.dead()
        if died is not None:
            raise died

    def wait(self, timeout: float | None = None, poll: float = 0.1) -> NodeDied | None:
        """Block until a node exits (returned) or ``timeout`` s pass (None returned)."""
        deadline = None if timeout is None else time.monotonic() + timeout
        while deadline is None or time.monotonic() < deadline:
            died = self.dead()
            if died is not None:
                return died
            time.sleep(poll)
        return None

    def output(self, name: str) -> str:
        """Everything a node printed so far (the last 400 lines; composed: the container's)."""
        for child in self.children:
            if child.spec.name == name or (self.composed and name in {s.name for s in self.specs}):
                return child.output()
        raise KeyError(f"no node {name!r} in the stack")

    def __enter__(self) -> Stack:
        return self.start()

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.stop()


# ---------------------------------------------------------------------------------------------- CLI


def main(argv: Sequence[str] | None = None) -> int:
    """``rdja-stack`` (:mod:`rdja_control.tools.stack_cli`): run until SIGINT/SIGTERM (exit 0) or until a node
    dies (exit 1)."""
    from rdja_control.tools.stack_cli import main as run

    return run(argv)


if __name__ == "__main__":
    raise SystemExit(main())
