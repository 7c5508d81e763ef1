"""Sensor-to-command latency of the RDJ-DA graph at 1 kHz, beside a bare rclpy relay chain.

The stack: can_motor_driver (simulate:=true) publishes ``rdja/actuator_states``; spring_deflection_estimator
turns each sample into ``rdja/external_wrench`` + ``rdja/joint_states``; impedance_controller steps on the
pair and publishes ``rdja/actuator_commands`` with the sample's stamp, which the driver applies at the next
SYNC. The bare chain has the same processes, hops and message types with no computation: a 1 kHz timer
publishing JointState, a relay publishing WrenchStamped + JointState per input, a relay pairing the two and
publishing JointState.

A probe node in this process subscribes to the first and last topic of each chain and matches them by
stamp: latency = arrival of the command - arrival of the state it was computed from (both seen by the
same executor, so its own delay cancels). A cycle is missed when the command has not arrived by the time
the next state does (it would miss the next SYNC), or never arrives. The two chains run alternately in
rounds, so slow phases of a shared machine hit both alike.

The driver's own view (stack only, from its diagnostics): SYNCs sent and missed, and how many of the
SYNCs that applied a command applied the answer to the sample of the SYNC before (on time) rather than
an older one: what the loop delay really is, without the probe in the path.

Target (issue): p99 of the stack at most 1.3 x the bare chain's, at most 1 % missed cycles.
"""

from __future__ import annotations

import argparse
import math
import os
import struct
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "tests"))

_STAMP = struct.Struct("<iI")

TARGET_P99_RATIO = 1.3
TARGET_MISSED = 0.01
PERIOD = 1e-3


# ------------------------------------------------------------------------------------------ bare chain


def _bare_role(role: str) -> None:
    """One process of the bare relay chain (run as ``bench_latency.py --role ROLE``)."""
    import rclpy
    from geometry_msgs.msg import WrenchStamped
    from rclpy.executors import ExternalShutdownException
    from sensor_msgs.msg import JointState

    from rdja_msgs_py import qos

    rclpy.init()
    node = rclpy.create_node(f"bare_{role}")
    if role == "source":
        pub = node.create_publisher(JointState, "bare/actuator_states", qos.CONTROL)

        def tick() -> None:
            msg = JointState()
            msg.header.stamp = node.get_clock().now().to_msg()
            msg.name = ["actuator1", "actuator2"]
            msg.position = [0.0, 0.0]
            msg.velocity = [0.0, 0.0]
            msg.effort = [0.0, 0.0]
            pub.publish(msg)

        node.create_timer(PERIOD, tick)
    elif role == "estimator":
        pub_w = node.create_publisher(WrenchStamped, "bare/external_wrench", qos.CONTROL)
        pub_j = node.create_publisher(JointState, "bare/joint_states", qos.CONTROL)

        def relay(msg: JointState) -> None:
            w = WrenchStamped()
            w.header.stamp = msg.header.stamp
            w.header.frame_id = "output"
            pub_w.publish(w)
            j = JointState()
            j.header.stamp = msg.header.stamp
            j.name = ["output", "q1", "q2", "spring"]
            j.position = [0.0] * 4
            j.velocity = [0.0] * 4
            j.effort = [0.0] * 4
            pub_j.publish(j)

        node.create_subscription(JointState, "bare/actuator_states", relay, qos.CONTROL)
    else:
        pub = node.create_publisher(JointState, "bare/actuator_commands", qos.CONTROL)
        pending: dict[tuple[int, int], int] = {}

        def arrive(stamp: object) -> None:
            key = (stamp.sec, stamp.nanosec)  # type: ignore[attr-defined]
            pending[key] = pending.get(key, 0) + 1
            if pending[key] == 2:
                del pending[key]
                c = JointState()
                c.header.stamp = stamp
                c.name = ["actuator1", "actuator2"]
                c.effort = [0.0, 0.0]
                pub.publish(c)
            elif len(pending) > 8:
                pending.pop(next(iter(pending)))

        node.create_subscription(JointState, "bare/joint_states", lambda m: arrive(m.header.stamp), qos.CONTROL)
        node.create_subscription(WrenchStamped, "bare/external_wrench", lambda m: arrive(m.header.stamp),
                                 qos.CONTROL)
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


@contextmanager
def bare_chain(domain: int) -> Iterator[list[int]]:
    from rdja_testing import ros_env

    procs = [subprocess.Popen([sys.executable, __file__, "--role", role], env=ros_env(domain),
                              stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT, start_new_session=True)
             for role in ("controller", "estimator", "source")]
    try:
        yield [p.pid for p in procs]
    finally:
        _stop(procs)


@contextmanager
def rdja_stack(domain: int) -> Iterator[list[int]]:
    from rdja_control.tools.stack import Stack

    with Stack("rdja", sim=True, domain_id=domain) as stack:
        yield [c.popen.pid for c in stack.children]
        died = stack.dead()
        if died is not None:
            raise RuntimeError(str(died))


def _stop(procs: list[subprocess.Popen[bytes]]) -> None:
    import signal

    for p in procs:
        if p.poll() is None:
            p.send_signal(signal.SIGINT)
    for p in procs:
        try:
            p.wait(10.0)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()


# ------------------------------------------------------------------------------------------ probe


@dataclass
class Round:
    """One recording: the latency of every command that arrived (s) and the cycles counted and missed."""

    latencies: list[float]
    cycles: int
    missed: int
    cpu: float = 0.0        # CPU of the chain's processes during the recording, % of one core
    probe_cpu: float = 0.0  # CPU of this process (the probe) meanwhile, % of one core
    on_time: int = 0        # the driver's view (stack only): SYNCs that applied the answer to the sample before
    late: int = 0           # ... SYNCs that applied an older command
    sync_cycles: int = 0    # ... SYNCs sent, and cycles missed (deadline passed), over the recording
    sync_missed: int = 0


def cpu_seconds(pids: list[int]) -> float:
    """User + system CPU time of the processes, s (Linux /proc)."""
    total = 0.0
    tick = os.sysconf("SC_CLK_TCK")
    for pid in pids:
        try:
            with open(f"/proc/{pid}/stat") as fh:
                fields = fh.read().rsplit(")", 1)[1].split()
        except OSError:
            continue
        total += (int(fields[11]) + int(fields[12])) / tick
    return total


@dataclass
class Figures:
    samples: int
    p50: float       # s
    p99: float
    max: float
    missed: float    # fraction

    @classmethod
    def of(cls, rounds: list[Round]) -> Figures:
        lat = np.array([x for r in rounds for x in r.latencies]) if any(r.latencies for r in rounds) \
            else np.array([math.nan])
        cycles = sum(r.cycles for r in rounds)
        return cls(samples=cycles, p50=float(np.percentile(lat, 50)), p99=float(np.percentile(lat, 99)),
                   max=float(np.max(lat)), missed=sum(r.missed for r in rounds) / max(1, cycles))

    def row(self, name: str) -> str:
        return (f"{name:<28} {self.samples:>7d} {self.p50 * 1e3:>8.3f} {self.p99 * 1e3:>8.3f} "
                f"{self.max * 1e3:>8.2f} {self.missed * 100:>8.2f}")


class Probe:
    """Arrival times (perf_counter) of states and commands by stamp, on one domain."""

    def __init__(self, domain: int, states: str, commands: str) -> None:
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from sensor_msgs.msg import JointState

        from rdja_msgs_py import qos
        from rdja_msgs_py.hotpath import HotPath
        from rdja_msgs_py.names import DIAGNOSTICS

        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain)
        self.node = rclpy.create_node("latency_probe", context=self.context)
        self.lock = threading.Lock()
        self.recording = False
        self.states: list[tuple[int, float]] = []
        self.commands: dict[int, float] = {}
        self.driver: dict[str, dict[str, str]] = {}   # the driver's newest diagnostics, by status name
        # Raw subscriptions on a hot path of their own (as the nodes take their samples): the stamp is read
        # from the serialized message, so the probe's own delay stays small beside the chains'.
        self.hot = HotPath(self.node, "latency-probe")
        self.hot.subscribe(JointState, states, self._on_state, qos.CONTROL, raw=True)
        self.hot.subscribe(JointState, commands, self._on_command, qos.CONTROL, raw=True)
        self.node.create_subscription(DiagnosticArray, DIAGNOSTICS, self._on_diagnostics, qos.DIAGNOSTICS)
        self.hot.start()
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._stop = False
        self.thread = threading.Thread(target=self._spin, daemon=True)
        self.thread.start()

    def _spin(self) -> None:
        while not self._stop:
            self.executor.spin_once(timeout_sec=0.05)

    @staticmethod
    def _key(data: bytes) -> int:
        """header.stamp of a serialized message: CDR, 4 bytes of encapsulation, then int32 sec, uint32 ns."""
        sec, nanosec = _STAMP.unpack_from(data, 4)
        return sec * 1_000_000_000 + nanosec

    def _on_state(self, data: bytes) -> None:
        t = time.perf_counter()
        if self.recording:
            with self.lock:
                self.states.append((self._key(data), t))

    def _on_diagnostics(self, msg: object) -> None:
        for status in msg.status:  # type: ignore[attr-defined]
            if status.name.startswith("can_motor_driver: "):
                with self.lock:
                    self.driver[status.name] = {kv.key: kv.value for kv in status.values}

    def _driver_counts(self) -> tuple[int, int, int, int]:
        """(on time, late, cycles, missed) of the driver's newest diagnostics; zeros without a driver."""
        with self.lock:
            commands = self.driver.get("can_motor_driver: commands", {})
            cycle = self.driver.get("can_motor_driver: cycle", {})
        return (int(commands.get("on_time", 0)), int(commands.get("late", 0)),
                int(cycle.get("cycles", 0)), int(cycle.get("missed_cycles", 0)))

    def _on_command(self, data: bytes) -> None:
        t = time.perf_counter()
        if self.recording:
            with self.lock:
                self.commands.setdefault(self._key(data), t)

    def record(self, seconds: float) -> Round:
        with self.lock:
            self.states.clear()
            self.commands.clear()
        before = self._driver_counts()
        self.recording = True
        time.sleep(seconds)
        self.recording = False
        time.sleep(0.05)
        after = self._driver_counts()
        on_time, late, sync_cycles, sync_missed = (b - a for a, b in zip(before, after, strict=True))
        with self.lock:
            states = list(self.states)
            commands = dict(self.commands)
        latencies = []
        missed = 0
        for i, (key, t_state) in enumerate(states[:-1]):
            t_cmd = commands.get(key)
            t_next = states[i + 1][1]
            if t_cmd is None or t_cmd > t_next:
                missed += 1
            if t_cmd is not None:
                latencies.append(t_cmd - t_state)
        return Round(latencies=latencies, cycles=max(0, len(states) - 1), missed=missed, on_time=on_time,
                     late=late, sync_cycles=sync_cycles, sync_missed=sync_missed)

    def wait_for_traffic(self, timeout: float) -> None:
        self.recording = True
        deadline = time.monotonic() + timeout
        try:
            while time.monotonic() < deadline:
                with self.lock:
                    if len(self.commands) > 200:
                        return
                time.sleep(0.05)
            raise RuntimeError(f"no commands within {timeout} s")
        finally:
            self.recording = False

    def close(self) -> None:
        self._stop = True
        self.hot.stop()
        self.thread.join(2.0)
        self.executor.shutdown()
        self.node.destroy_node()
        self.context.try_shutdown()


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--role", choices=("source", "estimator", "controller"), help=argparse.SUPPRESS)
    ap.add_argument("--seconds", type=float, default=5.0, help="measured seconds per round and chain")
    ap.add_argument("--rounds", type=int, default=2)
    args = ap.parse_args()
    if args.role:
        _bare_role(args.role)
        return 0
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    from rdja_testing import domain_lease

    from rdja_msgs_py.names import RDJA

    results: dict[str, list[Round]] = {"bare": [], "stack": []}
    for r in range(args.rounds):
        for name in ("bare", "stack"):
            with domain_lease() as domain:
                chain = bare_chain(domain) if name == "bare" else rdja_stack(domain)
                topics = (("bare/actuator_states", "bare/actuator_commands") if name == "bare"
                          else (RDJA.actuator_states, RDJA.actuator_commands))
                probe = Probe(domain, *topics)
                try:
                    with chain as pids:
                        probe.wait_for_traffic(30.0)
                        time.sleep(1.0)   # warm-up
                        cpu0, own0, wall0 = cpu_seconds(pids), time.process_time(), time.monotonic()
                        rec = probe.record(args.seconds)
                        wall = time.monotonic() - wall0
                        rec.cpu = 100.0 * (cpu_seconds(pids) - cpu0) / wall
                        rec.probe_cpu = 100.0 * (time.process_time() - own0) / wall
                finally:
                    probe.close()
                results[name].append(rec)
                fig = Figures.of([rec])
                print(f"round {r + 1} {name}: {fig.samples} cycles, p50 {fig.p50 * 1e3:.3f} ms, p99 "
                      f"{fig.p99 * 1e3:.3f} ms, missed {fig.missed * 100:.2f} %, CPU of its processes "
                      f"{rec.cpu:.0f} % of a core, probe {rec.probe_cpu:.0f} % (load average {os.getloadavg()[0]:.2f})",
                      flush=True)
                if rec.on_time + rec.late:
                    print(f"        driver's view: {rec.sync_cycles} SYNCs, {rec.sync_missed} cycles missed, "
                          f"{rec.on_time / (rec.on_time + rec.late):.1%} of the commands applied on time", flush=True)
    bare, stack = Figures.of(results["bare"]), Figures.of(results["stack"])
    print(f"\nsensor-to-command latency at 1 kHz, {args.rounds} rounds of {args.seconds:g} s per chain")
    print(f"{'chain':<28} {'samples':>7} {'p50 ms':>8} {'p99 ms':>8} {'max ms':>8} {'missed %':>8}")
    print(bare.row("bare rclpy relay chain"))
    print(stack.row("driver-estimator-controller"))
    ratio = stack.p99 / bare.p99
    ok_ratio = ratio <= TARGET_P99_RATIO
    ok_missed = stack.missed <= TARGET_MISSED
    print(f"p99 ratio stack / bare: {ratio:.2f} (target <= {TARGET_P99_RATIO}) {'OK' if ok_ratio else 'MISSED'}")
    print(f"missed cycles: {stack.missed * 100:.2f} % (target <= {TARGET_MISSED * 100:g} %) "
          f"{'OK' if ok_missed else 'MISSED'} (the bare chain: {bare.missed * 100:.2f} %)")
    on_time = sum(r.on_time for r in results["stack"])
    late = sum(r.late for r in results["stack"])
    cycles = sum(r.sync_cycles for r in results["stack"])
    missed = sum(r.sync_missed for r in results["stack"])
    seconds = args.rounds * args.seconds
    if on_time + late:
        print(f"driver's view: {cycles / seconds:.0f} SYNCs/s, {missed / seconds:.0f} missed cycles/s; "
              f"{on_time / (on_time + late):.1%} of the SYNCs with a command applied the answer to the sample "
              f"of the SYNC before ({late} older)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
