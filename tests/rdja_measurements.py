"""Dated measurement pages: what ``make bench`` writes to ``out/bench/`` and ``make faults`` to ``out/faults/``.

A figure of speed or of a fault's reaction on a shared host means little without the host's own floor
beside it, so every page carries its date and the **C floor**: the periods of a 1 kHz C loop sleeping to
absolute deadlines with ``clock_nanosleep`` (SCHED_FIFO 10 where permitted, as the composed container
asks), run on the same host at the same time. A page is Markdown, ready to be copied to
``docs/measurements/`` (see docs/measurements/README.md).

    python tests/rdja_measurements.py beside FLOOR.json -- CMD ...   # CMD with the C loop beside it
"""

from __future__ import annotations

import contextlib
import json
import os
import platform
import shutil
import signal
import subprocess
import sys
import tempfile
from collections.abc import Iterator, Sequence
from dataclasses import asdict, dataclass
from datetime import datetime
from pathlib import Path

#: The C floor: a 1 kHz loop to absolute deadlines; argv: periods (at most), SCHED_FIFO priority (0: none).
#: It stops early on SIGINT or SIGTERM and prints p50 p99 p99.9 max (ms) and the number of periods.
C_LOOP = r"""
#include <sched.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
static volatile sig_atomic_t stop = 0;
static void on_signal(int sig) { (void)sig; stop = 1; }
static int cmp(const void *a, const void *b) {
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}
int main(int argc, char **argv) {
    int n = atoi(argv[1]), prio = argc > 2 ? atoi(argv[2]) : 0, i;
    if (prio > 0) { struct sched_param p = {.sched_priority = prio}; sched_setscheduler(0, SCHED_FIFO, &p); }
    signal(SIGINT, on_signal); signal(SIGTERM, on_signal);
    double *d = malloc(sizeof(double) * (n > 0 ? n : 1));
    struct timespec t, now, prev;
    clock_gettime(CLOCK_MONOTONIC, &t); prev = t;
    for (i = 0; i < n && !stop; i++) {
        t.tv_nsec += 1000000; if (t.tv_nsec >= 1000000000) { t.tv_nsec -= 1000000000; t.tv_sec += 1; }
        clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &t, NULL);
        clock_gettime(CLOCK_MONOTONIC, &now);
        d[i] = (now.tv_sec - prev.tv_sec) * 1e3 + (now.tv_nsec - prev.tv_nsec) * 1e-6; prev = now;
    }
    if (i == 0) { printf("nan nan nan nan 0\n"); return 0; }
    qsort(d, i, sizeof(double), cmp);
    printf("%f %f %f %f %d\n", d[i / 2], d[(int)(0.99 * i)], d[(int)(0.999 * i)], d[i - 1], i);
    return 0;
}
"""

#: SCHED_FIFO priority of the C loop (the composed container's threads ask for the same).
C_LOOP_PRIORITY = 10


@dataclass(frozen=True)
class CFloor:
    """The host's floor over a run: the C loop's period percentiles (ms) and how many periods it saw."""

    p50_ms: float
    p99_ms: float
    p999_ms: float
    max_ms: float
    periods: int

    @classmethod
    def parse(cls, output: str) -> CFloor:
        """From the C loop's output line (``p50 p99 p99.9 max [periods]``)."""
        f = output.split()
        return cls(float(f[0]), float(f[1]), float(f[2]), float(f[3]), int(f[4]) if len(f) > 4 else 0)

    def text(self) -> str:
        return (f"C loop (1 ms, clock_nanosleep) period p50 {self.p50_ms:.3f} / p99 {self.p99_ms:.3f} / "
                f"p99.9 {self.p999_ms:.3f} / max {self.max_ms:.2f} ms over {self.periods} periods")

    def save(self, path: Path) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(asdict(self)) + "\n")

    @classmethod
    def load(cls, path: Path) -> CFloor | None:
        """A floor saved by :meth:`save` (None when there is none: no compiler, or the run did not happen)."""
        try:
            return cls(**json.loads(path.read_text()))
        except (OSError, ValueError, TypeError):
            return None


def compile_c_loop(directory: Path) -> Path | None:
    """The C loop compiled into ``directory`` (None without a C compiler)."""
    cc = shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        return None
    src, exe = directory / "c_floor.c", directory / "c_floor"
    src.write_text(C_LOOP)
    subprocess.run([cc, "-O2", "-o", str(exe), str(src)], check=True)
    return exe


class CLoop:
    """The C loop running beside something else until :meth:`stop` (at most ``max_seconds``)."""

    def __init__(self, exe: Path, max_seconds: float = 3600.0) -> None:
        self.proc = subprocess.Popen([str(exe), str(int(max_seconds * 1000)), str(C_LOOP_PRIORITY)],
                                     stdout=subprocess.PIPE, text=True)

    def stop(self) -> CFloor | None:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
        out, _ = self.proc.communicate(timeout=30.0)
        floor = CFloor.parse(out) if out.strip() else None
        return floor if floor is not None and floor.periods else None


@contextlib.contextmanager
def c_floor_beside(exe: Path | None, max_seconds: float = 3600.0) -> Iterator[list[CFloor]]:
    """Run the C loop while the block runs; the list holds its floor afterwards (empty without ``exe``)."""
    got: list[CFloor] = []
    loop = CLoop(exe, max_seconds) if exe is not None else None
    try:
        yield got
    finally:
        if loop is not None:
            floor = loop.stop()
            if floor is not None:
                got.append(floor)


def host_text() -> str:
    """The host in one line: name, kernel, CPU model and count, Python."""
    cpu = platform.processor() or platform.machine()
    with contextlib.suppress(OSError):
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    return (f"{platform.node()}, Linux {platform.release()}, {os.cpu_count()} x {cpu}, "
            f"Python {platform.python_version()}")


def markdown_of_output(text: str) -> list[str]:
    """A program's printed output as Markdown: runs of lines that are Markdown table rows stay a table,
    everything else goes into ``text`` code blocks."""
    out: list[str] = []
    block: list[str] = []
    kind = ""
    for line in [*text.rstrip("\n").splitlines(), None]:
        this = "" if line is None else ("table" if line.lstrip().startswith("|") else "text")
        if this != kind and block:
            out += (["", *block, ""] if kind == "table" else ["", "```text", *block, "```", ""])
            block = []
        kind = this
        if line is not None and (kind == "table" or block or line.strip()):
            block.append(line.strip() if kind == "table" else line)
    collapsed: list[str] = []
    for line in out:                      # one empty line between blocks
        if not (line == "" and (not collapsed or collapsed[-1] == "")):
            collapsed.append(line)
    return collapsed[:-1] if collapsed and collapsed[-1] == "" else collapsed


def floor_text(floor: CFloor | None) -> str:
    return floor.text() if floor is not None else "not measured (no C compiler)"


def page(title: str, when: datetime, floor: str, body: Sequence[str], command: str, host: str | None = None) -> str:
    """A dated measurement page: title, date, host, the C floor (:func:`floor_text`), the command that
    measured, the body."""
    lines = [f"# {title}, {when:%Y-%m-%d %H:%M}",
             "",
             f"* date: {when:%Y-%m-%d %H:%M} (local time)",
             f"* host: {host if host is not None else host_text()}",
             f"* host's floor: {floor}",
             f"* measured with: `{command}`",
             "",
             *body]
    return "\n".join(lines).rstrip() + "\n"


def write_page(directory: Path, stem: str, when: datetime, text: str) -> Path:
    """``directory/<stem>-YYYY-MM-DD-HHMM.md`` (a new name for every run)."""
    directory.mkdir(parents=True, exist_ok=True)
    path = directory / f"{stem}-{when:%Y-%m-%d-%H%M}.md"
    path.write_text(text)
    return path


@dataclass(frozen=True)
class BenchRun:
    """One benchmark's run: its name, exit status, wall-clock seconds, printed output and the C floor
    measured beside it (None where the bench measures its own, or there is no compiler)."""

    name: str
    returncode: int
    seconds: float
    output: str
    floor: CFloor | None


def bench_page(runs: Sequence[BenchRun], when: datetime, command: str = "make bench", host: str | None = None) -> str:
    """The dated page of a ``make bench`` run: each benchmark's figures with the floor measured beside it."""
    body: list[str] = []
    for r in runs:
        beside = r.floor.text() if r.floor is not None else "the bench's own (its C loop column)"
        body += [f"## {r.name}", "", f"exit {r.returncode}, {r.seconds:.1f} s; host's floor: {beside}", "",
                 *markdown_of_output(r.output), ""]
    return page("Benchmarks", when, "beside each benchmark, below", body, command, host)


def _beside(argv: Sequence[str]) -> int:
    """``beside FLOOR.json -- CMD ...``: run CMD with the C loop beside it, save the floor, CMD's status."""
    if len(argv) < 3 or argv[1] != "--":
        print("usage: rdja_measurements.py beside FLOOR.json -- CMD ...", file=sys.stderr)
        return 2
    target = Path(argv[0])
    with tempfile.TemporaryDirectory() as tmp, c_floor_beside(compile_c_loop(Path(tmp))) as floor:
        rc = subprocess.call(list(argv[2:]))
    if floor:
        floor[0].save(target)
        print(f"host's floor: {floor[0].text()}")
    return rc


if __name__ == "__main__":
    if len(sys.argv) > 1 and sys.argv[1] == "beside":
        raise SystemExit(_beside(sys.argv[2:]))
    raise SystemExit("usage: rdja_measurements.py beside FLOOR.json -- CMD ...")
