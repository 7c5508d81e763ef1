"""Table II of [1m2b] from the measurements of both structures, beside the paper's.

Each row from what was measured (the reports of :mod:`rdja_control.arm.measure.report`):

* actuators: the motors each structure drove;
* independent position-stiffness control of every joint: possible when the motors are at least two per
  joint (two joint angles and two joint stiffnesses to set: 4m's 4, 1m2b's 3 are not);
* of the end effector: the equilibrium kept (the rest position moved less than ``shift_tolerance``) when the
  co-contraction went from the low to the high level while the measured stiffness grew (its trace: the
  1m2b's smaller eigenvalue at theta2 = 90 deg is its SEA's, the same at both levels);
* maximum force isotropy: the measured |FSmin| of 1m2b at least that of 4m (within the 3 % tolerance of
  the measurement) at every pose: "higher" for 1m2b, "lower" for 4m;
* minimum and maximum end-effector stiffness isotropy: where each structure's measured condition number is
  the lower, stretched (theta2 below the crossing) or bent; the crossing interpolated in log(cn).

``wins`` names the structure that is better on the row (fewer actuators; possible; higher isotropy; for
the stiffness rows there is none: each wins where it is more isotropic).
"""

from __future__ import annotations

import math
from typing import Any

__all__ = ["PAPER_TABLE2", "table2", "table2_text"]

#: Table II as printed (4m, 1m2b); the blank of the 1m2b's end-effector row reads "possible" (section V).
PAPER_TABLE2: tuple[tuple[str, str, str], ...] = (
    ("Number of actuators", "4", "3"),
    ("Independent position-stiffness control of every joint", "possible", "not possible"),
    ("Independent position-stiffness control of end effector", "possible", "possible"),
    ("Maximum force isotropy", "lower", "higher"),
    ("Minimum end effector stiffness isotropy", "higher when arm bended", "higher when arm stretched"),
    ("Maximum end effector stiffness isotropy", "higher when arm bended", "higher when arm stretched"),
)


def _by_theta2(report: dict[str, Any]) -> dict[float, dict[str, Any]]:
    return {round(float(e["theta2_deg"]), 6): e for e in report["poses"]}


def _trace(entry: dict[str, Any], level: str) -> float:
    """The trace (N/m, the sum of the eigenvalues) of the measured stiffness of a pose's entry at a level: it
    grows with the co-contraction at every pose, where the smaller eigenvalue need not (the 1m2b's at
    theta2 = 90 deg is its SEA's alone, the same at both levels)."""
    return float(sum(entry["stiffness"][level]["measured"]["eigenvalues"]))


def _isotropy(r1: dict[str, Any], r4: dict[str, Any], level: str) -> tuple[str, str, dict[str, Any]]:
    """(4m cell, 1m2b cell, details) of a stiffness-isotropy row from the measured condition numbers."""
    a, b = _by_theta2(r1), _by_theta2(r4)
    common = sorted(set(a) & set(b))
    gap = [math.log(a[d]["stiffness"][level]["measured"]["condition_number"])
           - math.log(b[d]["stiffness"][level]["measured"]["condition_number"]) for d in common
           if level in a[d]["stiffness"] and level in b[d]["stiffness"]]
    crossings = [common[i] + (common[i + 1] - common[i]) * gap[i] / (gap[i] - gap[i + 1])
                 for i in range(len(gap) - 1) if gap[i] * gap[i + 1] < 0.0]
    details = {"theta2_deg": common, "log_cn_1m2b_minus_4m": gap, "crossings_deg": crossings}
    if len(crossings) == 1 and gap and gap[0] < 0.0 < gap[-1]:
        return "higher when arm bended", "higher when arm stretched", details
    if gap and all(g < 0.0 for g in gap):
        return "lower everywhere", "higher everywhere", details
    if gap and all(g > 0.0 for g in gap):
        return "higher everywhere", "lower everywhere", details
    return "mixed", "mixed", details


def table2(r1: dict[str, Any], r4: dict[str, Any], shift_tolerance: float = 1e-3,
           fsmin_tolerance: float = 0.03) -> dict[str, Any]:
    """Table II from the reports of the 1m2b (``r1``) and the 4m (``r4``) measurement (see the module)."""
    n1, n4 = int(r1["actuators"]), int(r4["actuators"])
    rows: list[dict[str, Any]] = []

    def row(name: str, c4: str, c1: str, wins: str, how: str, **details: Any) -> None:
        paper = next(r for r in PAPER_TABLE2 if r[0] == name)
        rows.append({"row": name, "4m": c4, "1m2b": c1, "wins": wins, "paper_4m": paper[1], "paper_1m2b": paper[2],
                     "agrees": (c4, c1) == (paper[1], paper[2]), "how": how, **details})

    row("Number of actuators", str(n4), str(n1), "1m2b" if n1 < n4 else ("4m" if n4 < n1 else "neither"),
        "the motors each structure drove")
    joint = {n: "possible" if n >= 4 else "not possible" for n in (n1, n4)}
    row("Independent position-stiffness control of every joint", joint[n4], joint[n1],
        "4m" if joint[n4] == "possible" and joint[n1] != "possible" else "neither",
        "two joint angles and two joint stiffnesses need at least 4 motors")
    ee = {}
    for key, rep in (("1m2b", r1), ("4m", r4)):
        shifts = [e["equilibrium_shift_m"] for e in rep["poses"]]
        ratios = [_trace(e, "max") / _trace(e, "min") for e in rep["poses"] if {"min", "max"} <= set(e["stiffness"])]
        ok = bool(shifts) and max(shifts) <= shift_tolerance and bool(ratios) and min(ratios) > 1.0
        ee[key] = ("possible" if ok else "not possible", max(shifts) if shifts else math.nan,
                   min(ratios) if ratios else math.nan)
    row("Independent position-stiffness control of end effector", ee["4m"][0], ee["1m2b"][0],
        "neither" if ee["4m"][0] == ee["1m2b"][0] else ("4m" if ee["4m"][0] == "possible" else "1m2b"),
        f"rest position kept within {shift_tolerance * 1e3:g} mm while the co-contraction raised the stiffness",
        largest_shift_m={"1m2b": ee["1m2b"][1], "4m": ee["4m"][1]},
        smallest_stiffening={"1m2b": ee["1m2b"][2], "4m": ee["4m"][2]})
    a, b = _by_theta2(r1), _by_theta2(r4)
    common = sorted(set(a) & set(b))
    f1 = [a[d].get("force", {}).get("fsmin", {}).get("measured") for d in common]
    f4 = [b[d].get("force", {}).get("fsmin", {}).get("measured") for d in common]
    pairs = [(x, y) for x, y in zip(f1, f4, strict=True) if x is not None and y is not None]
    higher = bool(pairs) and all(x >= y * (1.0 - fsmin_tolerance) for x, y in pairs)
    lower = bool(pairs) and all(y >= x * (1.0 - fsmin_tolerance) for x, y in pairs)
    cells = ("lower", "higher") if higher and not lower else (("higher", "lower") if lower and not higher
                                                             else ("equal", "equal"))
    row("Maximum force isotropy", cells[0], cells[1], "1m2b" if cells[1] == "higher" else
        ("4m" if cells[0] == "higher" else "neither"),
        f"|FSmin| of 1m2b >= 4m's (within {fsmin_tolerance * 100:g} %) at every pose",
        theta2_deg=common, fsmin_1m2b=f1, fsmin_4m=f4,
        ratio_min=min(x / y for x, y in pairs) if pairs else math.nan)
    for level, name in (("min", "Minimum end effector stiffness isotropy"),
                        ("max", "Maximum end effector stiffness isotropy")):
        c4, c1, details = _isotropy(r1, r4, level)
        row(name, c4, c1, "each where it is more isotropic" if "when" in c1 else "neither",
            "the lower measured condition number (eq. 30), stretched or bent", **details)
    return {"rows": rows, "agrees": all(r["agrees"] for r in rows)}


def table2_text(t: dict[str, Any]) -> str:
    """Table II as text: each row measured (4m | 1m2b), the paper's, and whether they agree."""
    head = ("row", "4m", "1m2b", "paper 4m", "paper 1m2b", "wins", "agrees")
    lines = [[r["row"], r["4m"], r["1m2b"], r["paper_4m"], r["paper_1m2b"], r["wins"], "yes" if r["agrees"] else "NO"]
             for r in t["rows"]]
    widths = [max(len(h), *(len(x[i]) for x in lines)) for i, h in enumerate(head)]
    fmt = "  ".join(f"{{:<{w}}}" for w in widths)
    out = [fmt.format(*head), fmt.format(*("-" * w for w in widths)), *(fmt.format(*x) for x in lines)]
    out.append(f"Table II from the measurements {'agrees' if t['agrees'] else 'DOES NOT agree'} with the paper's "
               "row by row")
    return "\n".join(s.rstrip() for s in out)
