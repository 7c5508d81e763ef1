"""The composed loop of two commits side by side, in one run: ``make bench BASE=<rev>``.

The commit ``--base`` is checked out beside this one (a git worktree under ``--dir``, set up there with
its own ``make setup``), and the cases of :mod:`bench_composed` that time the loop run for each commit in
turn, ``--rounds`` times, alternating which goes first, so that both see the same host: the graph's
executables come from each commit's own install, the bench itself (the probe, the C floor, the figures) is
this commit's. It prints, per case and commit, the median of the rounds and their range (the run-to-run
spread) of: the on-time share, the SYNC period's p99 against the C floor measured in the same case, the CPU
µs per SYNC and, in lockstep, the real-time factor; and writes the table as a dated page into ``out/bench/``
(copy it into ``docs/measurements/`` to keep it, see that folder's README).
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import subprocess
import sys
import tempfile
from datetime import datetime
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(ROOT / "tests"))

#: The cases that time the loop (bench_composed's names) and the figures compared for each.
CASES = ("rdja composed", "rdja composed lockstep", "arm composed")
FIGURES = (("on_time", "on time", lambda f: 100.0 * f["on_time"], "{:.2f} %"),
           ("p99_ratio", "p99 / C p99", lambda f: f["p99_ms"] / f["c_p99_ms"], "{:.2f}"),
           ("cpu_per_sync_us", "CPU µs / SYNC", lambda f: f["cpu_per_sync_us"], "{:.0f}"),
           ("rtf", "real-time factor", lambda f: f["rtf"], "{:.2f}"))


def _run(cmd: str, cwd: Path) -> None:
    subprocess.run(["bash", "-c", cmd], cwd=cwd, check=True)


def base_tree(rev: str, where: Path) -> Path:
    """The worktree of ``rev`` under ``where``, set up (made once, reused while ``rev`` is the same)."""
    sha = subprocess.run(["git", "rev-parse", "--short", rev], cwd=ROOT, check=True, capture_output=True,
                         text=True).stdout.strip()
    tree = where / f"rdja-{sha}"
    if not (tree / ".git").exists():
        _run(f"git worktree add --detach {tree} {sha}", ROOT)
    _run("make setup > /dev/null", tree)
    return tree


def run_cases(tree: Path, cases: list[str], seconds: float, out: Path) -> list[dict[str, float]]:
    """This commit's bench_composed on ``tree``'s graph (its venv and install), the figures of ``cases``."""
    args = " ".join(f"--case '{c}'" for c in cases)
    _run(f"set +u && source .venv/bin/activate && source install/setup.bash && set -u && "
         f"python {HERE / 'bench_composed.py'} {args} --seconds {seconds} --json {out} > /dev/null", tree)
    figures: list[dict[str, float]] = json.loads(out.read_text())
    return figures


def _stat(values: list[float], fmt: str) -> str:
    ok = [v for v in values if not math.isnan(v)]
    if not ok:
        return "-"
    med = statistics.median(ok)
    return f"{fmt.format(med)} ({fmt.format(min(ok))}–{fmt.format(max(ok))})"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--base", required=True, help="the commit to compare with (e.g. the one before a change)")
    ap.add_argument("--rounds", type=int, default=3, help="runs of every case per commit (default 3)")
    ap.add_argument("--seconds", type=float, default=20.0, help="wall-clock seconds per case and run")
    ap.add_argument("--dir", type=Path, default=Path(tempfile.gettempdir()), help="where the base worktree goes")
    ap.add_argument("--out", type=Path, default=ROOT / "out" / "bench", help="folder of the dated page")
    args = ap.parse_args()
    from rdja_measurements import page, write_page

    base = base_tree(args.base, args.dir)
    trees = {"base " + args.base: base, "this": ROOT}
    got: dict[str, dict[str, list[dict[str, float]]]] = {t: {c: [] for c in CASES} for t in trees}
    with tempfile.TemporaryDirectory() as tmp:
        for r in range(args.rounds):
            order = list(trees) if r % 2 == 0 else list(reversed(trees))
            for name in order:
                print(f"round {r + 1}/{args.rounds}: {name}", flush=True)
                for f in run_cases(trees[name], list(CASES), args.seconds, Path(tmp) / f"{r}.json"):
                    got[name][f["name"]].append(f)
    lines = [f"Each cell: median of {args.rounds} runs of {args.seconds:g} s (min–max: the run-to-run spread), "
             "the commits alternating.", "",
             "| case | commit | " + " | ".join(label for _, label, _, _ in FIGURES) + " |",
             "|---|---|" + "---:|" * len(FIGURES)]
    for case in CASES:
        for name in trees:
            runs = got[name][case]
            lines.append(f"| {case} | {name} | " + " | ".join(
                _stat([fn(f) for f in runs], fmt) for _, _, fn, fmt in FIGURES) + " |")
    print("\n".join(lines))
    when = datetime.now()
    body = [*lines, "", "The C floor of each case is measured in that case, beside the graph (the p99 / C p99 column)."]
    path = write_page(args.out, "bench-compare", when, page(
        f"The composed loop beside {args.base}", when, "in every wall-clock case (the p99 / C p99 column)", body,
        f"make bench BASE={args.base}"))
    print(f"\nwrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
