"""``rdja-calibrate``: identify the real RDJ-DA joint from a bag and write the parameter set the nodes then use.

    rdja-calibrate run --out out/cal                       # the experiment on the simulated nominal joint
    rdja-calibrate run --out out/cal --plant realistic     # ... on a simulated plant that is not the model
    rdja-calibrate fit out/cal/bag                         # the identified parameters, 95 % intervals
    rdja-calibrate fit out/cal/bag --json --write out/cal/calibrated.yaml
    python -m rdja_control.tools.demo --plant realistic --params out/cal/calibrated.yaml

``run`` (:mod:`rdja_control.tools.calibrate_run`) drives the experiment of
:mod:`rdja_control.calibration.experiment` through a running driver or a simulated stack it starts in
lockstep, and records ``OUT/bag``. ``fit`` (:mod:`rdja_control.calibration`) reads any bag with the drives'
``actuator_states`` (positions, efforts) and ``actuator_commands`` and, for the absolute scale, a known output
load (default ``sim/external_wrench``; without one ``--reference spring`` or ``gains``), identifies the spring
stiffness, the inertias, the torque gains and the friction of each motor and of the output, each with its
95 % interval and the fit's residual, and ``--write FILE`` writes the calibrated parameter set (and its bench
URDF beside it) with the provenance of every value in comments.

Exit status: 0 done; 2 a bag, an option or an excitation that does not allow it (one line on stderr: which
topic is missing, which parameter the excitation does not determine and why); 130 interrupted. ``run``: 2
also when the experiment was aborted or a node died.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from collections.abc import Sequence
from pathlib import Path

import rdja_control.calibration  # noqa: F401  (first: one OpenBLAS thread, before numpy is loaded)

__all__ = ["main"]

PROG = "rdja-calibrate"
#: ROS_DOMAIN_ID of ``run`` unless --domain-id says otherwise (the demo's is 64; the tests use 120..199).
DEFAULT_DOMAIN_ID = 65


def _parser() -> argparse.ArgumentParser:
    from rdja_control.calibration.fit import REFERENCES

    ap = argparse.ArgumentParser(
        prog=PROG, description="Identify the RDJ-DA joint from a bag (spring stiffness, inertias, torque gains, "
        "friction, each with a 95 %% interval) and write the parameter set the estimator and the controller "
        "then use: 'run' records the experiment, 'fit' identifies.")
    sub = ap.add_subparsers(dest="command", required=True)
    run = sub.add_parser("run", help="drive the calibration experiment and record it into OUT/bag",
                         description="Drive the calibration experiment (phases of motor excitation and known "
                         "output loads; the controller off) through a running driver, or through the simulated "
                         "stack this tool starts in lockstep when no driver runs (it looks 2 s for a publisher of "
                         "/rdja/actuator_states), and record OUT/bag.")
    run.add_argument("--out", type=Path, required=True, help="output directory (OUT/bag, OUT/run.json, OUT/logs)")
    where = run.add_mutually_exclusive_group()
    where.add_argument("--sim", action="store_true", help="start the simulated stack in lockstep (do not look)")
    where.add_argument("--running", action="store_true",
                       help="run through the driver that runs (its own process; no controller publishing)")
    run.add_argument("--plant", metavar="FILE",
                     help="the simulated joint's own mechanism file (a preset such as realistic, or a YAML path); "
                          "default: the nominal parameter set itself")
    run.add_argument("--params", default="nagai2011", metavar="SET",
                     help="nominal parameter set (preset or YAML): the experiment's feed-forward and safe range "
                          "(default nagai2011)")
    run.add_argument("--scale", type=float, default=1.0,
                     help="length of the experiment relative to the full one (about a minute of the joint's time; "
                          "0.4: a short one), default 1")
    run.add_argument("--domain-id", type=int, default=DEFAULT_DOMAIN_ID,
                     help=f"ROS_DOMAIN_ID (default {DEFAULT_DOMAIN_ID})")
    run.add_argument("--echo", action="store_true", help="print the nodes' output as it comes")
    fit = sub.add_parser("fit", help="identify the joint from a bag",
                         description="Identify the joint from a bag with /rdja/actuator_states (positions, "
                         "efforts) and /rdja/actuator_commands, and a known output load for the scale (default "
                         "/rdja/sim/external_wrench; the ground truth is never read).")
    fit.add_argument("bag", type=Path, help="rosbag2 bag directory or bare .mcap file")
    fit.add_argument("--json", action="store_true", help="print the result as JSON")
    fit.add_argument("--write", type=Path, metavar="FILE",
                     help="write the calibrated parameter set FILE (.yaml) and FILE's stem + _bench.urdf beside it")
    fit.add_argument("--params", default="nagai2011", metavar="SET",
                     help="nominal parameter set (preset or YAML): gear ratios, pulleys, spring geometry and the "
                          "values not identified (default nagai2011)")
    fit.add_argument("--reference", choices=REFERENCES, default="auto",
                     help="what fixes the scale: the known load (auto, when the bag has one), the spring's K_r, or "
                          "the torque gains g1 = g2 (taken as known)")
    fit.add_argument("--reference-value", type=float, metavar="VALUE",
                     help="the reference's value (K_r in N m/rad, or the gains); default the nominal set's, or 1")
    fit.add_argument("--load-topic", metavar="TOPIC",
                     help="WrenchStamped topic of the known output load (torque.z, N m; default "
                          "<ns>/rdja/sim/external_wrench)")
    fit.add_argument("--namespace", default="/", help="namespace of the joint's topics (default /)")
    fit.add_argument("--compare", metavar="PLANT",
                     help="simulation only: compare the result with the plant file the bag was recorded on (a "
                          "preset such as realistic, or a YAML path): plant, nominal, identified, error per "
                          "parameter (never used by the fit)")
    fit.add_argument("--no-check", action="store_true",
                     help="report poorly determined parameters instead of refusing (never with --write)")
    return ap


def _fit(args: argparse.Namespace) -> int:
    from rdja_control.calibration.data import read_calibration_bag
    from rdja_control.calibration.fit import FitOptions, fit_record
    from rdja_control.calibration.identified import Identification
    from rdja_control.calibration.mechanism_file import write_mechanism_file
    from rdja_description.params import load_rdja
    from rdja_description.rdja.model import RdjaModel

    if args.write is not None and args.no_check:
        raise ValueError("--write needs every parameter determined: drop --no-check")
    model = RdjaModel.from_params(load_rdja(args.params))
    data = read_calibration_bag(args.bag, args.namespace, args.load_topic)
    result = fit_record(data, model, FitOptions(reference=args.reference, reference_value=args.reference_value,
                                                check=not args.no_check))
    ident = Identification(result, model, str(args.bag))
    doc = ident.to_dict()
    doc["nominal"] = model.params.name
    written: dict[str, str] = {}
    if args.write is not None:
        yaml_path, urdf = write_mechanism_file(ident, args.write)
        doc["written"] = written = {"parameter_set": str(yaml_path), "urdf": str(urdf)}
    comparison = None
    if args.compare is not None:
        from rdja_control.calibration.compare import compare
        from rdja_description.rdja.plant_file import load_plant

        comparison = compare(ident, load_plant(args.compare))
        doc["comparison"] = {"plant": args.compare, "parameters": {c.name: c.to_dict() for c in comparison},
                             "met": all(c.met for c in comparison)}
    if args.json:
        print(json.dumps(doc, indent=2, allow_nan=True))
    else:
        print(f"{args.bag}: {data.duration:.1f} s, {len(data.t)} samples every {data.period * 1e3:.3g} ms; nominal "
              f"{model.params.name}")
        print(ident.table())
        for name, why in result.problems.items():
            print(f"poorly determined: {name}: {why}")
        if comparison is not None:
            from rdja_control.calibration.compare import comparison_table

            print(comparison_table(comparison, args.compare))
        if args.write is not None:
            print(f"written  {written['parameter_set']} (and {written['urdf']})")
    return 0


def _run(args: argparse.Namespace) -> int:
    from rdja_control.tools.calibrate_run import RunOptions, run_experiment

    if not 0 <= args.domain_id <= 232:
        raise ValueError(f"--domain-id must be in 0..232, got {args.domain_id}")
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    where = "sim" if args.sim else "running" if args.running else "auto"
    run_experiment(RunOptions(out=args.out, domain_id=args.domain_id, where=where, plant=args.plant,
                              parameter_set=args.params, scale=args.scale, echo=args.echo), sys.stdout)
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; the exit status (module docstring)."""
    args = _parser().parse_args(argv)
    from rdja_control.calibration.data import DataError
    from rdja_control.calibration.fit import ExcitationError
    from rdja_control.calibration.mechanism_file import MechanismFileError
    from rdja_description.params import ParameterError

    errors: tuple[type[BaseException], ...] = (DataError, ExcitationError, MechanismFileError, ParameterError,
                                               ValueError, OSError)
    if args.command == "run":
        from rdja_control.tools.demo_graph import DemoError
        from rdja_control.tools.stack import StackError

        errors = (*errors, DemoError, StackError)
    try:
        return _run(args) if args.command == "run" else _fit(args)
    except errors as exc:
        print(f"{PROG} {args.command}: error: {exc}", file=sys.stderr, flush=True)
        return 2
    except KeyboardInterrupt:
        print(f"{PROG}: interrupted", file=sys.stderr, flush=True)
        return 130


if __name__ == "__main__":
    raise SystemExit(main())
