"""``rdja-bag``: record, play, inspect and salvage rosbag2 bags of rdja topics.

    rdja-bag record [-o BAG] [TOPIC ...] [--all] [--namespace NS] [--params-from NODE] [--duration S]
    rdja-bag play BAG [--rate R] [--topics T ...] [--remap FROM:=TO] [--loop] [--start-offset S] [--clock [HZ]]
    rdja-bag info BAG [--json]
    rdja-bag reindex BAG [--json]

Arguments after ``--ros-args`` go to rclpy (e.g. ``--ros-args -r __node:=my_recorder``). A bag that
cannot be used (missing, truncated, unknown types, no such topic) ends with one line on stderr and
exit code 2; ``record`` exits with 1 when the bag failed while recording (a full disk: the line says
what is left and that ``reindex`` salvages it). ``reindex`` (:mod:`rdja_msgs_py.bags.reindex`) exits
with 0 once the bag is readable (rebuilt, or complete already: nothing changed) and 2 when it cannot be
made so (not a bag, damaged before its end, no room to write): then nothing is changed.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path

from rdja_msgs_py.bags.reading import BagError

__all__ = ["main"]


def _split_ros_args(argv: Sequence[str]) -> tuple[list[str], list[str]]:
    args = list(argv)
    if "--ros-args" in args:
        i = args.index("--ros-args")
        return args[:i], args[i:]
    return args, []


def _parser() -> argparse.ArgumentParser:
    from rdja_control.tools.bag_play import DEFAULT_CLOCK_HZ
    from rdja_control.tools.bag_record import DEFAULT_PARAMS_FROM, DEFAULT_TOPICS

    parser = argparse.ArgumentParser(
        prog="rdja-bag", description="Record, play and inspect rosbag2 bags (MCAP) of rdja topics.")
    sub = parser.add_subparsers(dest="command", required=True, metavar="{record,play,info,reindex}")

    rec = sub.add_parser(
        "record", help="record topics into a new bag",
        description="Record topics of a running graph into a new rosbag2 bag (MCAP), with the parameters of "
                    "the controller in the bag metadata. Stops on Ctrl-C, SIGTERM or after --duration.",
        epilog="The parameters go into custom_data of metadata.yaml (ros2 bag info ignores it): "
               "rdja.parameters = JSON {node: {name: value}} at the start, rdja.parameter_changes = JSON "
               "[[t_ns, node, name, value], ...] seen on /parameter_events while recording.")
    rec.add_argument("topics", nargs="*", metavar="TOPIC",
                     help=f"topics to record, relative to --namespace (default: the RDJ-DA joint's: "
                          f"{', '.join(DEFAULT_TOPICS)})")
    rec.add_argument("-o", "--output", type=Path, help="bag directory to create (default rosbag2_<date-time>)")
    rec.add_argument("-a", "--all", action="store_true", help="record every topic that appears")
    rec.add_argument("--namespace", default="/", help="namespace of the joint's nodes (default /)")
    rec.add_argument("--params-from", action="append", metavar="NODE",
                     help=f"record the parameters of this node (repeatable; default {DEFAULT_PARAMS_FROM} if "
                          "it runs); a named node that does not answer is an error")
    rec.add_argument("--no-params", action="store_true", help="record no parameters")
    rec.add_argument("--no-parameter-events", action="store_true",
                     help="do not record the /parameter_events topic (recorded by default, also with --all)")
    rec.add_argument("--params-timeout", type=float, default=10.0, metavar="S",
                     help="seconds to wait for a node's parameter services (default 10)")
    rec.add_argument("-d", "--duration", type=float, metavar="S", help="stop after S seconds")
    rec.add_argument("--use-sim-time", action="store_true", help="stamp messages with /clock time")

    play = sub.add_parser(
        "play", help="publish a bag's messages at their recorded timing",
        description="Publish the messages of a bag at their recorded timing, in time order.")
    play.add_argument("bag", type=Path, help="bag directory (or .mcap file)")
    play.add_argument("-r", "--rate", type=float, default=1.0, help="playback speed factor (default 1)")
    play.add_argument("--topics", nargs="+", metavar="TOPIC", default=[], help="play only these topics")
    play.add_argument("--remap", action="append", default=[], metavar="FROM:=TO",
                      help="publish topic FROM on TO (repeatable)")
    play.add_argument("-l", "--loop", action="store_true", help="start over at the end, until Ctrl-C")
    play.add_argument("--start-offset", type=float, default=0.0, metavar="S",
                      help="start S seconds into the bag")
    play.add_argument("--clock", type=float, nargs="?", const=DEFAULT_CLOCK_HZ, metavar="HZ",
                      help=f"publish the bag time on /clock at HZ (default {DEFAULT_CLOCK_HZ:g})")
    play.add_argument("--delay", type=float, default=0.0, metavar="S", help="wait S seconds before playing")
    play.add_argument("--wait-for-subscribers", type=float, nargs="?", const=10.0, metavar="S",
                      help="wait until every topic has a subscriber (up to S seconds, default 10)")

    info = sub.add_parser("info", help="topics, types, counts, duration and recorded parameters of a bag")
    info.add_argument("bag", type=Path, help="bag directory (or .mcap file)")
    info.add_argument("--json", action="store_true", help="print JSON")

    reidx = sub.add_parser(
        "reindex", help="make a bag whose recorder was killed readable again",
        description="Rebuild what a killed or failed recorder never wrote: the MCAP summary, chunk indexes and "
                    "footer (each MCAP file written anew beside it, then renamed over it) and metadata.yaml "
                    "(message counts, topics with types and QoS, start time, duration, the recorded parameters). "
                    "A chunk cut by the end of a file is dropped and counted; a file damaged elsewhere is an "
                    "error and nothing is changed. A complete bag is left as it is.",
        epilog="Exit 0: the bag is readable (reindexed, or complete already); 2: it cannot be made so.")
    reidx.add_argument("bag", type=Path, help="bag directory (or a bare .mcap file)")
    reidx.add_argument("--json", action="store_true", help="print the report as JSON")
    return parser


def _record(args: argparse.Namespace, ros_args: list[str]) -> int:
    from rdja_control.tools.bag_record import DEFAULT_PARAMS_FROM, DEFAULT_TOPICS, RecordOptions, default_output, record

    if args.all and args.topics:
        raise BagError("give topics or --all, not both")
    if args.no_params and args.params_from:
        raise BagError("give --params-from or --no-params, not both")
    if args.no_params:
        params: tuple[str, ...] = ()
    else:
        params = tuple(args.params_from or (DEFAULT_PARAMS_FROM,))
    topics = () if args.all else tuple(args.topics or DEFAULT_TOPICS)
    options = RecordOptions(output=args.output or default_output(), topics=topics, all_topics=args.all,
                            namespace=args.namespace, params_from=params, params_explicit=bool(args.params_from),
                            params_timeout=args.params_timeout, duration=args.duration,
                            use_sim_time=args.use_sim_time, parameter_events=not args.no_parameter_events)
    return record(options, ros_args)


def _play(args: argparse.Namespace, ros_args: list[str]) -> int:
    from rdja_control.tools.bag_play import PlayOptions, parse_remap, play

    remaps = dict(parse_remap(r) for r in args.remap)
    options = PlayOptions(rate=args.rate, topics=tuple(args.topics), remaps=remaps, loop=args.loop,
                          start_offset=args.start_offset, clock_hz=args.clock, delay=args.delay,
                          wait_for_subscribers=args.wait_for_subscribers)
    return play(args.bag, options, ros_args)


def _info(args: argparse.Namespace) -> int:
    from rdja_msgs_py.bags.summary import summarize

    summary = summarize(args.bag)
    print(json.dumps(summary.to_dict(), indent=2) if args.json else summary.text())
    return 0


def _reindex(args: argparse.Namespace) -> int:
    from rdja_msgs_py.bags.reindex import reindex

    report = reindex(args.bag)
    print(json.dumps(report.to_dict(), indent=2) if args.json else report.text())
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``rdja-bag``; returns the exit code (2 for a bag or usage that cannot work)."""
    args_in, ros_args = _split_ros_args(sys.argv[1:] if argv is None else argv)
    args = _parser().parse_args(args_in)
    try:
        if args.command == "record":
            return _record(args, ros_args)
        if args.command == "play":
            return _play(args, ros_args)
        if args.command == "reindex":
            return _reindex(args)
        return _info(args)
    except BagError as exc:
        print(f"rdja-bag: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
