"""The fault campaign's figures: each system test of a fault records what it measured; ``make faults``
prints them as one table (``python tests/rdja_faults.py``).

A record: the fault, the reaction seen, the time from the fault to the stop (s), the peak |command| the
drives applied after the fault (N m, actuator side), the peak |q| (rad; the output of the RDJ-DA) and the
bound the test asserted. Figures go to ``$RDJA_FAULT_FIGURES`` (default ``out/faults/figures.jsonl``).
"""

from __future__ import annotations

import itertools
import json
import math
import os
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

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


if __name__ == "__main__":
    target = Path(sys.argv[1]) if len(sys.argv) > 1 else FIGURES
    if not target.exists():
        raise SystemExit(f"no fault figures at {target}: run the fault tests first (make faults)")
    print(table(target))
