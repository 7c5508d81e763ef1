"""can_motor_driver at a 1 ms SYNC with both presets: cycle period, missed cycles, CPU, bus load.

Each preset runs as its own process (``simulate:=true``, ``can_log`` to a temporary .log) on a ROS domain of
its own, with a controller stand-in that answers every actuator state with a command (zero torque for the
RDJ-DA, the current motor angles for the arm), for ``--seconds`` (default 6 s). Reported:

* SYNC period p50 / p99 / max and missed cycles, from the SYNC frames of the CAN log (the time each SYNC
  was sent) and from the node's own /diagnostics (``can_motor_driver: cycle``), which also gives its CPU
  use; the process's CPU is read from /proc as well;
* bus load: the worst-case bits (bit stuffing, 11-bit ids) of every logged frame per second, against the
  1 Mbit/s bus, and the same for one nominal cycle of the PDO mapping.

Targets (issue 3): RDJ-DA at most 60 % worst-case bus load, arm at most 80 %, p99 cycle period within 0.2 ms
of nominal. The figures depend on the host: other processes on the same cores show up in p99 and max.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests"))
os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
os.environ.setdefault("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")

from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from rdja_testing import Graph, Probe, domain_lease  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402

from rdja_drivers.busload import frame_bits  # noqa: E402
from rdja_drivers.canlog import log_bus_load, read_frames  # noqa: E402
from rdja_drivers.hardware import load_hardware  # noqa: E402
from rdja_msgs_py.conversions import joint_state  # noqa: E402
from rdja_msgs_py.names import DIAGNOSTICS, topics_for  # noqa: E402

T = 1e-3
TARGET_LOAD = {"nagai2011": 0.60, "salvucci2013": 0.80}


def nominal_bits(name: str) -> float:
    """Worst-case bits of one cycle of the preset's PDO mapping (event-driven TPDO2 at its timer)."""
    hw = load_hardware(name)
    bits = float(frame_bits(0))
    for d in hw.drives:
        bits += frame_bits(sum(o.size for o in d.rpdo1)) + frame_bits(sum(o.size for o in d.tpdo1))
        if d.tpdo2 and d.tpdo2_event_timer > 0:
            bits += frame_bits(sum(o.size for o in d.tpdo2)) * T / d.tpdo2_event_timer
    return bits


def cpu_seconds(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def diag_values(msg: DiagnosticArray, name: str) -> dict[str, str]:
    for s in msg.status:
        if s.name == name:
            return {kv.key: kv.value for kv in s.values}
    return {}


def run(name: str, seconds: float, workdir: Path, controller: bool = True) -> dict[str, float]:
    hw = load_hardware(name)
    topics = topics_for(hw.mechanism)
    log = workdir / f"{name}.log"
    with domain_lease() as domain:
        graph = Graph(domain, workdir)
        probe = Probe(domain, name="bench_probe")
        try:
            proc = graph.start("rdja_drivers", "can_motor_driver",
                               params={"simulate": True, "hardware": name, "can_log": str(log)})
            diag = probe.subscribe(DiagnosticArray, DIAGNOSTICS)
            pub = probe.publisher(JointState, topics.actuator_commands)
            csp = hw.mode == "csp"

            def answer(msg: JointState) -> None:      # a controller: one command per state
                if csp:
                    pub.publish(joint_state(msg.header.stamp, hw.actuator_names, position=list(msg.position)))
                else:
                    pub.publish(joint_state(msg.header.stamp, hw.actuator_names, effort=[0.0] * len(msg.name)))

            if controller:
                probe.node.create_subscription(JointState, topics.actuator_states, answer, 5)
            probe.wait_for(lambda: any(diag_values(m, "can_motor_driver: cycle").get("cycles", "0") != "0"
                                       for m in diag.messages), 40.0, "the driver's cycle", graph)
            time.sleep(1.0)                                # settle
            c0, w0, t_start = cpu_seconds(proc.popen.pid), time.monotonic(), time.time()
            time.sleep(seconds)
            cpu = (cpu_seconds(proc.popen.pid) - c0) / (time.monotonic() - w0)
            t_end = time.time()
            last = diag.last()
            cycle = diag_values(last, "can_motor_driver: cycle")
            rc = proc.interrupt()
        finally:
            probe.close()
            graph.stop()
    frames = read_frames(log)
    syncs = np.array([f.t for f in frames if f.can_id == 0x080 and not f.data and t_start <= f.t <= t_end])
    periods = np.diff(syncs)
    load = log_bus_load(frames, 1_000_000, float(syncs[0]), float(syncs[-1]))
    return {
        "exit": float(rc), "cycles": float(len(periods)),
        "p50": float(np.percentile(periods, 50)), "p99": float(np.percentile(periods, 99)),
        "max": float(periods.max()), "missed": float(np.sum(np.floor(periods / T + 0.5) - 1.0)),
        "node_p50": float(cycle.get("period_p50_ms", "nan")) * 1e-3,
        "node_p99": float(cycle.get("period_p99_ms", "nan")) * 1e-3,
        "node_max": float(cycle.get("period_max_ms", "nan")) * 1e-3,
        "node_missed": float(cycle.get("missed_cycles", "nan")),
        "node_cpu": float(cycle.get("cpu_percent", "nan")) / 100.0,
        "cpu": cpu, "load": load.load, "bps": load.bits_per_second,
        "nominal": nominal_bits(name) / T / 1e6,
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seconds", type=float, default=6.0, help="measured run per preset, s")
    ap.add_argument("--no-controller", action="store_true",
                    help="no controller stand-in: the driver alone, commands absent (zero torque / hold)")
    ap.add_argument("presets", nargs="*", default=["nagai2011", "salvucci2013"])
    args = ap.parse_args()
    try:
        load1 = os.getloadavg()[0]
    except OSError:
        load1 = float("nan")
    who = "no controller" if args.no_controller else "a controller answering every state"
    print(f"can_motor_driver, SYNC 1 ms, simulate:=true, {who}, {args.seconds:g} s per preset "
          f"(host: {os.cpu_count()} CPUs, load average {load1:.2f})")
    results = {}
    with tempfile.TemporaryDirectory(prefix="bench_driver_") as tmp:
        for name in args.presets:
            results[name] = run(name, args.seconds, Path(tmp), controller=not args.no_controller)
    ok = True
    print(f"{'preset':<14}{'cycles':>7}{'p50 ms':>9}{'p99 ms':>9}{'max ms':>9}{'missed':>8}{'CPU %':>8}"
          f"{'bus load':>10}{'nominal':>9}{'target':>8}")
    for name, r in results.items():
        target = TARGET_LOAD.get(name, 0.80)
        print(f"{name:<14}{r['cycles']:>7.0f}{1e3 * r['p50']:>9.3f}{1e3 * r['p99']:>9.3f}{1e3 * r['max']:>9.2f}"
              f"{r['missed']:>8.0f}{100 * r['cpu']:>8.1f}{100 * r['load']:>9.1f}%{100 * r['nominal']:>8.1f}%"
              f"{100 * target:>7.0f}%")
        print(f"{'':<14}node's own view: p50 {1e3 * r['node_p50']:.3f} ms, p99 {1e3 * r['node_p99']:.3f} ms, "
              f"max {1e3 * r['node_max']:.2f} ms, {r['node_missed']:.0f} missed, CPU {100 * r['node_cpu']:.1f} %; "
              f"{r['bps'] / 1e3:.0f} kbit/s logged")
        load_ok = r["load"] <= target and r["nominal"] <= target
        p99_ok = r["p99"] <= T + 0.2e-3
        print(f"{'':<14}bus load {'meets' if load_ok else 'MISSES'} the {100 * target:.0f} % target; "
              f"p99 period {'meets' if p99_ok else 'MISSES'} the 1.2 ms target")
        ok = ok and r["exit"] == 0.0
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
