"""The dated measurement pages of ``make bench`` and ``make faults`` (tests/rdja_measurements.py,
tests/rdja_faults.py) on small fabricated inputs: date, host, the host's C floor, the figures as tables."""

from __future__ import annotations

import json
import math
import os
import shutil
import time
from datetime import datetime
from pathlib import Path

import pytest
from rdja_faults import main as faults_main
from rdja_measurements import (
    BenchRun,
    CFloor,
    bench_page,
    c_floor_beside,
    compile_c_loop,
    markdown_of_output,
    write_page,
)

WHEN = datetime(2026, 12, 24, 12, 7)
FLOOR = CFloor(p50_ms=1.0, p99_ms=1.03, p999_ms=1.2, max_ms=2.5, periods=60000)
HOST = "bench-host, Linux 6.8, 2 x Some CPU, Python 3.12.3"


def test_printed_tables_stay_tables_and_other_output_goes_into_code_blocks() -> None:
    output = ("warming up\n"
              "| case | on time |\n|---|---:|\n| rdja composed | 100.00 % |\n"
              "\n"
              "     met  rdja composed on time: 100.00 % >= 99.5 %\n")
    assert markdown_of_output(output) == [
        "```text", "warming up", "```", "",
        "| case | on time |", "|---|---:|", "| rdja composed | 100.00 % |", "",
        "```text", "     met  rdja composed on time: 100.00 % >= 99.5 %", "```"]
    assert markdown_of_output("") == []


def test_a_bench_page_is_dated_and_gives_the_floor_beside_each_benchmark(tmp_path: Path) -> None:
    runs = [BenchRun("bench_impedance", 0, 3.21, "operation  median\neq. 42     15.2\n", FLOOR),
            BenchRun("bench_composed", 0, 301.0, "| case | on time |\n|---|---:|\n| rdja composed | 99.98 % |\n", None),
            BenchRun("bench_arm", 1, 0.5, "", FLOOR)]
    text = bench_page(runs, WHEN, host=HOST)
    lines = text.splitlines()
    assert lines[0] == "# Benchmarks, 2026-12-24 12:07"
    assert "* date: 2026-12-24 12:07 (local time)" in lines
    assert f"* host: {HOST}" in lines and "* measured with: `make bench`" in lines
    floor = ("host's floor: C loop (1 ms, clock_nanosleep) period p50 1.000 / p99 1.030 / p99.9 1.200 / "
             "max 2.50 ms over 60000 periods")
    assert f"exit 0, 3.2 s; {floor}" in lines and f"exit 1, 0.5 s; {floor}" in lines
    assert "exit 0, 301.0 s; host's floor: the bench's own (its C loop column)" in lines
    assert "| rdja composed | 99.98 % |" in lines and "eq. 42     15.2" in lines
    path = write_page(tmp_path / "out" / "bench", "bench", WHEN, text)
    assert path == tmp_path / "out" / "bench" / "bench-2026-12-24-1207.md" and path.read_text() == text


def test_the_fault_table_becomes_a_dated_page_with_the_floor(tmp_path: Path,
                                                             capsys: pytest.CaptureFixture[str]) -> None:
    figures = tmp_path / "figures.jsonl"
    rows = [{"fault": "controller stalled", "reaction": "hold", "time_to_stop_ms": 27.4, "peak_command_Nm": 0.417,
             "peak_q_rad": 0.0968, "bound": "<= 20 + 12 SYNCs"},
            {"fault": "commands stamped 0", "reaction": "refused", "time_to_stop_ms": math.nan,
             "peak_command_Nm": 0.0, "peak_q_rad": math.nan, "bound": "|q| <= pi"}]
    figures.write_text("".join(json.dumps(r) + "\n" for r in rows))
    stamp = time.mktime(WHEN.timetuple())
    os.utime(figures, (stamp, stamp))
    floor = tmp_path / "c_floor.json"
    FLOOR.save(floor)
    assert CFloor.load(floor) == FLOOR and CFloor.load(tmp_path / "none.json") is None
    assert faults_main([str(figures), "--c-floor", str(floor), "--out", str(tmp_path / "faults")]) == 0
    page = (tmp_path / "faults" / "faults-2026-12-24-1207.md").read_text().splitlines()
    assert page[0] == "# Fault campaign, 2026-12-24 12:07"
    assert any(line.startswith("* host's floor: C loop (1 ms, clock_nanosleep) period p50 1.000 / p99 1.030")
               for line in page)
    assert "| controller stalled | hold | 27 | 0.417 | 0.0968 | <= 20 + 12 SYNCs |" in page
    assert "| commands stamped 0 | refused | - | 0 | - | \\|q\\| <= pi |" in page
    assert "| controller stalled | hold | 27 |" in capsys.readouterr().out   # the table is printed as before
    assert faults_main([str(tmp_path / "missing.jsonl")]) == 1


@pytest.mark.skipif(shutil.which("cc") is None and shutil.which("gcc") is None, reason="no C compiler")
def test_the_c_loop_beside_a_run_stops_with_it_and_reports_its_periods(tmp_path: Path) -> None:
    exe = compile_c_loop(tmp_path)
    with c_floor_beside(exe, max_seconds=60.0) as floor:
        deadline = time.monotonic() + 0.3
        while time.monotonic() < deadline:
            time.sleep(0.05)
    assert len(floor) == 1
    f = floor[0]
    assert 0 < f.periods < 60000                 # stopped with the block, long before its 60 s
    assert 0.0 < f.p50_ms <= f.p99_ms <= f.p999_ms <= f.max_ms
    assert CFloor.parse("1.0 1.1 1.2 3.0") == CFloor(1.0, 1.1, 1.2, 3.0, 0)   # the format bench_composed read
