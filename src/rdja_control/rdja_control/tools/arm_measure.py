"""``rdja-arm measure``: the 1m2b paper's claims measured on the simulated arms through the node graph.

    rdja-arm measure                                  both structures, 12 poses, 16 directions (long)
    rdja-arm measure --structure 4m --poses 30 150    one structure, two poses
    rdja-arm measure --json > out.json                the report as JSON on stdout (progress on stderr)
    rdja-arm measure --from out/measure/measure.json  the text, Table II and the figures of a measurement

For each structure (1m2b: ``--mechanism arm``; 4m: ``--mechanism arm4m``) the composed graph runs in lockstep
(uncapped: the plant advances as fast as the graph answers), the arm's controller with ``damping_time``
(the measurement's damping through the equilibrium, :mod:`rdja_control.arm.setpoint_step`), and one process
(:class:`~rdja_control.tools.arm_rig.GraphRig`) measures it pose after pose
(:mod:`rdja_control.arm.measure.session`): the Cartesian stiffness at both levels from ±F pushes, the
maximum force in ``--directions`` directions and |FSmin|, each beside the analysis. The report (JSON: per
structure, per pose and level) ends with Table II from the measurements when both structures were measured;
the figures (Fig. 2-5 from the data) go to ``--out``. A progress line with the arm's time, the real-time
factor and an ETA goes to stderr. Exit 0 when every error is within the tolerances (|FSmin| 3 %,
condition numbers and eigenvalues 5 %) and Table II agrees with the paper's, 1 when not, 2 on an error,
130 when interrupted.
"""

from __future__ import annotations

import argparse
import json
import math
import shutil
import sys
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, TextIO

from rdja_control.arm.measure.report import TOLERANCES, structure_json
from rdja_control.arm.measure.rig import ArmError
from rdja_control.arm.measure.session import DEFAULT_POSES_DEG, MeasurementPlan, measure_structure
from rdja_control.arm.measure.table2 import table2, table2_text
from rdja_control.nodes.arm_kind import ARM_1M2B, ARM_4M
from rdja_control.tools.demo_graph import DemoError, DemoNode
from rdja_control.tools.stack import Stack, StackError
from rdja_description.arm.kinematics import inverse_kinematics
from rdja_description.params import ParameterError, load_arm

__all__ = ["DEFAULT_DOMAIN_ID", "MeasureOptions", "add_arguments", "main", "run_measure", "summary_text"]

DEFAULT_DOMAIN_ID = 66
KINDS = {"1m2b": ARM_1M2B, "4m": ARM_4M}


@dataclass(frozen=True)
class MeasureOptions:
    """What ``rdja-arm measure`` does."""

    structures: tuple[str, ...] = ("1m2b", "4m")
    plan: MeasurementPlan = field(default_factory=MeasurementPlan)
    domain_id: int = DEFAULT_DOMAIN_ID
    out: Path | None = Path("out/measure")
    plots: bool = True
    echo: bool = False


class _Progress:
    """The progress line: the share of the planned arm time done, the arm's time, the real-time factor and the
    ETA (wall clock, at the rate so far)."""

    def __init__(self, stream: TextIO, total: float) -> None:
        self.stream, self.total = stream, total          # total: planned seconds of the arm's time
        self.wall0 = time.monotonic()
        self.done_before = 0.0                           # arm-time planned for the structures finished
        self.arm_before = 0.0                            # arm-time they took

    def __call__(self, text: str, arm_time: float, planned: float) -> None:
        arm = self.arm_before + arm_time
        wall = time.monotonic() - self.wall0
        rate = arm / wall if wall > 0.0 else math.nan
        done = self.done_before + min(arm_time, 0.99 * planned)
        eta = (self.total - done) / rate if rate > 0.0 else math.nan
        eta_text = "--" if not math.isfinite(eta) else time.strftime("%H:%M:%S", time.gmtime(eta))
        print(f"[{100.0 * done / self.total:5.1f} %] {text} | arm time {arm:7.1f} s in {wall:7.1f} s "
              f"({rate:.2f}x), ETA {eta_text}", file=self.stream, flush=True)

    def finished(self, planned: float, arm_time: float) -> None:
        self.done_before += planned
        self.arm_before += arm_time


def _measure_one(structure: str, opts: MeasureOptions, progress: _Progress, stream: TextIO) -> dict[str, Any]:
    """One structure on its own composed graph; its report."""
    kind = KINDS[structure]
    p = load_arm(kind.parameter_set, structure=kind.label)
    plan = opts.plan
    logs = (opts.out / "logs" / structure) if opts.out is not None else None
    if logs is not None and logs.exists():
        shutil.rmtree(logs)
    stack = Stack(kind.mechanism, sim=True, lockstep=True, domain_id=opts.domain_id, log_dir=logs,
                  params={kind.controller: {"damping_time": plan.damping_time}},
                  echo=stream if opts.echo else None)
    planned = plan.pose_time() * len(plan.poses_deg)
    try:
        stack.start()
    except StackError as exc:
        raise DemoError(str(exc)) from None
    demo: DemoNode | None = None
    try:
        from rdja_control.tools.arm_rig import GraphRig

        demo = DemoNode(opts.domain_id, name="rdja_arm_measure")
        rig = GraphRig(demo, stack, p, kind.topics, kind.controller, kind.actuators)
        rig.wait_ready()
        t0 = rig.now()
        _, xy = rig.positions(t0 - 0.2, t0)
        start = inverse_kinematics(p, xy.mean(axis=0))
        def partial(so_far: Any) -> None:           # what was measured so far, should the run stop
            if opts.out is not None:
                opts.out.mkdir(parents=True, exist_ok=True)
                (opts.out / f"partial_{structure}.json").write_text(json.dumps(structure_json(so_far), indent=1))

        m = measure_structure(rig, p, kind.label, plan, start=start, on_pose=partial,
                              progress=lambda share, text: progress(text, rig.now() - t0, planned))
        report = structure_json(m)
        report["mechanism"] = kind.mechanism
        report["arm_time_s"] = rig.now() - t0
        report["drive_recoveries"] = list(rig.recoveries)
        progress.finished(planned, rig.now() - t0)
        return report
    finally:
        if demo is not None:
            demo.close()
        stack.stop()


def run_measure(opts: MeasureOptions, stream: TextIO = sys.stderr) -> dict[str, Any]:
    """Measure every structure of ``opts`` (see the module); the report."""
    plan = opts.plan
    total = plan.pose_time() * len(plan.poses_deg) * len(opts.structures)
    progress = _Progress(stream, total)
    print(f"rdja-arm measure: {', '.join(opts.structures)} at theta2 = {', '.join(f'{d:g}' for d in plan.poses_deg)} "
          f"deg, {plan.directions} force directions; about {total:.0f} s of the arm's time", file=stream, flush=True)
    wall0 = time.monotonic()
    reports = {s: _measure_one(s, opts, progress, stream) for s in opts.structures}
    doc: dict[str, Any] = {"structures": reports, "plan": _plan_json(plan),
                           "wall_time_s": time.monotonic() - wall0, "tolerances": dict(TOLERANCES)}
    if {"1m2b", "4m"} <= set(reports):
        doc["table2"] = table2(reports["1m2b"], reports["4m"])
    return doc


def _plan_json(plan: MeasurementPlan) -> dict[str, Any]:
    out = asdict(plan)
    out["poses_deg"] = list(plan.poses_deg)
    return out


def passed(doc: dict[str, Any]) -> bool:
    """Every structure within the tolerances, and Table II (when there) as the paper's."""
    ok = all(all(r["summary"]["passed"].values()) for r in doc["structures"].values())
    return ok and doc.get("table2", {}).get("agrees", True)


def summary_text(doc: dict[str, Any]) -> str:
    """The measured values beside the analysis with their errors, per structure; Table II."""
    out: list[str] = []
    for s, rep in doc["structures"].items():
        levels = rep["levels"]
        out.append(f"{s} ({rep['parameter_set']}): measured / analysis / error; stiffness levels "
                   f"{levels['min']:g} and {levels['max']:g} N (the paper's maximum {rep['paper_levels']['max']:g} N "
                   "leaves no motor torque for a push)")
        head = (f"{'theta2':>6}  {'|FSmin| N':>22}  {'lambda_min @min N/m':>26}  {'lambda_max @min N/m':>28}  "
                f"{'cn @min':>22}  {'lambda_min @max':>26}  {'lambda_max @max':>28}  {'cn @max':>22}")
        out.append(head)
        for e in rep["poses"]:
            f = e.get("force", {}).get("fsmin", {})
            cells = [f"{e['theta2_deg']:6.1f}",
                     f"{f.get('measured', math.nan):7.3f} {f.get('analysis', math.nan):7.3f} "
                     f"{100 * f.get('error', math.nan):+6.2f}%"]
            for level in ("min", "max"):
                st = e["stiffness"].get(level)
                if st is None:
                    cells += ["-", "-", "-"]
                    continue
                m, a, err = st["measured"], st["analysis"], st["error"]
                for j, w in ((0, 9), (1, 10)):
                    cells.append(f"{m['eigenvalues'][j]:{w}.4g} {a['eigenvalues'][j]:{w}.4g} "
                                 f"{100 * err['eigenvalues'][j]:+6.2f}%")
                cells.append(f"{m['condition_number']:7.4g} {a['condition_number']:7.4g} "
                             f"{100 * err['condition_number']:+6.2f}%")
            out.append("  ".join(cells))
        worst, tol = rep["summary"]["worst_error"], rep["summary"]["tolerance"]
        worst_text = ", ".join(f"{k} {100 * v:.2f} % (tolerance {100 * tol[k]:g} %)" for k, v in worst.items())
        out.append(f"worst: {worst_text}; arm time {rep.get('arm_time_s', math.nan):.0f} s")
        out.append("")
    if "table2" in doc:
        out.append("Table II from the measurements (4m | 1m2b), beside the paper's:")
        out.append(table2_text(doc["table2"]))
    return "\n".join(out)


def _pct(x: float | None) -> str:
    return "-" if x is None or not math.isfinite(x) else f"{100.0 * x:+.2f} %"


def markdown_page(doc: dict[str, Any], when: str) -> str:
    """A dated page of the measurement (docs/measurements): per structure and pose |FSmin|, the stiffness
    eigenvalues and condition numbers at both levels, measured beside the analysis with the error; Table II."""
    out = [f"# {when}: the 1m2b paper's claims measured (`rdja-arm measure`)", "",
           f"Both arms simulated, through the composed node graph in lockstep (uncapped): "
           f"{doc['wall_time_s'] / 60.0:.0f} min of wall clock for "
           f"{sum(r.get('arm_time_s', 0.0) for r in doc['structures'].values()):.0f} s of the arms' time. "
           f"Tolerances: |FSmin| {100 * doc['tolerances']['fsmin']:g} %, condition numbers and eigenvalues "
           f"{100 * doc['tolerances']['eigenvalues']:g} %. How it measures: "
           "[the 4m arm](../usage/arm4m.md#rdja-arm-measure).", ""]
    for s, rep in doc["structures"].items():
        lv = rep["levels"]
        worst = rep["summary"]["worst_error"]
        out += [f"## {s} ({rep['parameter_set']})", "",
                f"Levels {lv['min']:g} N and {lv['max']:g} N. Worst errors: |FSmin| {_pct(worst['fsmin'])}, "
                f"condition number {_pct(worst['condition_number'])}, eigenvalue {_pct(worst['eigenvalues'])}.",
                "",
                r"| θ2 (deg) | \|FSmin\| measured / analysis (N) | error | level | λ_min measured / analysis (N/m) | "
                "error | λ_max measured / analysis (N/m) | error | cn measured / analysis | error |",
                "|---|---|---|---|---|---|---|---|---|---|"]
        for e in rep["poses"]:
            f = e.get("force", {}).get("fsmin", {})
            first = True
            for level in ("min", "max"):
                st = e["stiffness"].get(level)
                fs = f"{f.get('measured', math.nan):.3f} / {f.get('analysis', math.nan):.3f}"
                head = f"| {e['theta2_deg']:g} | {fs} | {_pct(f.get('error'))} " if first else "| | | "
                first = False
                if st is None:
                    out.append(head + f"| {level} | - | - | - | - | - | - |")
                    continue
                m, a, err = st["measured"], st["analysis"], st["error"]
                out.append(head + f"| {st['f_cc']:g} N | {m['eigenvalues'][0]:.4g} / {a['eigenvalues'][0]:.4g} | "
                           f"{_pct(err['eigenvalues'][0])} | {m['eigenvalues'][1]:.4g} / {a['eigenvalues'][1]:.4g} | "
                           f"{_pct(err['eigenvalues'][1])} | {m['condition_number']:.4g} / {a['condition_number']:.4g} "
                           f"| {_pct(err['condition_number'])} |")
            if e.get("error"):
                out.append(f"| | stopped short: {e['error']} | | | | | | | | |")
        out.append("")
    if "table2" in doc:
        out += ["## Table II from the measurements", "",
                "| row | 4m | 1m2b | paper 4m | paper 1m2b | wins | agrees |", "|---|---|---|---|---|---|---|"]
        out += [f"| {r['row']} | {r['4m']} | {r['1m2b']} | {r['paper_4m']} | {r['paper_1m2b']} | {r['wins']} | "
                f"{'yes' if r['agrees'] else 'NO'} |" for r in doc["table2"]["rows"]]
        out.append("")
    return "\n".join(out)


def add_arguments(ap: argparse.ArgumentParser) -> None:
    """The options of ``rdja-arm measure``."""
    ap.add_argument("--structure", nargs="+", choices=tuple(KINDS), default=list(KINDS),
                    help="the structures to measure (default both: Table II needs both)")
    ap.add_argument("--poses", nargs="+", type=float, metavar="THETA2_DEG", default=list(DEFAULT_POSES_DEG),
                    help="theta2 of the poses, deg, at theta1 = 0 (default: 12 poses over 10…160 deg, 30 and 150 "
                         "among them)")
    ap.add_argument("--directions", type=int, default=16, help="force directions at each pose (default 16)")
    ap.add_argument("--quick", action="store_true",
                    help="pushes and ramps several times faster: the report's shape in a minute, not its figures")
    ap.add_argument("--json", action="store_true", help="print the report as JSON on stdout")
    ap.add_argument("--out", type=Path, default=Path("out/measure"),
                    help="directory of measure.json, the figures and the graphs' logs (default out/measure)")
    ap.add_argument("--no-plots", action="store_true", help="no figures")
    ap.add_argument("--from", dest="from_json", type=Path, metavar="JSON",
                    help="no measurement: the text, Table II and the figures of an earlier measure.json")
    ap.add_argument("--markdown", type=Path, metavar="PAGE",
                    help="also write the tables as a dated Markdown page (docs/measurements)")
    ap.add_argument("--domain-id", type=int, default=DEFAULT_DOMAIN_ID,
                    help=f"ROS_DOMAIN_ID of the graphs (default {DEFAULT_DOMAIN_ID})")
    ap.add_argument("--echo", action="store_true", help="print the nodes' output as it comes")


def main(args: argparse.Namespace, out: TextIO = sys.stdout, err: TextIO = sys.stderr) -> int:
    """``rdja-arm measure`` with parsed ``args``; the exit status (see the module)."""
    try:
        if args.from_json is not None:
            doc = json.loads(args.from_json.read_text())
        else:
            plan = (MeasurementPlan.quick(tuple(args.poses), args.directions) if args.quick else
                    MeasurementPlan(poses_deg=tuple(args.poses), directions=args.directions))
            opts = MeasureOptions(structures=tuple(dict.fromkeys(args.structure)), plan=plan,
                                  domain_id=args.domain_id, out=args.out, plots=not args.no_plots, echo=args.echo)
            doc = run_measure(opts, err)
            args.out.mkdir(parents=True, exist_ok=True)
            (args.out / "measure.json").write_text(json.dumps(doc, indent=1))
        if args.markdown is not None:
            args.markdown.parent.mkdir(parents=True, exist_ok=True)
            args.markdown.write_text(markdown_page(doc, time.strftime("%Y-%m-%d")))
        figures: list[str] = []
        if not args.no_plots and args.out is not None:
            from rdja_control.tools.arm_measure_plots import write_measured_figures

            figures = [str(f) for f in write_measured_figures(doc["structures"], load_arm("salvucci2013"), args.out)]
    except (DemoError, ArmError, ParameterError, ValueError, OSError, KeyError) as exc:
        print(f"rdja-arm measure: error: {exc}", file=err)
        return 2
    except KeyboardInterrupt:
        print("rdja-arm measure: interrupted; the graph was stopped (partial_<structure>.json in --out has the poses "
              "measured)", file=err)
        return 130
    if args.json:
        json.dump(doc, out)
        out.write("\n")
    else:
        print(summary_text(doc), file=out)
        if figures:
            print("figures: " + ", ".join(figures), file=out)
    return 0 if passed(doc) else 1


def _parser() -> argparse.ArgumentParser:
    """The ``rdja-arm measure`` parser (also the reference pages')."""
    ap = argparse.ArgumentParser(prog="rdja-arm measure", description="The 1m2b paper's claims measured on the "
                                 "simulated 1m2b and 4m arms through the node graph in lockstep.")
    add_arguments(ap)
    return ap


def run(argv: Sequence[str]) -> int:
    """``rdja-arm measure ARGS``."""
    return main(_parser().parse_args(list(argv)))
