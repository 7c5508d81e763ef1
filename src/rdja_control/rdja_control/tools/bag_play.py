"""``rdja-bag play``: publish a bag's messages at their recorded timing.

Messages go out in bag order (receive-time order; rosbags merges the storage chunks by time, equal times
in write order), so a replay is deterministic. Message k is published ``(t_k - t_start) / rate``
seconds after the replay started, where ``t_start`` is the bag's first time plus ``--start-offset``;
with ``--loop`` the replay starts over when it ends. The raw CDR bytes are published unchanged
(rclpy's ``publish`` of bytes), with the QoS the recording's publishers offered
(:func:`rdja_msgs_py.bags.writing.qos_to_rclpy`). ``--clock HZ`` also publishes the bag time on ``/clock``
(rosgraph_msgs/Clock, best effort like rclcpp's ClockQoS), so nodes with ``use_sim_time`` follow the
replay; it runs at ``rate`` times bag speed like the messages.

Once a second of the replay the player reports its progress on ``/diagnostics``. Everything that can
be checked is checked before the first message is published: the bag opens, the
selected and remapped topics exist, their types are installed and were recorded with the Jazzy
definitions, the start offset lies inside the bag.
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.duration import Duration
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.validate_full_topic_name import validate_full_topic_name
from rosbags.interfaces import Connection, ConnectionExtRosbag2
from rosgraph_msgs.msg import Clock

from rdja_msgs_py.bags.reading import BagError, open_bag, raw_messages
from rdja_msgs_py.bags.writing import message_class, qos_to_rclpy
from rdja_msgs_py.conversions import diagnostic_array, diagnostic_status
from rdja_msgs_py.names import CLOCK, DIAGNOSTICS
from rdja_msgs_py.qos import DIAGNOSTICS as DIAGNOSTICS_QOS
from rdja_msgs_py.typestore import jazzy_typestore

__all__ = ["DEFAULT_CLOCK_HZ", "PlayOptions", "PlayPlan", "parse_remap", "plan_play", "play"]

#: ``--clock`` without a rate publishes at this rate (rosbag2's default), Hz.
DEFAULT_CLOCK_HZ = 40.0
_MIN_DEPTH = 100


@dataclass(frozen=True)
class PlayOptions:
    """How ``rdja-bag play`` replays (see the command's help)."""

    rate: float = 1.0
    topics: tuple[str, ...] = ()
    remaps: Mapping[str, str] = field(default_factory=dict)
    loop: bool = False
    start_offset: float = 0.0
    clock_hz: float | None = None
    delay: float = 0.0
    wait_for_subscribers: float | None = None


@dataclass(frozen=True)
class PlayPlan:
    """A checked replay: the connections to read, where each goes and how."""

    path: Path
    connections: tuple[Connection, ...]
    targets: dict[int, str]          # connection id -> topic to publish on
    types: dict[str, Any]            # topic to publish on -> rclpy message class
    qos: dict[str, QoSProfile]
    start_ns: int                    # first bag time replayed
    end_ns: int                      # last bag time


def _absolute(name: str) -> str:
    topic = name if name.startswith("/") else "/" + name
    try:
        validate_full_topic_name(topic)
    except Exception as exc:  # rclpy raises InvalidTopicNameException
        raise BagError(f"{name!r} is not a valid topic name: {exc}") from None
    return topic


def parse_remap(text: str) -> tuple[str, str]:
    """``from:=to`` as two absolute topic names."""
    if ":=" not in text:
        raise BagError(f"remapping {text!r} must read FROM:=TO")
    a, b = text.split(":=", 1)
    return _absolute(a.strip()), _absolute(b.strip())


def plan_play(path: str | Path, options: PlayOptions) -> PlayPlan:
    """Check a replay before any ROS entity exists; BagError says what is wrong."""
    if not (math.isfinite(options.rate) and options.rate > 0.0):
        raise BagError(f"--rate must be finite and > 0, got {options.rate}")
    if not (math.isfinite(options.start_offset) and options.start_offset >= 0.0):
        raise BagError(f"--start-offset must be finite and >= 0 s, got {options.start_offset}")
    if options.clock_hz is not None and not (math.isfinite(options.clock_hz) and options.clock_hz > 0.0):
        raise BagError(f"--clock rate must be finite and > 0 Hz, got {options.clock_hz}")
    if not (math.isfinite(options.delay) and options.delay >= 0.0):
        raise BagError(f"--delay must be finite and >= 0 s, got {options.delay}")
    p = Path(path)
    store = jazzy_typestore()
    with open_bag(p) as reader:
        conns = list(reader.connections)
        in_bag = {c.topic for c in conns}
        selected = {_absolute(t) for t in options.topics}
        missing = sorted(selected - in_bag)
        if missing:
            raise BagError(f"{p}: no topic {', '.join(missing)} in the bag (topics: "
                           f"{', '.join(sorted(in_bag)) or 'none'})")
        for a in options.remaps:
            if a not in in_bag:
                raise BagError(f"{p}: cannot remap {a}: no such topic in the bag")
        chosen = [c for c in conns if not selected or c.topic in selected]
        targets: dict[int, str] = {}
        types: dict[str, Any] = {}
        qos: dict[str, QoSProfile] = {}
        for c in chosen:
            if c.msgtype in store.fielddefs and c.digest and c.digest != store.hash_rihs01(c.msgtype):
                raise BagError(f"{p}: {c.topic} was recorded with another definition of {c.msgtype} "
                               f"({c.digest}); it cannot be replayed as ROS 2 Jazzy's")
            try:
                cls = message_class(c.msgtype)
            except BagError as exc:
                raise BagError(f"{p}: cannot play {c.topic}: {exc}") from None
            target = options.remaps.get(c.topic, c.topic)
            if target in types and types[target] is not cls:
                raise BagError(f"{p}: {target} would carry two message types")
            targets[c.id] = target
            types[target] = cls
            offered = c.ext.offered_qos_profiles if isinstance(c.ext, ConnectionExtRosbag2) else []
            qos.setdefault(target, qos_to_rclpy(offered, min_depth=_MIN_DEPTH))
        count_all = int(reader.message_count)
        first = int(reader.start_time) if count_all else 0
        last = int(reader.end_time) - 1 if count_all else 0
        start = first + round(options.start_offset * 1e9)
        if count_all and start > last:
            raise BagError(f"{p}: --start-offset {options.start_offset:g} s lies beyond the bag's "
                           f"{(last - first) * 1e-9:.3f} s")
    return PlayPlan(path=p, connections=tuple(chosen), targets=targets, types=types, qos=qos, start_ns=start,
                    end_ns=last)


class BagPlayer(Node):
    """The publishers of a replay."""

    def __init__(self, plan: PlayPlan, clock: bool) -> None:
        super().__init__("rdja_bag_player")
        self.plan = plan
        self.published = 0
        self.diagnostics = self.create_publisher(DiagnosticArray, DIAGNOSTICS, DIAGNOSTICS_QOS)
        self.publishers_ = {t: self.create_publisher(plan.types[t], t, plan.qos[t]) for t in plan.types}
        clock_qos = QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT)
        self.clock_pub = self.create_publisher(Clock, CLOCK, clock_qos) if clock else None

    def publish_diagnostics(self, published: int, bag_ns: int) -> None:
        """The replay's progress on /diagnostics."""
        status = diagnostic_status(self.get_fully_qualified_name(), str(self.plan.path), "ok",
                                   f"playing: {published} messages published",
                                   {"bag": self.plan.path, "published": published, "bag_time_ns": bag_ns})
        self.diagnostics.publish(diagnostic_array(self.get_clock().now().to_msg(), [status]))

    def publish_clock(self, t_ns: int) -> None:
        if self.clock_pub is not None:
            msg = Clock()
            msg.clock.sec, msg.clock.nanosec = divmod(max(0, t_ns), 1_000_000_000)
            self.clock_pub.publish(msg)

    def wait_for_subscribers(self, timeout: float) -> list[str]:
        """Wait until every topic has a subscriber; the topics that still have none."""
        deadline = time.monotonic() + timeout
        while True:
            lonely = [t for t, p in self.publishers_.items() if p.get_subscription_count() == 0]
            if not lonely or time.monotonic() >= deadline:
                return lonely
            time.sleep(0.02)

    def flush(self, timeout: float = 2.0) -> None:
        """Let reliable subscribers acknowledge what was published before the publishers go."""
        for p in self.publishers_.values():
            if p.qos_profile.reliability == ReliabilityPolicy.RELIABLE:
                p.wait_for_all_acked(Duration(seconds=timeout))


def _sleep_until(t: float) -> None:
    dt = t - time.monotonic()
    if dt > 0.0:
        time.sleep(dt)


def _one_pass(player: BagPlayer, plan: PlayPlan, reader: Any, rate: float, clock_hz: float | None) -> int:
    wall0 = time.monotonic()
    clock_period = None if clock_hz is None else 1.0 / clock_hz
    next_clock = wall0
    pubs = {cid: player.publishers_[t] for cid, t in plan.targets.items()}
    n = 0
    next_report = wall0

    def bag_time(wall: float) -> int:
        return plan.start_ns + round((wall - wall0) * rate * 1e9)

    for conn, t_ns, data in raw_messages(reader, plan.connections, str(plan.path), start=plan.start_ns):
        target = wall0 + (t_ns - plan.start_ns) * 1e-9 / rate
        if clock_period is not None:
            while next_clock <= target:
                _sleep_until(next_clock)
                player.publish_clock(bag_time(next_clock))
                next_clock += clock_period
        _sleep_until(target)
        pubs[conn.id].publish(bytes(data))
        n += 1
        if target >= next_report:
            player.publish_diagnostics(player.published + n, t_ns)
            next_report = target + 1.0
    if clock_period is not None:
        player.publish_clock(plan.end_ns)
    return n


def play(path: str | Path, options: PlayOptions, ros_args: Sequence[str] = ()) -> int:
    """Replay a bag (module docstring); 0 on success."""
    plan = plan_play(path, options)
    rclpy.init(args=["rdja-bag", *ros_args])
    player: BagPlayer | None = None
    total = 0
    try:
        player = BagPlayer(plan, clock=options.clock_hz is not None)
        if options.wait_for_subscribers is not None:
            lonely = player.wait_for_subscribers(options.wait_for_subscribers)
            if lonely:
                raise BagError(f"no subscriber appeared on {', '.join(lonely)} within "
                               f"{options.wait_for_subscribers:g} s")
        if options.delay:
            time.sleep(options.delay)
        topics = ", ".join(sorted(plan.types)) or "none"
        print(f"rdja-bag: playing {plan.path} at {options.rate:g}x: {topics}", file=sys.stderr)
        with open_bag(plan.path) as reader:
            while True:
                n = _one_pass(player, plan, reader, options.rate, options.clock_hz)
                total += n
                player.published = total
                if not options.loop or n == 0:
                    break
        player.flush()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except RuntimeError:
        if rclpy.ok():            # not a publish that raced the shutdown of the context by SIGINT
            raise
    finally:
        print(f"rdja-bag: published {total} messages", file=sys.stderr)
        if player is not None:
            player.destroy_node()
        rclpy.try_shutdown()
    return 0
