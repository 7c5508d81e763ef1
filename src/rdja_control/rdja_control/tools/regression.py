"""Replay regression of the impedance controller: a recorded session's estimator output into a fresh node.

A session is a directory holding a rosbag2 bag of the closed loop (``rdja/joint_states``,
``rdja/external_wrench`` from the estimator, ``rdja/actuator_commands`` from the controller, the controller's
parameters in the metadata, :mod:`rdja_control.validation.bagdata`) and ``session.yaml``, which says what
happened to the controller during the recording besides its inputs:

* ``events``: a reference change (``kind: reference``: ``position``, ``velocity``) or a live parameter
  change (``kind: parameter``: ``name``, ``value``), each with ``stamp_ns``: the first sample the
  controller stepped on after it. (A live event reaches the node between two samples at a moment only
  the recording shows; :func:`locate_events` finds it by replaying.)
* ``replay_overrides``: parameters the fresh controller gets on top of the recorded ones — the watchdog
  ``input_timeout`` (wall-clock: a replay that pauses is no lost sample) and ``diagnostic_period`` (the
  replay waits for the controller's /diagnostics to confirm a reference).
* ``tolerance``: the largest difference of a replayed command from the recorded one, N m.

:class:`Feeder` replays a session into a running ``impedance_controller``: the raw CDR bytes of each
sample's ``external_wrench`` then ``joint_states`` (the estimator's order), at most ``window`` samples ahead
of the commands that come back (the controller's inputs are reliable with depth 5, so nothing is dropped),
every event applied before its sample once the samples before it have been answered. Only samples the
recorded controller answered are replayed; the commands are paired with the recorded ones by header stamp.
The controller computes from the messages and its parameters only, so the commands agree to the last bit
on the same machine (the tolerance allows for another CPU's floating-point kernels).
"""

from __future__ import annotations

import math
import struct
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Literal

import yaml
from geometry_msgs.msg import WrenchStamped
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState

from rdja_control.tools.demo_graph import DemoError, DemoNode, stamp_ns
from rdja_msgs_py import qos
from rdja_msgs_py.bags.parameters import decode_parameters
from rdja_msgs_py.bags.reading import BagError, custom_data, open_bag, raw_messages
from rdja_msgs_py.conversions import joint_state, seconds_to_stamp
from rdja_msgs_py.names import RDJA, RDJA_ACTUATORS

__all__ = [
    "CONTROLLER",
    "SESSION_FILE",
    "Comparison",
    "Event",
    "Feeder",
    "Sample",
    "Session",
    "compare",
    "controller_parameters",
    "load_session",
    "locate_events",
    "write_session_file",
]

CONTROLLER = "impedance_controller"
SESSION_FILE = "session.yaml"
#: Parameters of the recorded controller a replay does not pass on (rclpy's own).
_NOT_PASSED = ("use_sim_time", "start_type_description_service")
DEFAULT_OVERRIDES: dict[str, Any] = {"input_timeout": 10.0, "diagnostic_period": 0.05}
DEFAULT_TOLERANCE = 1e-9


@dataclass(frozen=True)
class Event:
    """Something the controller got besides its inputs, acting from the sample stamped ``stamp_ns``."""

    stamp_ns: int
    kind: Literal["reference", "parameter"]
    name: str = ""            # parameter name
    value: float = 0.0        # parameter value, or the reference position q_d (rad)
    velocity: float = 0.0     # reference velocity q_d' (rad/s)

    def describe(self) -> str:
        if self.kind == "reference":
            return f"reference q_d = {self.value:g} rad, q_d' = {self.velocity:g} rad/s"
        return f"{self.name} := {self.value:g}"

    def to_dict(self) -> dict[str, Any]:
        if self.kind == "reference":
            return {"stamp_ns": self.stamp_ns, "kind": "reference", "position": self.value,
                    "velocity": self.velocity}
        return {"stamp_ns": self.stamp_ns, "kind": "parameter", "name": self.name, "value": self.value}

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], source: str) -> Event:
        try:
            kind = str(d["kind"])
            stamp = int(d["stamp_ns"])
            if kind == "reference":
                ev = cls(stamp, "reference", value=float(d["position"]), velocity=float(d.get("velocity", 0.0)))
            elif kind == "parameter":
                ev = cls(stamp, "parameter", name=str(d["name"]), value=float(d["value"]))
            else:
                raise ValueError(f"unknown kind {kind!r} (reference or parameter)")
        except (KeyError, TypeError, ValueError) as exc:
            raise BagError(f"{source}: malformed event {dict(d)!r}: {exc}") from None
        if not (math.isfinite(ev.value) and math.isfinite(ev.velocity)):
            raise BagError(f"{source}: event {dict(d)!r} holds a non-finite value")
        return ev


@dataclass(frozen=True)
class Sample:
    """One estimator sample as recorded: its stamp and the CDR bytes of both messages."""

    stamp_ns: int
    wrench: bytes
    joints: bytes


@dataclass(frozen=True)
class Session:
    """A recorded session (see the module)."""

    path: Path
    bag: Path
    samples: tuple[Sample, ...]                      # the samples the recorded controller answered, in order
    commands: dict[int, tuple[float, float]]         # recorded: stamp ns -> (tau_Am1, tau_Am2), N m
    parameters: dict[str, Any]                        # the recorded controller's parameters at the start
    events: tuple[Event, ...] = ()
    overrides: dict[str, Any] = field(default_factory=lambda: dict(DEFAULT_OVERRIDES))
    tolerance: float = DEFAULT_TOLERANCE
    unanswered: int = 0                               # recorded samples without a command (before the first)
    description: str = ""

    def with_events(self, events: Sequence[Event]) -> Session:
        return replace(self, events=tuple(sorted(events, key=lambda e: e.stamp_ns)))

    def index_of(self, stamp: int) -> int:
        for i, s in enumerate(self.samples):
            if s.stamp_ns == stamp:
                return i
        raise KeyError(stamp)


def _header_stamp(raw: bytes, msg_type: Any) -> int:
    """The header stamp (ns) of a CDR message whose first field is a std_msgs/Header: read in place for
    little-endian CDR (the encapsulation header, then int32 sec and uint32 nanosec), else deserialised."""
    if len(raw) >= 12 and raw[0] == 0 and raw[1] == 1:
        sec, nanosec = struct.unpack_from("<iI", raw, 4)
        return int(sec) * 1_000_000_000 + int(nanosec)
    return stamp_ns(deserialize_message(raw, msg_type).header.stamp)


def _topic(namespace: str, relative: str) -> str:
    ns = "/" + namespace.strip("/")
    return f"{'' if ns == '/' else ns}/{relative}"


@dataclass(frozen=True)
class Recording:
    """What :func:`read_bag` finds in a session's bag."""

    samples: list[Sample]                        # the samples the controller answered, in stamp order
    commands: dict[int, tuple[float, float]]     # stamp ns -> (tau_Am1, tau_Am2)
    parameters: dict[str, Any]                   # the controller's parameters at the start
    unanswered: int                              # samples before its first command, or left unanswered
    references: list[tuple[float, float]]        # (q_d, q_d') of each rdja/reference message, in order
    changes: list[tuple[str, Any]]               # (name, value) of each recorded parameter change, in order


def read_bag(bag: Path, namespace: str = "/", node: str = CONTROLLER) -> Recording:
    """The controller's inputs, commands, parameters and set-points recorded in a session's bag."""
    topics = {_topic(namespace, RDJA.joint_states): "js", _topic(namespace, RDJA.external_wrench): "w",
              _topic(namespace, RDJA.actuator_commands): "cmd", _topic(namespace, RDJA.reference): "ref"}
    js: dict[int, bytes] = {}
    wr: dict[int, bytes] = {}
    commands: dict[int, tuple[float, float]] = {}
    references: list[tuple[float, float]] = []
    with open_bag(bag) as reader:
        conns = [c for c in reader.connections if c.topic in topics]
        found = {topics[c.topic] for c in conns}
        if not found >= {"js", "w", "cmd"}:
            missing = [t for t, k in topics.items() if k not in found and k != "ref"]
            raise BagError(f"{bag}: the session needs {', '.join(missing)}")
        recorded = decode_parameters(custom_data(reader), str(bag))
        kind = {c.id: topics[c.topic] for c in conns}
        for conn, _, data in raw_messages(reader, conns, str(bag)):
            k = kind[conn.id]
            raw = bytes(data)
            if k == "cmd":
                msg = deserialize_message(raw, JointState)
                if list(msg.name) != list(RDJA_ACTUATORS) or len(msg.effort) != 2:
                    raise BagError(f"{bag}: a recorded command names {list(msg.name)} with {len(msg.effort)} efforts")
                commands[stamp_ns(msg.header.stamp)] = (float(msg.effort[0]), float(msg.effort[1]))
            elif k == "js":
                js[_header_stamp(raw, JointState)] = raw
            elif k == "ref":
                r = deserialize_message(raw, JointState)
                references.append((float(r.position[0]) if len(r.position) else math.nan,
                                   float(r.velocity[0]) if len(r.velocity) else 0.0))
            else:
                wr[_header_stamp(raw, WrenchStamped)] = raw
    fqn = "/" + node if "/" + node in recorded.nodes else next(
        (k for k in recorded.nodes if k.rsplit("/", 1)[-1] == node), None)
    if fqn is None:
        raise BagError(f"{bag}: the bag records no parameters of {node}")
    if not commands:
        raise BagError(f"{bag}: no recorded command")
    first = min(commands)
    unknown = sorted(s for s in commands if s not in js or s not in wr)
    if unknown:
        raise BagError(f"{bag}: {len(unknown)} recorded commands answer samples the bag does not hold "
                       f"(the first stamped {unknown[0]} ns): the recording missed the controller's inputs")
    stamps = sorted(s for s in js if s in wr and s >= first)
    skipped = [s for s in stamps if s not in commands]
    samples = [Sample(s, wr[s], js[s]) for s in stamps if s in commands]
    before = sum(1 for s in js if s in wr and s < first)
    return Recording(samples=samples, commands=commands, parameters=dict(recorded.nodes[fqn]),
                     unanswered=before + len(skipped), references=references,
                     changes=[(c.name, c.value) for c in recorded.changes if c.node == fqn])


def load_session(directory: str | Path) -> Session:
    """The session in ``directory`` (``session.yaml`` and the bag it names)."""
    path = Path(directory)
    spec_path = path / SESSION_FILE
    try:
        spec = yaml.safe_load(spec_path.read_text())
    except OSError as exc:
        raise BagError(f"{spec_path}: cannot read the session description: {exc}") from None
    except yaml.YAMLError as exc:
        raise BagError(f"{spec_path}: not valid YAML: {exc}") from None
    if not isinstance(spec, dict):
        raise BagError(f"{spec_path}: expected a mapping")
    events = tuple(sorted((Event.from_dict(e, str(spec_path)) for e in spec.get("events", []) or []),
                          key=lambda e: e.stamp_ns))
    bag = (path / str(spec.get("bag", "."))).resolve()
    namespace = str(spec.get("namespace", "/"))
    rec = read_bag(bag, namespace)
    stamps = {s.stamp_ns for s in rec.samples}
    for ev in events:
        if ev.stamp_ns not in stamps:
            raise BagError(f"{spec_path}: event {ev.describe()} at {ev.stamp_ns} ns is at no replayed sample")
    _check_events(events, rec, str(spec_path))
    overrides = dict(DEFAULT_OVERRIDES)
    overrides.update(spec.get("replay_overrides", {}) or {})
    return Session(path=path, bag=bag, samples=tuple(rec.samples), commands=rec.commands, parameters=rec.parameters,
                   events=events, overrides=overrides, tolerance=float(spec.get("tolerance", DEFAULT_TOLERANCE)),
                   unanswered=rec.unanswered, description=str(spec.get("description", "")))


def _check_events(events: Sequence[Event], rec: Recording, source: str) -> None:
    """The events must be what the bag recorded: its reference messages and parameter changes, in order."""
    refs = [(e.value, e.velocity) for e in events if e.kind == "reference"]
    if refs != rec.references:
        raise BagError(f"{source}: the reference events {refs} are not the bag's rdja/reference messages "
                       f"{rec.references}")
    params = [(e.name, e.value) for e in events if e.kind == "parameter"]
    if params != [(n, float(v)) for n, v in rec.changes if isinstance(v, int | float)]:
        raise BagError(f"{source}: the parameter events {params} are not the changes the bag recorded "
                       f"{rec.changes}")


def controller_parameters(session: Session) -> dict[str, Any]:
    """The fresh controller's ``-p`` parameters: the recorded ones and the replay's overrides."""
    out = {k: v for k, v in session.parameters.items() if k not in _NOT_PASSED and v is not None}
    out.update(session.overrides)
    return out


@dataclass(frozen=True)
class Comparison:
    """Replayed against recorded commands."""

    compared: int
    missing: tuple[int, ...]          # recorded stamps the replay did not answer
    max_difference: float             # N m, over the compared samples
    first_mismatch: int | None        # index into the session's samples of the first difference > tolerance
    tolerance: float

    @property
    def ok(self) -> bool:
        return not self.missing and self.first_mismatch is None

    def describe(self, session: Session) -> str:
        text = (f"{self.compared} commands compared, largest difference {self.max_difference:.3g} N m "
                f"(tolerance {self.tolerance:g})")
        if self.missing:
            text += f"; {len(self.missing)} recorded commands not answered"
        if self.first_mismatch is not None:
            s = session.samples[self.first_mismatch]
            text += (f"; the first beyond the tolerance: sample {self.first_mismatch} (stamp {s.stamp_ns} ns), "
                     f"recorded {session.commands[s.stamp_ns]}")
        return text


def compare(session: Session, replayed: Mapping[int, tuple[float, float]]) -> Comparison:
    """Pair replayed and recorded commands by stamp."""
    worst = 0.0
    first: int | None = None
    missing = []
    n = 0
    for i, s in enumerate(session.samples):
        got = replayed.get(s.stamp_ns)
        if got is None:
            missing.append(s.stamp_ns)
            continue
        want = session.commands[s.stamp_ns]
        d = max(abs(got[0] - want[0]), abs(got[1] - want[1]))
        if not math.isfinite(d):
            d = math.inf
        n += 1
        worst = max(worst, d)
        if d > session.tolerance and first is None:
            first = i
    return Comparison(compared=n, missing=tuple(missing), max_difference=worst, first_mismatch=first,
                      tolerance=session.tolerance)


class Feeder:
    """Replays sessions into a running controller from a node of its own (:class:`DemoNode`)."""

    def __init__(self, domain_id: int, node_name: str = CONTROLLER, name: str = "rdja_replay") -> None:
        self.demo = DemoNode(domain_id, name=name)
        self.node_name = node_name
        node = self.demo.node
        self._cond = threading.Condition()
        self._commands: dict[int, tuple[float, float]] = {}
        self.pub_wrench = node.create_publisher(WrenchStamped, RDJA.external_wrench, qos.CONTROL)
        self.pub_joints = node.create_publisher(JointState, RDJA.joint_states, qos.CONTROL)
        self.pub_reference = node.create_publisher(JointState, RDJA.reference, qos.COMMAND_INPUT)
        self.sub = node.create_subscription(JointState, RDJA.actuator_commands, self._on_command, qos.CONTROL)

    def _on_command(self, msg: JointState) -> None:
        if len(msg.effort) != 2:
            return
        with self._cond:
            self._commands[stamp_ns(msg.header.stamp)] = (float(msg.effort[0]), float(msg.effort[1]))
            self._cond.notify_all()

    def close(self) -> None:
        self.demo.close()

    def __enter__(self) -> Feeder:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def wait_connected(self, timeout: float = 30.0, alive: Callable[[], None] | None = None) -> None:
        """Until the controller's inputs and output are matched with this node's endpoints."""
        def connected() -> bool:
            if alive is not None:
                alive()
            return (self.pub_wrench.get_subscription_count() >= 1 and self.pub_joints.get_subscription_count() >= 1
                    and self.pub_reference.get_subscription_count() >= 1 and self.sub.get_publisher_count() >= 1
                    and self._status() is not None)
        self.demo.wait_for(connected, timeout, f"{self.node_name}'s topics and /diagnostics")

    def _status(self) -> dict[str, str] | None:
        return self.demo.diagnostics(f"{self.node_name}: impedance")

    def _apply(self, ev: Event, timeout: float) -> None:
        if ev.kind == "parameter":
            result = self.demo.set_parameters(self.node_name, {ev.name: ev.value}, timeout=timeout)[0]
            if not result.successful:
                raise DemoError(f"{self.node_name} refused {ev.describe()}: {result.reason}")
            return
        self.pub_reference.publish(joint_state(seconds_to_stamp(ev.stamp_ns * 1e-9), ("output",),
                                               position=(ev.value,), velocity=(ev.velocity,)))

        def confirmed() -> bool:
            st = self._status()
            if st is None or "q_d_rad" not in st:
                return False
            return abs(float(st["q_d_rad"]) - ev.value) <= 1e-5 * max(1.0, abs(ev.value))
        self.demo.wait_for(confirmed, timeout, f"{self.node_name}'s /diagnostics to show q_d = {ev.value:g} rad")

    def replay(self, session: Session, window: int = 2, timeout: float = 10.0,
               alive: Callable[[], None] | None = None) -> dict[int, tuple[float, float]]:
        """The commands a fresh controller gives for the session's samples (stamp ns -> efforts)."""
        if not 1 <= window <= 2:
            raise ValueError(f"window must be 1 or 2 samples (the inputs are depth 5), got {window}")
        with self._cond:
            self._commands.clear()
        events: dict[int, list[Event]] = {}
        for ev in session.events:
            events.setdefault(ev.stamp_ns, []).append(ev)
        sent: list[int] = []

        def answered(upto: int) -> None:
            """Wait until the samples sent[:upto] have their commands."""
            deadline = time.monotonic() + timeout
            with self._cond:
                while not all(s in self._commands for s in sent[:upto]):
                    left = deadline - time.monotonic()
                    if left <= 0.0:
                        missing = next(s for s in sent[:upto] if s not in self._commands)
                        raise DemoError(f"{self.node_name} gave no command for the sample stamped {missing} ns "
                                        f"within {timeout:g} s")
                    self._cond.wait(min(left, 0.5))
            if alive is not None:
                alive()

        for s in session.samples:
            if s.stamp_ns in events:
                answered(len(sent))
                for ev in events[s.stamp_ns]:
                    self._apply(ev, timeout)
            elif len(sent) >= window:
                answered(len(sent) - window + 1)
            self.pub_wrench.publish(s.wrench)
            self.pub_joints.publish(s.joints)
            sent.append(s.stamp_ns)
        answered(len(sent))
        with self._cond:
            return dict(self._commands)


def locate_events(session: Session, planned: Sequence[Event],
                  run: Callable[[Session], dict[int, tuple[float, float]]]) -> tuple[Session, list[str]]:
    """The session with its planned events (kinds and values, in order; stamps ignored) placed at the
    samples from which the recording shows them acting, by replaying (``run`` replays a session into a
    fresh controller). Raises DemoError when the recording cannot be reproduced."""
    located: list[Event] = []
    log: list[str] = []
    for ev in planned:
        trial = session.with_events(located)
        cmp = compare(trial, run(trial))
        if cmp.missing:
            raise DemoError(f"replay incomplete: {cmp.describe(trial)}")
        if cmp.first_mismatch is None:
            raise DemoError(f"the recording never shows {ev.describe()}: every command matched without it")
        m = cmp.first_mismatch
        # a reference acts at the first step that sees it; a gain change ramps from the first step after it,
        # which may still give the old command (smoothstep(0) = 0): try m, then the sample before.
        for k in ((m,) if ev.kind == "reference" else (m - 1, m)):
            if k < 0:
                continue
            cand = [*located, replace(ev, stamp_ns=session.samples[k].stamp_ns)]
            check = compare(session.with_events(cand), run(session.with_events(cand)))
            if check.first_mismatch is None or check.first_mismatch > m + 1:
                located = cand
                log.append(f"{ev.describe()}: acts from sample {k} (stamp {session.samples[k].stamp_ns} ns)")
                break
        else:
            raise DemoError(f"{ev.describe()} reproduces no recorded command from sample {m}: "
                            f"{cmp.describe(trial)}")
    final = session.with_events(located)
    cmp = compare(final, run(final))
    if not cmp.ok:
        raise DemoError(f"the recording does not replay: {cmp.describe(final)}")
    log.append(f"verified: {cmp.describe(final)}")
    return final, log


def write_session_file(session: Session, description: str, recorded_with: Mapping[str, Any]) -> Path:
    """``session.yaml`` of a located session (see the module)."""
    rel = session.bag.relative_to(session.path.resolve()) if session.bag.is_relative_to(session.path.resolve()) \
        else session.bag
    doc = {
        "description": description,
        "bag": str(rel),
        "namespace": "/",
        "controller": CONTROLLER,
        "samples": len(session.samples),
        "first_stamp_ns": session.samples[0].stamp_ns,
        "last_stamp_ns": session.samples[-1].stamp_ns,
        "tolerance": session.tolerance,
        "replay_overrides": dict(session.overrides),
        "events": [e.to_dict() for e in session.events],
        "recorded_with": dict(recorded_with),
    }
    path = session.path / SESSION_FILE
    header = ("# Replay regression session of impedance_controller (tests/test_replay_regression.py).\n"
              "# Written by: python -m rdja_control.tools.record_regression (run it again when the control law\n"
              "# changes on purpose, then commit this directory). Format: rdja_control/tools/regression.py.\n")
    path.write_text(header + yaml.safe_dump(doc, sort_keys=False))
    return path
