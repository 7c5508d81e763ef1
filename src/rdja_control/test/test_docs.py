"""The documentation: every relative link resolves, the README is a front page, and the generated reference
pages (``python -m rdja_control.tools.reference``) are what the code declares; the diagnostics page
describes every key the driver publishes."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

from rdja_control.tools.reference import PAGES, check_page, fill_blocks, undescribed_keys

ROOT = Path(__file__).resolve().parents[3]
README = ROOT / "README.md"
DOCS = ROOT / "docs"
#: Notes of work in progress, waiting to be placed into the pages: not part of the documentation yet.
NOTES = DOCS / "notes"

_FENCE = re.compile(r"^\s*(```|~~~)")
_LINK = re.compile(r"!?\[(?:[^\[\]]|\[[^\]]*\])*\]\(\s*<?([^)\s>]+)>?(?:\s+\"[^\"]*\")?\s*\)")
_HTML = re.compile(r"""\b(?:src|href)=["']([^"']+)["']""")
_CODE = re.compile(r"`[^`]*`")
_HEADING = re.compile(r"^(#{1,6})\s+(.*?)\s*#*\s*$")
_DATE = re.compile(r"\b20\d\d-\d\d-\d\d\b")


def pages() -> list[Path]:
    out = [README, ROOT / "CHANGELOG.md"]
    out += sorted(p for p in DOCS.rglob("*.md") if NOTES not in p.parents)
    return out


def _prose(path: Path) -> Iterator[tuple[int, str]]:
    """(line number, text) of the lines outside fenced code blocks."""
    fenced = False
    for n, line in enumerate(path.read_text().splitlines(), start=1):
        if _FENCE.match(line):
            fenced = not fenced
            continue
        if not fenced:
            yield n, line


def links(path: Path) -> list[tuple[int, str]]:
    """(line, target) of every link and image of a Markdown page, outside code."""
    out = []
    for n, line in _prose(path):
        text = _CODE.sub("", line)
        out += [(n, m.group(1)) for m in _LINK.finditer(text)]
        out += [(n, m.group(1)) for m in _HTML.finditer(text)]
    return out


def slug(heading: str) -> str:
    """The anchor GitHub makes of a heading's text."""
    text = re.sub(r"\[([^\]]*)\]\([^)]*\)", r"\1", heading)       # a link's text
    text = re.sub(r"[^\w\- ]", "", text.strip().lower())
    return text.replace(" ", "-")


def anchors(path: Path) -> set[str]:
    seen: dict[str, int] = {}
    out = set()
    for _, line in _prose(path):
        m = _HEADING.match(line)
        if m:
            base = slug(m.group(2))
            k = seen.get(base, 0)
            seen[base] = k + 1
            out.add(base if k == 0 else f"{base}-{k}")
    return out


def resolve(page: Path, target: str) -> tuple[Path, str]:
    """The file and the anchor a relative link of ``page`` points to."""
    file, _, anchor = target.partition("#")
    return ((page.parent / file).resolve() if file else page), anchor


def _external(target: str) -> bool:
    return re.match(r"^[a-z][a-z0-9+.-]*:", target) is not None


def test_every_relative_link_in_the_readme_and_the_docs_resolves() -> None:
    broken = []
    count = 0
    for page in pages():
        for n, target in links(page):
            if _external(target):
                continue
            count += 1
            file, anchor = resolve(page, target)
            where = f"{page.relative_to(ROOT)}:{n}: {target}"
            if ROOT not in file.parents and file != ROOT:
                broken.append(f"{where} (outside the repository)")
            elif not file.exists():
                broken.append(f"{where} (no {file.relative_to(ROOT)})")
            elif anchor and file.suffix == ".md" and anchor not in anchors(file):
                broken.append(f"{where} (no heading #{anchor} in {file.relative_to(ROOT)})")
    assert count > 100, f"only {count} relative links found: is the link pattern right?"
    assert not broken, "links that do not resolve:\n" + "\n".join(broken)


def test_the_link_checker_sees_a_broken_link_and_a_missing_anchor(tmp_path: Path) -> None:
    page = tmp_path / "page.md"
    page.write_text("# Top\n\n## A vendor's EDS\n\n[ok](#a-vendors-eds) [bad](#nothing) ![img](missing.png)\n"
                    "```text\n[in code](ignored.md)\n```\n`[inline](ignored.md)`\n")
    got = links(page)
    assert [t for _, t in got] == ["#a-vendors-eds", "#nothing", "missing.png"]
    assert anchors(page) == {"top", "a-vendors-eds"}
    assert slug("`can_motor_driver: safety`") == "can_motor_driver-safety"
    assert slug("`--json` output") == "--json-output"


def test_the_readme_is_a_front_page_without_dated_lines() -> None:
    lines = README.read_text().splitlines()
    assert len(lines) <= 250, f"README.md has {len(lines)} lines; the front page keeps to 250"
    dated = [f"{n}: {line}" for n, line in enumerate(lines, start=1) if _DATE.search(line)]
    assert not dated, "dated lines belong in docs/measurements/:\n" + "\n".join(dated)


def _reachable(start: Path, clicks: int) -> dict[Path, int]:
    """Markdown pages reachable from ``start`` in at most ``clicks`` links, with the clicks each needs."""
    seen = {start: 0}
    frontier = [start]
    for depth in range(1, clicks + 1):
        nxt = []
        for page in frontier:
            for _, target in links(page):
                if _external(target):
                    continue
                file, _ = resolve(page, target)
                if file.suffix == ".md" and file.exists() and file not in seen:
                    seen[file] = depth
                    nxt.append(file)
        frontier = nxt
    return seen


@pytest.mark.parametrize(("what", "heading", "needle"), [
    ("how to change Kd live", "Changing Kd live", "ros2 param set /impedance_controller Kd"),
    ("how to use a vendor's EDS", "A vendor's EDS", "eds: my_drive.eds"),
    ("what happens when the loop misses its deadlines", "When the loop misses its deadlines",
     "watchdog_stop_cycles"),
])
def test_the_readme_leads_in_two_clicks_to(what: str, heading: str, needle: str) -> None:
    reach = _reachable(README, 2)
    found = [p for p in reach if slug(heading) in anchors(p) and needle in p.read_text()]
    assert found, f"no page within two clicks of README.md has a section '{heading}' ({what})"


def test_the_generated_reference_pages_are_what_the_code_declares(tmp_path: Path) -> None:
    """Regenerates the pages from the nodes and the tools (in a process of its own: it builds the nodes) and
    compares them with docs/reference; the failure shows the difference and how to regenerate."""
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="OFF")
    got = subprocess.run([sys.executable, "-m", "rdja_control.tools.reference", "--docs", str(tmp_path),
                          "--source", str(DOCS / "reference")],
                         capture_output=True, text=True, env=env, timeout=300, check=False)
    assert got.returncode == 0, got.stderr[-4000:]
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(PAGES)
    problems = [line for name in PAGES for line in check_page(DOCS / "reference" / name, (tmp_path / name).read_text())]
    assert not problems, "\n".join(problems)


def test_a_stale_page_is_reported_with_its_difference_and_how_to_regenerate(tmp_path: Path) -> None:
    current = (DOCS / "reference" / "parameters.md").read_text()
    line = next(row for row in current.splitlines() if row.startswith("| `Kd` |"))
    assert "| double | 50 | [50, 500] | live |" in line       # Kd_min of nagai2011, its range, live
    stale = tmp_path / "parameters.md"
    stale.write_text(current.replace(line, line.replace("| 50 | [50, 500] |", "| 60 | [50, 500] |")))
    problems = check_page(stale, current)
    assert problems[0] == (f"{stale} is not what the code declares (make docs, or python -m "
                           "rdja_control.tools.reference, rewrites it):")
    assert "-" + line.replace("| 50 | [50, 500] |", "| 60 | [50, 500] |") in problems and "+" + line in problems
    assert check_page(DOCS / "reference" / "parameters.md", current) == []
    assert check_page(tmp_path / "missing.md", current)[0].startswith(f"{tmp_path / 'missing.md'} is not")


_PAGE = """# Diagnostics

<!-- generated: driver-statuses (make docs) -->
| status | keys, in the order the driver publishes them |
|---|---|
| `can_motor_driver: bus` | `interface`, `bus_state` |
| `can_motor_driver: cycle` | `cycles` |
<!-- end of the generated block -->

### `can_motor_driver: bus`

| `interface` | the python-can interface |

### `can_motor_driver: cycle`

`cycles`: SYNCs sent.
"""


def test_a_generated_block_is_filled_in_place_and_the_rest_of_the_page_kept() -> None:
    filled = fill_blocks(_PAGE, {"driver-statuses": "| new | table |\n"})
    head, _, tail = _PAGE.partition("<!-- generated: driver-statuses (make docs) -->\n")
    assert filled == (head + "<!-- generated: driver-statuses (make docs) -->\n\n| new | table |\n\n"
                      + tail[tail.index("<!-- end of the generated block -->"):])
    assert fill_blocks(filled, {"driver-statuses": "| new | table |"}) == filled       # idempotent
    with pytest.raises(ValueError, match="expected \\['driver-statuses', 'hold-keys'\\]"):
        fill_blocks(_PAGE, {"driver-statuses": "", "hold-keys": ""})


def test_a_key_the_driver_publishes_that_its_section_does_not_name_is_reported() -> None:
    assert undescribed_keys(_PAGE) == ["diagnostics.md: `can_motor_driver: bus` has the key `bus_state`, which its "
                                       "section does not describe"]
    unheaded = _PAGE.replace("### `can_motor_driver: cycle`", "### the cycle")
    assert "diagnostics.md: the driver publishes `can_motor_driver: cycle`, which no section is headed by" in \
        undescribed_keys(unheaded)


def test_the_diagnostics_page_describes_every_key_the_driver_publishes() -> None:
    text = (DOCS / "reference" / "diagnostics.md").read_text()
    assert "| `can_motor_driver: safety` | `fault`, `halted`, `holding`, `stop_reaction`, `node`," in text
    assert undescribed_keys(text) == []
