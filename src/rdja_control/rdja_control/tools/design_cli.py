"""rdja-design: inertia, stiffness, bandwidth and the eq. 43 sweep of an RDJ-DA design, and the design search.

    rdja-design                          the nagai2011 design: tables and the paper check
    rdja-design --no-springs             the same joint without the springs in actuator 2
    rdja-design --alpha 0.8 --n2 12      another design (springs resized for K2 = 2 Kd_max)
    rdja-design --search                 the feasible (alpha, N1, N2) with the highest w_n
    rdja-design --json                   machine-readable figures (see the interface contract)
    rdja-design --plots out/design       PNGs like the paper's Fig. 3 and 6-8

Exit status: 0 with a result (also when the design is infeasible: ``feasible`` says so), 2 on bad input.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any, Literal, NoReturn

from rdja_control.rdja.design import (
    DesignEvaluation,
    DesignGrid,
    DesignSearch,
    M1dRule,
    design_params,
    evaluate_design,
    search_designs,
)
from rdja_control.rdja.paper_check import paper_check
from rdja_control.rdja.sweep import PEAK_KEYS
from rdja_description.params import ParameterError, RdjaParams, load_rdja

__all__ = ["main"]

PROG = "rdja-design"

_PEAK_LABELS = {
    "tau_m1": ("motor 1 torque", "N m"), "tau_m2": ("motor 2 torque", "N m"),
    "speed_m1": ("motor 1 speed", "rad/s"), "speed_m2": ("motor 2 speed", "rad/s"),
    "power_1": ("motor 1 power", "W"), "power_2": ("motor 2 power", "W"),
    "q_a2": ("spring stroke |q_A2|", "rad"),
}


class UsageError(Exception):
    """A command line that cannot be run."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:
        raise UsageError(f"{message} (see {PROG} --help)")


def _parser() -> argparse.ArgumentParser:
    p = _Parser(prog=PROG, description=__doc__,
                epilog="Units are SI. Without --alpha the springs are the parameter set's; with --alpha their "
                       "rate is resized so that K2 = K_r / J2^2 = 2 Kd_max (eq. 48-49), unless --keep-springs.",
                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--params", default="nagai2011", metavar="NAME|FILE",
                   help="parameter set: a preset name or a YAML file (default: nagai2011)")
    p.add_argument("--alpha", type=float, help="velocity ratio alpha of actuator 2 (eq. 3-4), in (0, 1)")
    p.add_argument("--n1", type=float, help="reduction ratio N1 of motor 1 (>= 1)")
    p.add_argument("--n2", type=float, help="reduction ratio N2 of motor 2 (>= 1)")
    p.add_argument("--no-springs", action="store_true", help="the joint without the springs in actuator 2")
    p.add_argument("--keep-springs", action="store_true",
                   help="with --alpha, keep the parameter set's spring rate instead of resizing it")
    p.add_argument("--kd", type=float, metavar="KD",
                   help="output stiffness of the sweep, N m/rad (default: Kd_min of the parameter set)")
    p.add_argument("--m1d", choices=("tilde", "M1"), default="tilde",
                   help="desired actuator-1 inertia: M~1 of eq. 29-30 (default, as the controller) or M1 = M_A1/J1^2 "
                        "(what the paper's w_n1 figures use)")
    p.add_argument("--search", action="store_true",
                   help="search (alpha, N1, N2) for the highest w_n at Kd_max that stays feasible at --kd")
    p.add_argument("--grid", default="100,100,100", metavar="NA,NN1,NN2",
                   help="search grid: number of alpha, N1 and N2 values (default 100,100,100 = 1e6 designs)")
    p.add_argument("--json", action="store_true", help="print the figures as JSON")
    p.add_argument("--plots", type=Path, metavar="DIR", help="write PNG figures (Fig. 3, 6, 7, 8) into DIR")
    return p


def _finite(x: float | None) -> float | None:
    return x if x is not None and math.isfinite(x) else None


def _check_number(name: str, value: float | None) -> None:
    if value is not None and not math.isfinite(value):
        raise UsageError(f"--{name} must be a finite number, got {value}")


def _grid(text: str) -> DesignGrid:
    try:
        counts = [int(x) for x in text.split(",")]
    except ValueError:
        raise UsageError(f"--grid must be three integers NA,NN1,NN2, got {text!r}") from None
    if len(counts) != 3 or min(counts) < 1:
        raise UsageError(f"--grid must be three integers >= 1, got {text!r}")
    return DesignGrid.regular(*counts)


def _design(args: argparse.Namespace, base: RdjaParams) -> RdjaParams:
    mode: Literal["keep", "resize", "none"]
    if args.no_springs:
        mode = "none"
    elif args.alpha is not None and not args.keep_springs:
        mode = "resize"
    else:
        mode = "keep"
    if mode == "resize" and base.springs is None:
        mode = "keep"
    return design_params(base, alpha=args.alpha, N1=args.n1, N2=args.n2, springs=mode)


def _design_dict(ev: DesignEvaluation) -> dict[str, Any]:
    p, m = ev.params, ev.model
    stages = [int(p.motor1.stages(p.N1)), int(p.motor2.stages(p.N2))]
    springs = p.springs
    return {
        "alpha": p.alpha, "beta": p.beta, "N1": p.N1, "N2": p.N2, "stages": stages,
        "springs": springs is not None,
        "K_r": m.K_r if springs is not None else None,
        "spring_rate": springs.K if springs is not None else None,
        "M_A1": p.M_A1, "M_A2": p.M_A2, "M_I0": p.M_I0, "M_J0": p.M_J0,
    }


def _result_dict(ev: DesignEvaluation) -> dict[str, Any]:
    m = ev.model
    return {
        "M": m.M, "M1": m.M1, "M2": m.M2, "gamma": m.gamma,
        "K2": _finite(m.K2) if m.K_r > 0.0 else None,
        "K1d_min": ev.K1d_min,
        "wn_min": ev.wn_min, "wn_max": ev.wn_max, "wn1_min": ev.wn1_min, "wn1_max": ev.wn1_max,
        "feasible": ev.feasible,
        "peaks": ev.peaks.as_dict(),
        "limits": ev.sweep.limits.as_dict(),
        "violations": list(ev.sweep.violations),
        "kd": ev.Kd, "m1d": ev.m1d,
        "design": _design_dict(ev),
    }


def _search_dict(s: DesignSearch) -> dict[str, Any]:
    g = s.grid

    def brief(ev: DesignEvaluation | None) -> dict[str, Any] | None:
        if ev is None:
            return None
        p = ev.params
        return {"alpha": p.alpha, "N1": p.N1, "N2": p.N2, "M": ev.model.M, "wn_min": ev.wn_min,
                "wn_max": ev.wn_max, "feasible": ev.feasible,
                "utilization": ev.peaks.utilization(ev.sweep.limits)}

    return {
        "objective": "maximise wn_max = sqrt(Kd_max / M) (least output inertia M) subject to the eq. 43 sweep "
                     f"at Kd = {s.Kd:g}",
        "springs": "sized for K2 = 2 Kd_max (eq. 48-49)" if s.springs else "none",
        "grid": {"alpha": [float(g.alpha.min()), float(g.alpha.max()), int(g.alpha.size)],
                 "N1": [float(g.N1.min()), float(g.N1.max()), int(g.N1.size)],
                 "N2": [float(g.N2.min()), float(g.N2.max()), int(g.N2.size)]},
        "candidates": s.n_candidates, "feasible": s.n_feasible, "elapsed_s": s.elapsed,
        "best": brief(s.best), "paper": brief(s.reference), "improvement": s.improvement,
    }


def _stages(n: int) -> str:
    return "direct drive" if n == 0 else f"{n} gear stage{'s' if n > 1 else ''}"


def _table(ev: DesignEvaluation) -> list[str]:
    p, m = ev.params, ev.model
    st1, st2 = int(p.motor1.stages(p.N1)), int(p.motor2.stages(p.N2))
    if p.springs is not None:
        sp = p.springs
        spring = (f"{sp.count} x {sp.K / 1e3:.4g} N/mm on R_k = {sp.R_k * 1e3:.4g} mm: K_r = {m.K_r:.4g} N m/rad, "
                  f"stroke {m.stroke:.4g} rad")
    else:
        spring = "none"
    rule = "M~1 of eq. 29-30" if ev.m1d == "tilde" else "M1 = M_A1/J1^2"
    lines = [
        f"{PROG}: {p.name} ({p.source})",
        f"  design     alpha = {p.alpha:.4g}, beta = {p.beta:g}, N1 = {p.N1:.4g} ({_stages(st1)}), "
        f"N2 = {p.N2:.4g} ({_stages(st2)})",
        f"  springs    {spring}",
        f"  inertia    M_A1 = {p.M_A1:.4e}, M_A2 = {p.M_A2:.4e} kg m^2, gamma = {m.gamma:.4f}, rho = {m.rho:.4f}",
        f"             M1 = {m.M1:.4e}, M2 = {m.M2:.4e}, M~1 = {m.M1_tilde:.4e}, M_I0 = {p.M_I0:.4e} kg m^2",
        f"             M = {m.M:.4e} kg m^2 (eq. 15), {m.M_approx:.4e} (eq. 16, M_I0 neglected)",
    ]
    K2 = f"K2 = {m.K2:.5g}" if m.K_r > 0.0 else f"no springs (K1d by eq. 50 with K2 = 2 Kd_max = {2 * p.Kd_max:g})"
    lines += [
        f"  stiffness  Kd = {p.Kd_min:g} ... {p.Kd_max:g}, {K2}, K1d = {ev.K1d_min:.5g} ... {ev.K1d_max:.5g} N m/rad",
        f"  bandwidth  w_n = {ev.wn_min:.2f} ... {ev.wn_max:.2f} rad/s, w_n1 = {ev.wn1_min:.2f} ... "
        f"{ev.wn1_max:.2f} rad/s (M1d = {rule})",
        "",
    ]
    sw = ev.sweep
    g = ev.gains
    lines.append(f"eq. 43 sweep at Kd = {ev.Kd:g} N m/rad: {sw.w.size} frequencies {sw.w[0]:.3g} ... {sw.w[-1]:.4g} "
                 f"rad/s, zeta = {g.zeta:g}, zeta1 = {g.zeta1:g}, K1d = {g.K1d:.5g}")
    lines.append(f"  {'requirement':<22} {'peak':>10} {'limit':>10}  {'use':>7}")
    peaks = sw.peaks.as_dict()
    for key in PEAK_KEYS:
        label, unit = _PEAK_LABELS[key]
        limit = sw.limits.of(key)
        if not math.isfinite(limit):
            lines.append(f"  {label:<22} {peaks[key]:>10.4g} {'-':>10}  {'-':>7}  {unit}")
            continue
        flag = "  over" if peaks[key] > limit else ""
        lines.append(f"  {label:<22} {peaks[key]:>10.4g} {limit:>10.4g}  {100 * peaks[key] / limit:>6.1f}%  "
                     f"{unit}{flag}")
    lines.append(f"  feasible: {'yes' if sw.feasible else 'no'}")
    lines += [f"    {v}" for v in sw.violations]
    return lines


def _paper_table(params: RdjaParams) -> list[str]:
    rows = paper_check(params)
    if not rows:
        return []
    out = ["", "paper check (section IV-B figures against this model)",
           f"  {'figure':<36} {'paper':>10} {'computed':>11} {'error':>8}  note"]
    for r in rows:
        out.append(f"  {r.label:<36} {r.reported:>10.5g} {r.computed:>11.5g} {100 * r.rel_error:>+7.2f}%  {r.note}")
    return out


def _search_table(s: DesignSearch) -> list[str]:
    g = s.grid
    out = [
        "design search: maximise w_n at Kd_max = sqrt(Kd_max / M), i.e. the least output inertia M, keeping every",
        f"  limit of eq. 44-47 under the eq. 43 sweep at Kd = {s.Kd:g} N m/rad"
        f" ({'springs sized for K2 = 2 Kd_max' if s.springs else 'no springs'}; M1d = "
        f"{'M~1' if s.m1d == 'tilde' else 'M1'})",
        f"  grid: alpha {g.alpha.min():.3g}..{g.alpha.max():.3g} ({g.alpha.size}) x "
        f"N1 {g.N1.min():.3g}..{g.N1.max():.3g} ({g.N1.size}, geometric) x "
        f"N2 {g.N2.min():.3g}..{g.N2.max():.3g} ({g.N2.size}, geometric) = "
        f"{s.n_candidates:,} designs, {s.n_feasible:,} feasible, evaluated in {s.elapsed:.1f} s",
        f"  {'':<22} {'alpha':>7} {'N1':>7} {'N2':>7} {'M kg m^2':>11} {'w_n max':>8} {'w_n min':>8}",
    ]
    for label, ev in (("best found", s.best), ("parameter set's design", s.reference)):
        if ev is None:
            out.append(f"  {label:<22} none feasible")
            continue
        p = ev.params
        out.append(f"  {label:<22} {p.alpha:>7.4f} {p.N1:>7.4g} {p.N2:>7.4g} {ev.model.M:>11.4e} {ev.wn_max:>8.2f} "
                   f"{ev.wn_min:>8.2f}  {'feasible' if ev.feasible else 'infeasible'}")
    if s.best is not None:
        b, r = s.best, s.reference
        use = b.peaks.utilization(b.sweep.limits)
        binding = ", ".join(f"{_PEAK_LABELS[k][0]} {100 * v:.0f}%" for k, v in
                            sorted(use.items(), key=lambda kv: -kv[1])[:2])
        out.append(f"  best vs the parameter set's design: w_n {100 * s.improvement:+.1f}%, "
                   f"M {100 * (b.model.M / r.model.M - 1.0):+.1f}%; binding limits: {binding}")
    out.append("")
    return out


def _run(args: argparse.Namespace) -> int:
    for name in ("alpha", "n1", "n2", "kd"):
        _check_number(name, getattr(args, name))
    if args.keep_springs and args.no_springs:
        raise UsageError("--keep-springs and --no-springs contradict each other")
    grid = _grid(args.grid)
    base = load_rdja(args.params)
    m1d: M1dRule = "M1" if args.m1d == "M1" else "tilde"
    search = None
    if args.search:
        if not args.json:
            print(f"searching {grid.size:,} designs ...", file=sys.stderr, flush=True)
        start = _design(args, base)
        search = search_designs(start, grid, Kd=args.kd, springs=not args.no_springs and base.springs is not None,
                                m1d=m1d)
        ev = search.best if search.best is not None else search.reference
    else:
        ev = evaluate_design(_design(args, base), Kd=args.kd, m1d=m1d)
    plots: list[Path] = []
    if args.plots is not None:
        from rdja_control.tools.design_plots import write_figures

        bare = ev if ev.params.springs is None else evaluate_design(
            design_params(ev.params, springs="none"), Kd=ev.Kd, m1d=m1d)
        plots = write_figures(args.plots, ev, bare, search)
    if args.json:
        doc = _result_dict(ev)
        doc["params"] = base.name
        if search is not None:
            doc["search"] = _search_dict(search)
        if plots:
            doc["plots"] = [str(p) for p in plots]
        print(json.dumps(doc, indent=2, allow_nan=False))
        return 0
    lines: list[str] = []
    if search is not None:
        lines += _search_table(search)
    lines += _table(ev)
    overridden = any(x is not None for x in (args.alpha, args.n1, args.n2)) or args.no_springs or args.search
    if not overridden:
        lines += _paper_table(ev.params)
    for path in plots:
        lines.append(f"wrote {path}")
    print("\n".join(lines))
    return 0


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``rdja-design`` console script."""
    try:
        return _run(_parser().parse_args(argv))
    except (UsageError, ParameterError, ValueError, OSError) as exc:
        print(f"{PROG}: error: {' '.join(str(exc).split())}", file=sys.stderr)  # one line
    except KeyboardInterrupt:
        print(f"{PROG}: interrupted", file=sys.stderr)
        return 130
    return 2


if __name__ == "__main__":
    raise SystemExit(main())
