"""``rdja-validate BAG``: identify the output admittance of a recorded RDJ-DA joint and check its limits.

Prints a table (or ``--json``), writes ``bode.png`` and ``limits.png`` with ``--plots DIR``. Exit code
0 when the validation passes or the bag gives no desired values (identification only: one line says
so, ``"passed": null``), 1 when it fails (identified values beyond ``--tolerance`` of the desired ones,
or a limit exceeded), 2 when the bag or the options do not allow it (one line on stderr). BAG is a
rosbag2 directory or a bare ``.mcap`` of any writer (``rdja-bag record``, ``ros2 bag record``, others).
:mod:`rdja_control.validation.report` describes what is read and compared.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from rdja_control.validation.bagdata import Progress
from rdja_control.validation.frf import METHODS
from rdja_control.validation.report import INPUTS, ValidationError, ValidationOptions, validate_bag
from rdja_control.validation.report_text import IDENTIFICATION_ONLY
from rdja_description.params import ParameterError
from rdja_msgs_py.bags.reading import BagError

__all__ = ["main"]

PROG = "rdja-validate"


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog=PROG,
        description="Identify the output admittance q/tau_E (Kd, zeta, M, eq. 1) of an RDJ-DA joint from a bag, "
                    "compare it with the desired one and check the recorded motor torques, speeds, powers and "
                    "spring stroke against eq. 44-47. Desired values: the bag's custom_data, else a recorded "
                    "/parameter_events, else --kd/--zeta/--md (given options override recorded values); the "
                    "record is cut where they change. Exit 0: passed or identification only (no desired "
                    "values), 1: failed, 2: unusable bag or options.")
    p.add_argument("bag", type=Path, help="rosbag2 bag directory or bare .mcap file, of any writer")
    p.add_argument("--json", action="store_true", help="print the report as JSON")
    p.add_argument("--plots", type=Path, metavar="DIR", help="write bode.png and limits.png into DIR")
    p.add_argument("--namespace", help="namespace of the joint's nodes (default: the one in the bag)")
    p.add_argument("--parameter-set", help="parameter set of the joint (default: recorded, else nagai2011)")
    p.add_argument("--node", default="impedance_controller",
                   help="controller whose recorded parameters are the desired values (default impedance_controller)")
    p.add_argument("--kd", type=float, metavar="N_M_PER_RAD",
                   help="desired stiffness Kd (default: recorded; none: identification only)")
    p.add_argument("--zeta", type=float, help="desired damping ratio (default: recorded, else the parameter set's)")
    p.add_argument("--md", "--m", dest="m", type=float, metavar="KG_M2",
                   help="desired inertia M_d (default: recorded, else M, eq. 15)")
    p.add_argument("--method", choices=METHODS, default="auto",
                   help="sine: stepped sine; h1: H1 with coherence; auto: stepped sine if the input dwells")
    p.add_argument("--input", choices=INPUTS, default="auto",
                   help="tau_E from sim/external_wrench (applied) or external_wrench (estimated); auto: applied "
                        "when recorded")
    p.add_argument("--hold", type=float, metavar="S",
                   help="zero-order hold of the input, s (default: its sample period if applied, else 0)")
    p.add_argument("--delay", type=float, metavar="S", help="total delay input to output, s (default hold / 2)")
    p.add_argument("--settle", type=float, metavar="S",
                   help="settling time skipped in each dwell, s (default 5 / (zeta wn) of the desired model)")
    p.add_argument("--tolerance", type=float, default=0.1,
                   help="largest relative error of Kd, zeta, M that passes (default 0.1)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    return p


@contextmanager
def _progress(enabled: bool) -> Iterator[Progress | None]:
    """A progress bar on stderr that appears only when reading takes more than a second."""
    if not enabled:
        yield None
        return
    from tqdm import tqdm

    with tqdm(unit="msg", unit_scale=True, desc="reading", file=sys.stderr, leave=False, delay=1.0) as bar:
        yield bar


def _json_safe(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _json_safe(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_json_safe(v) for v in value]
    return value


def _run(args: argparse.Namespace) -> int:
    options = ValidationOptions(namespace=args.namespace, parameter_set=args.parameter_set, node=args.node,
                                Kd=args.kd, zeta=args.zeta, M=args.m, method=args.method, input=args.input,
                                hold=args.hold, delay=args.delay, settle=args.settle, tolerance=args.tolerance)
    show = not (args.json or args.no_progress) and sys.stderr.isatty()
    with _progress(show) as progress:
        report = validate_bag(args.bag, options, progress=progress)
    plots = [str(p) for p in _plots(report, args.plots)] if args.plots is not None else []
    if args.json:
        doc = report.to_dict()
        if plots:
            doc["plots"] = plots
        print(json.dumps(_json_safe(doc), indent=2))
        if report.passed is None:
            print(f"{PROG}: {IDENTIFICATION_ONLY}: no desired values in the bag or the options", file=sys.stderr)
    else:
        print(report.table())
        for p in plots:
            print(f"plot     {p}")
    return 0 if report.passed is None or report.passed else 1


def _plots(report: Any, directory: Path) -> list[Path]:
    from rdja_control.tools.validate_plots import write_plots

    return write_plots(report, directory)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``rdja-validate``; the exit code (module docstring)."""
    args = _parser().parse_args(argv)
    try:
        return _run(args)
    except (BagError, ValidationError, ParameterError, OSError) as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    raise SystemExit(main())
