"""``make demo``: the simulated joint through the whole node graph, a sweep, a bag and its validation report.

    python -m rdja_control.tools.demo --out out/demo                     # RDJ-DA, default sweep (29 s of it)
    python -m rdja_control.tools.demo --out out/demo --full              # all 53 eq. 43 frequencies (25 min of it)
    python -m rdja_control.tools.demo --out out/demo --kd 200            # Kd set live before the sweep
    python -m rdja_control.tools.demo --out out/demo --plant realistic   # a simulated joint that is not the model
    python -m rdja_control.tools.demo --out out/demo --mechanism arm     # 1m2b arm: equilibrium, stiffness

RDJ-DA (:mod:`rdja_control.tools.demo_rdja`): the design analysis, then ``can_motor_driver`` with simulated
drives and plant, ``spring_deflection_estimator`` and ``impedance_controller`` (composed in one process), the
eq. 43 external-torque sweep on ``rdja/sim/external_wrench``, ``rdja-bag record`` and ``rdja-validate``'s
analysis of the bag. Output in ``OUT``: ``report.json``, ``bag/`` (rosbag2, MCAP), ``plots/`` (bode.png,
limits.png, sweep.png), ``design/`` (rdja-design's figures), ``logs/`` (one file per node). A previous
run's files there are replaced.

Arm (:mod:`rdja_control.tools.demo_arm`): ``OUT/arm/report.json``, plots and the analysis figures.

Exit status 0 when the validation passes, 1 when it fails, 2 when the demo cannot run (the reason on
stderr). The nodes run on ROS_DOMAIN_ID ``--domain-id`` (default 64) with DDS on loopback
(ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST unless set).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

__all__ = ["DEFAULT_DOMAIN_ID", "main"]

PROG = "python -m rdja_control.tools.demo"
#: ROS_DOMAIN_ID of the demo's graph unless --domain-id says otherwise (the tests use 120..199).
DEFAULT_DOMAIN_ID = 64


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog=PROG, description="The rdja demo: the simulated joint through the whole node graph, the eq. 43 "
        "external-torque sweep, a rosbag2 bag and its validation report (RDJ-DA), or the 1m2b arm's "
        "equilibrium move and live stiffness change (--mechanism arm).",
        epilog="Sweep subsets (eq. 43 indices i, w_i = 2^(-(14-i)/4) rad/s, tau_E = 50 N m up to 1 rad/s, 50/w "
               "above): default i = 19, 22, .., 46 (2.38 .. 256 rad/s, 10 dwells, 29.4 s of excitation); --quick "
               "i = 31, 34, .., 46 (19 .. 256 rad/s, 6 dwells, 6.6 s); --full i = 1 .. 53 (0.105 .. 861 rad/s, "
               "1519 s). Each dwell: 1 period to settle, 3 measured, at least 1 s. In lockstep the wall-clock time "
               "is the excitation time divided by the real-time factor the demo prints: about 0.5 on a two-core "
               "host (default: about 1 min of sweep; --full: about 50 min).")
    ap.add_argument("--out", type=Path, default=Path("out/demo"), help="output directory (default out/demo)")
    ap.add_argument("--mechanism", choices=("rdja", "arm"), default="rdja",
                    help="rdja: RDJ-DA joint, sweep and validation (default); arm: the 1m2b arm")
    size = ap.add_mutually_exclusive_group()
    size.add_argument("--full", action="store_true", help="all 53 frequencies of eq. 43 (25 min of excitation)")
    size.add_argument("--quick", action="store_true", help="6 frequencies around the natural frequency (a test)")
    ap.add_argument("--min-dwell", type=float, default=None, metavar="SECONDS",
                    help="shortest dwell, s (default 1; each dwell lasts at least its 4 periods: --quick drives "
                         "6.6 s of excitation at 1, 4.3 s at 0.5)")
    ap.add_argument("--kd", type=float, metavar="N_M_PER_RAD",
                    help="desired stiffness, set through the parameter service before the sweep (default: the "
                         "controller's, Kd_min = 50 for nagai2011)")
    ap.add_argument("--domain-id", type=int, default=DEFAULT_DOMAIN_ID,
                    help=f"ROS_DOMAIN_ID of the demo's graph (default {DEFAULT_DOMAIN_ID})")
    ap.add_argument("--realtime", action="store_true",
                    help="run the simulated joint against the wall clock instead of in lockstep (needs a host "
                         "that keeps the 1 kHz loop: about two free cores)")
    ap.add_argument("--rate", type=float, default=None, metavar="FACTOR",
                    help="RDJ-DA, lockstep: the largest real-time factor of the simulated joint, the driver's "
                         "lockstep_rate (default 0: no cap; a quiet two-core host runs the sweep at about 3.5x "
                         "with the recorder and the demo's own process beside the graph)")
    ap.add_argument("--plant", metavar="FILE",
                    help="RDJ-DA: the simulated joint's own mechanism file (a preset such as realistic, or a YAML "
                         "path: a parameter set plus non-ideal effects), not the nagai2011 model the estimator and "
                         "the controller use; the report says what that costs")
    ap.add_argument("--params", metavar="FILE", default="nagai2011",
                    help="RDJ-DA: the parameter set of the estimator and the controller (a preset, or a YAML path such "
                         "as the calibrated file of rdja-calibrate fit --write; default nagai2011)")
    ap.add_argument("--no-design", action="store_true", help="skip the design / arm-analysis figures")
    ap.add_argument("--echo", action="store_true", help="print the nodes' output as it comes")
    return ap


def _write_json(path: Path, doc: dict[str, Any]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(doc, indent=2, allow_nan=False) + "\n")
    tmp.replace(path)


def _run(args: argparse.Namespace) -> int:
    if not 0 <= args.domain_id <= 232:
        raise ValueError(f"--domain-id must be in 0..232, got {args.domain_id}")
    if args.rate is not None and not (math.isfinite(args.rate) and args.rate >= 0.0):
        raise ValueError(f"--rate must be finite and >= 0, got {args.rate}")
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    out: Path = args.out
    t0 = time.monotonic()
    if args.mechanism == "rdja":
        from rdja_control.tools.demo_rdja import LOCKSTEP_RATE, RdjaDemoOptions, run_rdja_demo
        from rdja_control.tools.demo_sweep import MIN_DWELL

        subset = "full" if args.full else "quick" if args.quick else "default"
        min_dwell = MIN_DWELL if args.min_dwell is None else args.min_dwell
        doc = run_rdja_demo(RdjaDemoOptions(out=out, domain_id=args.domain_id, subset=subset, Kd=args.kd,
                                            min_dwell=min_dwell,
                                            rate=LOCKSTEP_RATE if args.rate is None else args.rate,
                                            lockstep=not args.realtime, design=not args.no_design, echo=args.echo,
                                            plant=args.plant, parameter_set=args.params))
        report = out / "report.json"
    else:
        if (args.kd is not None or args.full or args.quick or args.min_dwell is not None or args.rate is not None
                or args.plant is not None or args.params != "nagai2011"):
            raise ValueError("--kd, --full, --quick, --params, --plant, --min-dwell and --rate are options of the "
                             "RDJ-DA demo, not of --mechanism arm")
        from rdja_control.tools.demo_arm import ArmDemoOptions, run_arm_demo

        doc = run_arm_demo(ArmDemoOptions(out=out / "arm", domain_id=args.domain_id, lockstep=not args.realtime,
                                          analysis=not args.no_design, echo=args.echo))
        report = out / "arm" / "report.json"
    doc["wall_time_s"] = time.monotonic() - t0
    _write_json(report, doc)
    print(f"report   {report} (the demo took {doc['wall_time_s']:.0f} s)", flush=True)
    return 0 if doc["passed"] else 1


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; the exit status (module docstring)."""
    args = _parser().parse_args(argv)
    from rdja_control.tools.demo_graph import DemoError
    from rdja_control.tools.stack import StackError
    from rdja_description.params import ParameterError
    from rdja_msgs_py.bags.reading import BagError

    try:
        return _run(args)
    except (DemoError, StackError, BagError, ParameterError, ValueError, OSError) as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr, flush=True)
        return 2
    except KeyboardInterrupt:
        print(f"{PROG}: interrupted; the nodes were stopped", file=sys.stderr, flush=True)
        return 130


if __name__ == "__main__":
    raise SystemExit(main())
