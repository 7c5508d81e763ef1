"""The fault campaign's figures: each system test of a fault records what it measured; ``make faults``
prints them as one table and writes it as a dated page, with the host's C floor measured beside the
campaign, to ``out/faults/faults-YYYY-MM-DD-HHMM.md`` (``python tests/rdja_faults.py FIGURES --c-floor
FLOOR.json --out DIR``; copy a page worth keeping to ``docs/measurements/``).

A record: the fault, the reaction seen, the time from the fault to the stop (s), the peak |command| the
drives applied after the fault (N m, actuator side), the peak |q| (rad; the output of the RDJ-DA) and the
bound the test asserted. Figures go to ``$RDJA_FAULT_FIGURES`` (default ``out/faults/figures.jsonl``).
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import os
import sys
from collections.abc import Sequence
from datetime import datetime
from pathlib import Path
from typing import Any

from rdja_measurements import CFloor, floor_text, page, write_page

#: A host stall, in SYNC periods without a SYNC: the drives apply the last command open loop meanwhile.
STALL_PERIODS = 10


def status(diag: Any, name: str) -> Any:
    """The latest ``can_motor_driver: <name>`` status a /diagnostics recorder holds (None before any)."""
    for msg in reversed(diag.messages):
        for s in msg.status:
            if s.name == f"can_motor_driver: {name}":
                return s
    return None


def safety_message(diag: Any) -> str:
    """The message of the driver's latest ``safety`` status ("" before any)."""
    s = status(diag, "safety")
    return "" if s is None else s.message


def before_stall(syncs: Sequence[float], t_end: float, period: float) -> float:
    """Where a take-over window ends: at ``t_end``, or at the last SYNC (of the sorted SYNC times ``syncs``)
    before the first host stall, no SYNC for :data:`STALL_PERIODS` periods (through a stall the drives apply
    the last command open loop, which no controller can help: what the joint does there is the host's)."""
    return min(t_end, next((a for a, b in itertools.pairwise(syncs) if b - a > STALL_PERIODS * period), t_end))


FIGURES = Path(os.environ.get("RDJA_FAULT_FIGURES", "out/faults/figures.jsonl"))


def record(fault: str, reaction: str, time_to_stop: float, peak_command: float, peak_q: float,
           bound: str) -> None:
    """Append one fault's figures (NaN where a figure does not apply)."""
    FIGURES.parent.mkdir(parents=True, exist_ok=True)
    row = {"fault": fault, "reaction": reaction, "time_to_stop_ms": 1e3 * time_to_stop,
           "peak_command_Nm": peak_command, "peak_q_rad": peak_q, "bound": bound}
    with FIGURES.open("a") as fh:
        fh.write(json.dumps(row) + "\n")
    print(f"fault figures: {row}")


def _cell(x: object, fmt: str) -> str:
    return "-" if isinstance(x, float) and math.isnan(x) else format(x, fmt)


def table(path: Path = FIGURES) -> str:
    """The recorded figures as a Markdown table (the last record of each fault)."""
    rows: dict[str, dict[str, object]] = {}
    for line in path.read_text().splitlines():
        if line.strip():
            row = json.loads(line)
            rows[str(row["fault"])] = row
    out = ["| fault | reaction | time to stop (ms) | peak \\|command\\| (N m) | peak \\|q\\| (rad) | asserted |",
           "|---|---|---:|---:|---:|---|"]
    for r in rows.values():
        out.append(f"| {r['fault']} | {r['reaction']} | {_cell(r['time_to_stop_ms'], '.0f')} | "
                   f"{_cell(r['peak_command_Nm'], '.3g')} | {_cell(r['peak_q_rad'], '.3g')} | "
                   f"{str(r['bound']).replace('|', chr(92) + '|')} |")
    return "\n".join(out)


def faults_page(figures: Path, when: datetime, floor: CFloor | None, host: str | None = None) -> str:
    """The dated page of a campaign: its table, with the date and the host's floor."""
    body = ["Each fault's time from the fault to the stop on the bus, the peak |command| the drives applied "
            "after it (N m, actuator side), the peak |q| of the output (rad), and the bound the test asserted.",
            "", table(figures)]
    return page("Fault campaign", when, floor_text(floor), body, "make faults", host)


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description="The fault campaign's figures as one table.")
    ap.add_argument("figures", type=Path, nargs="?", default=FIGURES, help="the recorded figures (%(default)s)")
    ap.add_argument("--c-floor", type=Path, default=None, metavar="FLOOR.json",
                    help="the host's floor measured beside the campaign (rdja_measurements.py beside)")
    ap.add_argument("--out", type=Path, default=None, metavar="DIR", help="also write the dated page into DIR")
    args = ap.parse_args(argv)
    if not args.figures.exists():
        print(f"no fault figures at {args.figures}: run the fault tests first (make faults)", file=sys.stderr)
        return 1
    print(table(args.figures))
    if args.out is not None:
        when = datetime.fromtimestamp(args.figures.stat().st_mtime)   # the campaign's last figure
        floor = CFloor.load(args.c_floor) if args.c_floor is not None else None
        path = write_page(args.out, "faults", when, faults_page(args.figures, when, floor))
        print(f"\nthe table as a dated page: {path} (copy it to docs/measurements/ to keep it)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
