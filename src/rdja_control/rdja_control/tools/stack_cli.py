"""The command line of ``rdja-stack`` (:mod:`rdja_control.tools.stack` says what the stack is and does)."""

from __future__ import annotations

import argparse
import contextlib
import signal
import sys
import threading
from collections.abc import Callable, Sequence
from pathlib import Path
from types import FrameType
from typing import Any

import yaml

from rdja_control.tools.plant_option import DRIVER, PlantOptionError, driver_plant_params
from rdja_control.tools.stack import _CLEAN_EXITS, MECHANISMS, NodeDied, Recording, Stack, StackError

__all__ = ["main", "parse_param", "stack_of"]


def parse_param(text: str) -> tuple[str, str, Any]:
    """``node:name:=value`` -> (node, name, value with YAML typing)."""
    node, sep, rest = text.partition(":")
    name, sep2, value = rest.partition(":=")
    if not (node and sep and name and sep2):
        raise argparse.ArgumentTypeError(f"expected NODE:NAME:=VALUE, got {text!r}")
    try:
        parsed = yaml.safe_load(value) if value else ""
    except yaml.YAMLError:
        parsed = value
    return node, name, parsed


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="rdja-stack", description="Start the rdja node graph of one mechanism (one process by default).")
    mode = ap.add_mutually_exclusive_group()
    mode.add_argument("--composed", dest="composed", action="store_true", default=True,
                      help="one process, the per-sample chain in the driver's cycle (default)")
    mode.add_argument("--separate", dest="composed", action="store_false",
                      help="one process a node (to spread the nodes over machines)")
    ap.add_argument("--mechanism", choices=MECHANISMS, default="rdja",
                    help="rdja: RDJ-DA joint (impedance_controller); arm: 1m2b arm (arm_1m2b_controller); "
                         "arm4m: 4m arm (arm_4m_controller)")
    ap.add_argument("--sim", action="store_true", help="simulated drives and plant inside the driver")
    ap.add_argument("--lockstep", action="store_true",
                    help="with --sim: advance the simulation one SYNC per command (simulated time on /clock)")
    ap.add_argument("--plant", metavar="FILE", help="with --sim (RDJ-DA): the simulated plant's own mechanism file "
                    "(a preset such as realistic, or a YAML path): the driver's sim_plant")
    ap.add_argument("--params", type=Path, metavar="FILE.yaml",
                    help="ROS 2 parameter file passed to every node (node_name: ros__parameters: ...)")
    ap.add_argument("-p", "--param", action="append", default=[], type=parse_param, metavar="NODE:NAME:=VALUE",
                    help="one parameter of one node, after the file (repeatable)")
    ap.add_argument("--domain-id", type=int, help="ROS_DOMAIN_ID of the nodes (default: inherited)")
    ap.add_argument("--log-dir", type=Path, help="also write each node's output to DIR/<node>.log")
    ap.add_argument("--record", type=Path, metavar="BAG",
                    help="record into a new rosbag2 bag BAG (composed: inside the graph's process)")
    ap.add_argument("--record-topics", nargs="+", default=[], metavar="TOPIC",
                    help="with --record: these topics (default: every topic of the mechanism)")
    ap.add_argument("--quiet", action="store_true", help="do not echo the nodes' output")
    return ap


def stack_of(argv: Sequence[str] | None) -> Stack:
    """The stack an ``rdja-stack`` command line describes (not started); StackError (or the parser's exit)
    for options that cannot run."""
    return _stack(_arguments(argv))


def _arguments(argv: Sequence[str] | None) -> argparse.Namespace:
    ap = _parser()
    args = ap.parse_args(argv)
    if args.record_topics and args.record is None:
        ap.error("--record-topics needs --record BAG")
    return args


def _stack(args: argparse.Namespace) -> Stack:
    extra: dict[str, dict[str, Any]] = {}
    for node, name, value in args.param:
        extra.setdefault(node, {})[name] = value
    try:
        plant = driver_plant_params(args.plant, args.mechanism, args.sim)
    except PlantOptionError as exc:
        raise StackError(str(exc)) from None
    if plant:
        extra.setdefault(DRIVER, {}).update(plant)
    return Stack(args.mechanism, sim=args.sim, lockstep=args.lockstep, params_file=args.params, params=extra,
                 domain_id=args.domain_id, log_dir=args.log_dir, echo=None if args.quiet else sys.stdout,
                 composed=args.composed,
                 record=None if args.record is None else Recording(args.record, tuple(args.record_topics)))


def main(argv: Sequence[str] | None = None) -> int:
    """``rdja-stack``: run until SIGINT/SIGTERM (exit 0) or until a node dies (exit 1)."""
    args = _arguments(argv)
    try:
        stack = _stack(args)
    except StackError as exc:
        print(f"rdja-stack: {exc}", file=sys.stderr)
        return 2
    stop = threading.Event()

    def _on_signal(signum: int, frame: FrameType | None) -> None:
        del frame
        if stop.is_set():  # a second Ctrl-C: stop waiting for the nodes
            for child in stack.children:
                with contextlib.suppress(ProcessLookupError):
                    child.popen.kill()
        stop.set()
        print(f"rdja-stack: {signal.Signals(signum).name}: stopping the nodes", file=sys.stderr, flush=True)

    previous: dict[signal.Signals, Callable[[int, FrameType | None], Any] | int | None] = {}
    for sig in (signal.SIGINT, signal.SIGTERM):
        previous[sig] = signal.signal(sig, _on_signal)
    try:
        try:
            stack.start()
        except StackError as exc:
            print(f"rdja-stack: {exc}", file=sys.stderr)
            return 2
        print(f"rdja-stack: {args.mechanism}{' (simulated)' if args.sim else ''}"
              f"{' composed' if stack.composed else ''}: "
              + ", ".join(f"{c.spec.name} (pid {c.popen.pid})" for c in stack.children), file=sys.stderr,
              flush=True)
        died: NodeDied | None = None
        while not stop.is_set():
            died = stack.dead()
            if died is not None:
                break
            stop.wait(0.1)
        if died is not None:
            print(f"rdja-stack: node {died.name} died with exit code {died.returncode}; its last output:\n"
                  + "\n".join(f"  | {line}" for line in died.tail.splitlines()) + "\nrdja-stack: stopping the others",
                  file=sys.stderr, flush=True)
        codes = stack.stop()
        if died is not None:
            return 1
        unclean = {n: rc for n, rc in codes.items() if rc not in _CLEAN_EXITS}
        if unclean:
            print("rdja-stack: nodes that did not exit cleanly: "
                  + ", ".join(f"{n} ({rc})" for n, rc in unclean.items()), file=sys.stderr)
            return 1
        return 0
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)


if __name__ == "__main__":
    raise SystemExit(main())
