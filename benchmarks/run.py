"""Run every benchmark (benchmarks/bench_*.py) in its own process, print its figures, and write them as a
dated Markdown page to ``out/bench/bench-YYYY-MM-DD-HHMM.md`` (``--out DIR``).

Benchmarks measure speed and report it against the targets of the issues; they are never part of
``make test``. Each bench_*.py prints its own table and exits non-zero only if it could not run. Beside
each one a 1 kHz C loop measures the host's floor (``tests/rdja_measurements.py``), which the page gives
next to its figures; ``bench_composed`` measures its own during each of its cases. Copy a page worth
keeping to ``docs/measurements/`` (docs/measurements/README.md).

    python benchmarks/run.py [NAME ...] [--out DIR]     # NAME: bench_composed or composed, ...
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from datetime import datetime
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "tests"))

from rdja_measurements import BenchRun, bench_page, c_floor_beside, compile_c_loop, write_page  # noqa: E402

#: Benchmarks that run the C loop themselves, beside each of their cases.
OWN_FLOOR = {"bench_composed"}


def _run(bench: Path) -> tuple[int, str]:
    """Run one bench, echoing its output as it comes; (exit status, the output)."""
    proc = subprocess.Popen([sys.executable, str(bench)], stdout=subprocess.PIPE, text=True, bufsize=1)
    assert proc.stdout is not None
    lines = []
    for line in proc.stdout:
        print(line, end="", flush=True)
        lines.append(line)
    return proc.wait(), "".join(lines)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("names", nargs="*", metavar="NAME", help="only these benchmarks (bench_composed or composed)")
    ap.add_argument("--out", type=Path, default=Path("out/bench"), help="where the dated page goes (%(default)s)")
    args = ap.parse_args()
    only = set(args.names)
    when = datetime.now()
    runs: list[BenchRun] = []
    with tempfile.TemporaryDirectory() as tmp:
        c_loop = compile_c_loop(Path(tmp))
        for bench in sorted(HERE.glob("bench_*.py")):
            if only and bench.stem not in only and bench.stem.removeprefix("bench_") not in only:
                continue
            print(f"\n=== {bench.stem} ===", flush=True)
            t0 = time.monotonic()
            with c_floor_beside(None if bench.stem in OWN_FLOOR else c_loop) as floor:
                rc, output = _run(bench)
            runs.append(BenchRun(bench.stem, rc, time.monotonic() - t0, output, floor[0] if floor else None))
            print(f"--- {bench.stem}: exit {rc}, {runs[-1].seconds:.1f} s", flush=True)
    path = write_page(args.out, "bench", when, bench_page(runs, when, "make bench" if not only else
                                                          "python benchmarks/run.py " + " ".join(args.names)))
    print(f"\nthe figures as a dated page: {path} (copy it to docs/measurements/ to keep it)")
    failed = [r.name for r in runs if r.returncode != 0]
    if failed:
        print(f"\nbenchmarks that could not run: {', '.join(failed)}")
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
