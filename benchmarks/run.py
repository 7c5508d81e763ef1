"""Run every benchmark (benchmarks/bench_*.py) in its own process and print its figures.

Benchmarks measure speed and report it against the targets of the issues; they are never part of
``make test``. Each bench_*.py prints its own table and exits non-zero only if it could not run.
"""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path


def main() -> int:
    here = Path(__file__).resolve().parent
    only = set(sys.argv[1:])
    failed = []
    for bench in sorted(here.glob("bench_*.py")):
        if only and bench.stem not in only and bench.stem.removeprefix("bench_") not in only:
            continue
        print(f"\n=== {bench.stem} ===", flush=True)
        t0 = time.monotonic()
        rc = subprocess.call([sys.executable, str(bench)])
        print(f"--- {bench.stem}: exit {rc}, {time.monotonic() - t0:.1f} s", flush=True)
        if rc != 0:
            failed.append(bench.stem)
    if failed:
        print(f"\nbenchmarks that could not run: {', '.join(failed)}")
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
