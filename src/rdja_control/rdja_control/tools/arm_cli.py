"""``rdja-arm``: the 1m2b vs 4m arm analysis of Salvucci and Koseki, with the paper's results checked.

    rdja-arm                          summary table and paper check
    rdja-arm --json                   the sweep as JSON (theta2_deg, fsmin_*, cn_*; theta2 = 1…179 deg)
    rdja-arm --plots out/arm          PNGs like Fig. 2-5 as well
    rdja-arm --params my_arm.yaml     another parameter set (preset name or YAML file)
    rdja-arm --sea-arrangement resultant   read k3 as one resultant spring instead of the preset's choice
    rdja-arm measure ...              the claims measured on the simulated arms (rdja_control.tools.arm_measure)
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path
from typing import NoReturn

import numpy as np

from rdja_control.arm.analysis import ArmSweep, PaperCheck, compare_isotropy, paper_checks, sweep_theta2
from rdja_control.arm.force import actuator_torque_limits
from rdja_description.params import ArmParams, ParameterError, load_arm

__all__ = ["main"]

PROG = "rdja-arm"
SUMMARY_THETA2_DEG = (1, 15, 30, 45, 60, 75, 90, 105, 120, 135, 150, 165, 179)


class _Parser(argparse.ArgumentParser):
    """argparse with usage errors as one line on stderr and exit status 2."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message} (see --help)\n")


def _parser() -> argparse.ArgumentParser:
    ap = _Parser(prog=PROG, description="Maximum end-effector force and stiffness isotropy of the 1m2b arm "
                 "(one mono-articular SEA + a bi-articular antagonistic pair) against the 4m arm (two "
                 "antagonistic pairs), over theta2 = 1…179 deg at theta1 = 0.")
    ap.add_argument("--params", default="salvucci2013", metavar="NAME|FILE",
                    help="arm parameter set: preset name or YAML file (default: %(default)s)")
    ap.add_argument("--sea-arrangement", choices=("pair", "resultant"), default=None,
                    help="override how the SEA's k3 is read: two k3 springs ('pair') or one resultant spring")
    ap.add_argument("--json", action="store_true", help="print the sweep as JSON on stdout")
    ap.add_argument("--plots", type=Path, default=None, metavar="DIR", help="write Fig. 2-5 as PNGs into DIR")
    return ap


def _table(headers: Sequence[str], rows: Sequence[Sequence[str]], right: Sequence[bool]) -> str:
    widths = [max(len(h), *(len(r[i]) for r in rows)) for i, h in enumerate(headers)]

    def line(cells: Sequence[str]) -> str:
        cols = (c.rjust(w) if r else c.ljust(w) for c, w, r in zip(cells, widths, right, strict=True))
        return "  ".join(cols).rstrip()

    return "\n".join([line(headers), line(["-" * w for w in widths]), *(line(r) for r in rows)])


def _summary(p: ArmParams, sweep: ArmSweep) -> str:
    lim1 = actuator_torque_limits(p, "1m2b")
    lim4 = actuator_torque_limits(p, "4m")
    out = [f"{PROG}: parameter set {p.name} ({p.source})",
           f"SEA arrangement {p.sea_arrangement}: k3_net = {p.k3_net:g} N/m (SEA joint stiffness "
           f"{p.k3_net * p.r1**2:g} N m/rad); co-contraction {p.f_cc_min:g} … {p.f_cc_max:g} N",
           f"joint-actuator torque limits at f_cc = {p.f_cc_min:g} N: 1m2b tau_alpha {lim1[0]:.4g}, "
           f"tau_beta {lim1[1]:.4g} N m; 4m tau_mu1 {lim4[0]:.4g}, tau_mu2 {lim4[1]:.4g} N m",
           "",
           f"Sweep at theta1 = {math.degrees(sweep.theta1):g} deg (|FSmin| at f_cc = {p.f_cc_min:g} N; "
           f"cn_min at {p.f_cc_min:g} N, cn_max at {p.f_cc_max:g} N):"]
    headers = ["theta2 deg", "|FSmin| 1m2b N", "|FSmin| 4m N", "cn_min 1m2b", "cn_min 4m", "cn_max 1m2b",
               "cn_max 4m"]
    rows = []
    for deg in SUMMARY_THETA2_DEG:
        hit = np.flatnonzero(np.isclose(sweep.theta2_deg, deg))
        if hit.size == 0:
            continue
        i = int(hit[0])
        rows.append([f"{deg:g}", f"{sweep.fsmin_1m2b[i]:.3f}", f"{sweep.fsmin_4m[i]:.3f}",
                     f"{sweep.cn_min_1m2b[i]:.4g}", f"{sweep.cn_min_4m[i]:.4g}",
                     f"{sweep.cn_max_1m2b[i]:.4g}", f"{sweep.cn_max_4m[i]:.4g}"])
    out.append(_table(headers, rows, [True] * len(headers)))
    out.append("")
    for level in ("min", "max"):
        cmp = compare_isotropy(p, level, theta1=sweep.theta1)
        lo, hi = cmp.range_deg
        if cmp.lower_1m2b_deg:
            spans = ", ".join(f"[{a:.2f}, {b:.2f}]" for a, b in cmp.lower_1m2b_deg)
            where = f"1m2b more isotropic (lower cn) on theta2 {spans} deg, 4m on the rest of [{lo:g}, {hi:g}]"
        else:
            where = f"4m more isotropic (lower cn) on all of theta2 [{lo:g}, {hi:g}] deg"
        out.append(f"{level}imum stiffness (f_cc = {cmp.f_cc:g} N): {where}")
    return "\n".join(out)


def _checks(checks: Sequence[PaperCheck]) -> str:
    rows = []
    for c in checks:
        verdict = "pass" if c.passed else "FAIL"
        if c.rel_error is not None:
            verdict += f" (rel. error {c.rel_error:.1e})"
        rows.append([c.quantity, c.computed, c.expected, verdict])
    passed = sum(c.passed for c in checks)
    return "\n".join(["Paper check (Salvucci and Koseki, Table I-II, Appendix A):",
                      _table(["quantity", "computed", "expected", "result"], rows, [False] * 4),
                      f"{passed} of {len(checks)} checks pass"])


def _run(args: argparse.Namespace) -> int:
    p = load_arm(args.params)
    if args.sea_arrangement is not None and args.sea_arrangement != p.sea_arrangement:
        p = replace(p, sea_arrangement=args.sea_arrangement)
    sweep = sweep_theta2(p)
    written: list[Path] = []
    if args.plots is not None:
        from rdja_control.tools.arm_plots import write_all

        written = write_all(p, sweep, args.plots)
    if args.json:
        json.dump(sweep.as_json(), sys.stdout)
        sys.stdout.write("\n")
        return 0
    print(_summary(p, sweep))
    print()
    print(_checks(paper_checks(p, sweep)))
    if written:
        print()
        print("plots: " + ", ".join(str(w) for w in written))
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``rdja-arm``; returns the exit status (2 on any error, with one line on stderr).
    ``rdja-arm measure ...``: :mod:`rdja_control.tools.arm_measure`."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv[:1] == ["measure"]:
        from rdja_control.tools.arm_measure import run

        return run(argv[1:])
    args = _parser().parse_args(argv)
    try:
        return _run(args)
    except (ParameterError, ValueError, OSError) as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    raise SystemExit(main())
