"""The 1 kHz loop composed in one process, beside the separate-process graph and a C floor, in one run.

Each case runs a graph for ``--seconds`` of wall clock and reads the driver's own counters from
/diagnostics (a probe in this process subscribes to nothing else):

* on time: the share of SYNCs (sent + missed) that applied the command computed from the sample of the
  SYNC before (the driver's on-time count);
* SYNC period p50 / p99 (the driver's, over its last 4096 cycles) and missed SYNCs;
* CPU of the graph's processes (utime + stime from /proc over the window, % of one core);
* lockstep: the real-time factor (simulated seconds per wall second), and simulated seconds per CPU
  second of the process (what a free core would give: a host loaded by other work lowers the first,
  not the second);
* CPU µs per SYNC sent, likewise independent of other load;
* stall: the longest run of SYNCs without a fresh command (the watchdog's, skipped SYNCs included). The
  bench times the loop and does not let the watchdog stop it (:data:`TIMING_ONLY`): at the defaults a
  stall of 20 SYNCs stops and holds the drives, and this column says whether one would have.

The C floor is a 1 kHz loop sleeping to absolute deadlines with ``clock_nanosleep`` (``rdja_measurements``,
compiled here with ``cc``), with the scheduling the composed container asks for (SCHED_FIFO where permitted),
run during each wall-clock case, so it sees the same load. Targets (issue): rdja composed >= 99.5 % on time
and p99 period <= 1.15 x the C loop's; arm composed >= 99 % on time; composed rdja CPU <= 60 % of a core;
lockstep composed >= 3 x real time. "rdja composed + recorder" is the composed case with ``rdja-bag record``
taking every topic in another process (the figures are the composed process's: what observers on DDS cost the
loop); "rdja lockstep + recorder" is the same in lockstep. The "+ own recorder" cases record the same topics
inside the composed process instead (``composed_stack --record``, what ``make demo`` runs).
``--short`` runs 8 s cases (a check that the bench works, not figures).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from dataclasses import asdict, dataclass
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "tests"))

TARGET_ON_TIME = 0.995
TARGET_ON_TIME_ARM = 0.99
TARGET_P99_RATIO = 1.15
TARGET_CPU = 60.0
TARGET_RTF = 3.0



@dataclass
class Figures:
    name: str
    on_time: float = float("nan")
    p50_ms: float = float("nan")
    p99_ms: float = float("nan")
    missed: int = 0
    syncs: int = 0
    cpu: float = float("nan")
    rtf: float = float("nan")
    rtf_cpu: float = float("nan")
    cpu_per_sync_us: float = float("nan")
    c_p99_ms: float = float("nan")
    longest: int = 0          # the longest run of SYNCs without a fresh command (watchdog; a stall)


def _cpu_ticks(pids: list[int]) -> int:
    total = 0
    for pid in pids:
        with contextlib.suppress(OSError):
            for tid in os.listdir(f"/proc/{pid}/task"):
                with contextlib.suppress(OSError):
                    stat = Path(f"/proc/{pid}/task/{tid}/stat").read_text()
                    f = stat[stat.rindex(")") + 2:].split()
                    total += int(f[11]) + int(f[12])
    return total


def _status(diag: object, name: str) -> dict[str, str] | None:
    for msg in reversed(diag.messages):  # type: ignore[attr-defined]
        for st in msg.status:
            if st.name == name:
                return {kv.key: kv.value for kv in st.values}
    return None


#: The bench times the loop; it does not stop it. The timing watchdog would stop and hold the drives on a
#: stall of 20 SYNCs (a loaded host's), after which no command is on time and the figures would measure
#: the stop; its stops are widened here to what its parameters allow, and the longest stall is reported.
TIMING_ONLY = {"can_motor_driver": {"watchdog_stop_cycles": 10_000, "watchdog_min_fresh": 0.0,
                                    "watchdog_warn_fresh": 0.0}}


@contextlib.contextmanager
def graph(mechanism: str, composed: bool, lockstep: bool, domain: int,
          bag: Path | None = None) -> Iterator[list[int]]:
    """The graph's processes (``bag``: recorded inside the composed process)."""
    from rdja_control.tools.stack import Recording, Stack

    with Stack(mechanism, sim=True, lockstep=lockstep, composed=composed, domain_id=domain,
               params=TIMING_ONLY, record=None if bag is None else Recording(bag)) as stack:
        yield [c.popen.pid for c in stack.children]
        died = stack.dead()
        if died is not None:
            raise RuntimeError(str(died))


def _recorder(domain: int, out: Path) -> subprocess.Popen[str]:
    """``rdja-bag record`` of every /rdja topic (its default) into ``out``, on ``domain``."""
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain))
    return subprocess.Popen([sys.executable, "-m", "rdja_control.tools.bag_cli", "record", "-o", str(out)], env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, text=True)


def run_case(name: str, mechanism: str, composed: bool, lockstep: bool, seconds: float, c_loop: Path | None,
             domain: int, record: Path | None = None, own: bool = False) -> Figures:
    """One case; ``record``: a bag of every topic, by ``rdja-bag record`` (or in the process, ``own``)."""
    from diagnostic_msgs.msg import DiagnosticArray
    from rdja_measurements import CLoop
    from rdja_testing import Probe

    fig = Figures(name)
    probe = Probe(domain, name="bench_probe")
    recorder: subprocess.Popen[str] | None = None
    try:
        diag = probe.subscribe(DiagnosticArray, "/diagnostics")
        with graph(mechanism, composed, lockstep, domain, record if own else None) as pids:
            probe.wait_for(lambda: (_status(diag, "can_motor_driver: commands") or {}).get("state") == "fresh",
                           90.0, f"{name}: commands flowing")
            recorder = _recorder(domain, record) if record is not None and not own else None
            time.sleep(2.0 if recorder is None else 5.0)   # (the recorder: its topics subscribed)
            cyc0, cmd0, sim0 = (_status(diag, f"can_motor_driver: {s}") for s in ("cycle", "commands", "simulation"))
            t0, ticks0 = time.monotonic(), _cpu_ticks(pids)
            c_proc = CLoop(c_loop, seconds) if c_loop is not None and not lockstep else None
            longest = 0
            t_end = time.monotonic() + seconds
            while time.monotonic() < t_end:       # the safety status's longest run, per diagnostics period
                time.sleep(min(0.25, max(0.0, t_end - time.monotonic())))
                longest = max(longest, int((_status(diag, "can_motor_driver: safety") or {}).get(
                    "watchdog_longest", 0)))
            t1, ticks1 = time.monotonic(), _cpu_ticks(pids)
            time.sleep(0.7)                       # the next diagnostics (every 0.5 s)
            cyc1, cmd1, sim1 = (_status(diag, f"can_motor_driver: {s}") for s in ("cycle", "commands", "simulation"))
            if c_proc is not None and (floor := c_proc.stop()) is not None:
                fig.c_p99_ms = floor.p99_ms
            if recorder is not None:
                recorder.send_signal(signal.SIGINT)
                recorder.wait(30.0)
    finally:
        probe.close()
        if recorder is not None and recorder.poll() is None:
            recorder.kill()
    assert cyc0 and cyc1 and cmd0 and cmd1 and sim0 and sim1
    syncs = int(cyc1["cycles"]) - int(cyc0["cycles"])
    missed = int(cyc1["missed_cycles"]) - int(cyc0["missed_cycles"])
    on_time = int(cmd1["on_time"]) - int(cmd0["on_time"])
    fig.syncs, fig.missed = syncs, missed
    fig.on_time = on_time / max(1, syncs + missed)
    fig.p50_ms, fig.p99_ms = float(cyc1["period_p50_ms"]), float(cyc1["period_p99_ms"])
    fig.longest = longest
    fig.cpu = 100.0 * (ticks1 - ticks0) / os.sysconf("SC_CLK_TCK") / (t1 - t0)
    cpu_s = (ticks1 - ticks0) / os.sysconf("SC_CLK_TCK")
    if lockstep:              # (in wall clock the simulation's time is the wall clock's)
        fig.rtf = (float(sim1["time"]) - float(sim0["time"])) / (t1 - t0 + 0.7)
        fig.rtf_cpu = (float(sim1["time"]) - float(sim0["time"])) * (t1 - t0) / (t1 - t0 + 0.7) / max(cpu_s, 1e-9)
    fig.cpu_per_sync_us = 1e6 * cpu_s / max(1, syncs)
    return fig


#: (name, mechanism, composed, lockstep, recorded: "" no, "dds" by rdja-bag record, "own" in the process)
CASES = [("rdja composed", "rdja", True, False, ""), ("rdja separate", "rdja", False, False, ""),
         ("arm composed", "arm", True, False, ""), ("rdja composed lockstep", "rdja", True, True, ""),
         ("rdja composed + recorder", "rdja", True, False, "dds"),
         ("rdja composed + own recorder", "rdja", True, False, "own"),
         ("arm composed lockstep", "arm", True, True, ""),
         ("rdja lockstep + recorder", "rdja", True, True, "dds"),
         ("rdja lockstep + own recorder", "rdja", True, True, "own")]


def _figure(x: float, fmt: str) -> str:
    return "-" if math.isnan(x) else format(x, fmt)   # NaN: not measured in this case


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=30.0, help="wall-clock seconds per case")
    ap.add_argument("--short", action="store_true", help="8 s cases: check that the bench runs")
    ap.add_argument("--case", action="append", choices=[c[0] for c in CASES], default=None,
                    help="run only this case (repeatable); the targets are checked for the cases run")
    ap.add_argument("--json", type=Path, default=None, metavar="FILE",
                    help="also write every case's figures to FILE (benchmarks/compare.py reads it)")
    args = ap.parse_args()
    seconds = 8.0 if args.short else args.seconds
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    from rdja_measurements import compile_c_loop
    from rdja_testing import domain_lease

    cases = [c for c in CASES if args.case is None or c[0] in args.case]
    results = []
    with tempfile.TemporaryDirectory() as tmp, domain_lease() as domain:
        c_loop = compile_c_loop(Path(tmp))
        for name, mech, composed, lockstep, record in cases:
            bag = Path(tmp) / f"bag{len(results)}" if record else None
            results.append(run_case(name, mech, composed, lockstep, seconds, c_loop, domain, bag, own=record == "own"))
    if args.json is not None:
        args.json.write_text(json.dumps([asdict(f) for f in results], indent=1, allow_nan=True))
    print("| case | on time | missed SYNCs | period p50 / p99 (ms) | C loop p99 (ms) | p99 / C | CPU (% of a core) "
          "| CPU per SYNC (µs) | real-time factor | RTF per CPU s | longest stall (SYNCs) |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for f in results:
        print(f"| {f.name} | {100 * f.on_time:.2f} % | {f.missed} | {f.p50_ms:.3f} / {f.p99_ms:.3f} | "
              f"{_figure(f.c_p99_ms, '.3f')} | {_figure(f.p99_ms / f.c_p99_ms, '.2f')} | {f.cpu:.1f} | "
              f"{f.cpu_per_sync_us:.0f} | {_figure(f.rtf, '.2f')} | {_figure(f.rtf_cpu, '.2f')} | {f.longest} |")
    print()
    by = {f.name: f for f in results}
    checks = []
    if (rdja := by.get("rdja composed")) is not None:
        checks += [("rdja composed on time", rdja.on_time >= TARGET_ON_TIME, f"{100 * rdja.on_time:.2f} % >= 99.5 %"),
                   ("rdja composed p99 / C p99", rdja.p99_ms <= TARGET_P99_RATIO * rdja.c_p99_ms,
                    f"{rdja.p99_ms / rdja.c_p99_ms:.2f} <= {TARGET_P99_RATIO}"),
                   ("rdja composed CPU", rdja.cpu <= TARGET_CPU, f"{rdja.cpu:.1f} % <= {TARGET_CPU:g} % of a core")]
    if (arm := by.get("arm composed")) is not None:
        checks.append(("arm composed on time", arm.on_time >= TARGET_ON_TIME_ARM, f"{100 * arm.on_time:.2f} % >= 99 %"))
    if (lock := by.get("rdja composed lockstep")) is not None:
        checks.append(("lockstep composed RTF", lock.rtf >= TARGET_RTF, f"{lock.rtf:.2f} x >= {TARGET_RTF:g} x "
                       f"({lock.rtf_cpu:.2f} x per CPU second)"))
    for what, ok, text in checks:
        print(f"{'met' if ok else 'NOT MET':>8}  {what}: {text}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
